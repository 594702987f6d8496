"""Design costs of a final state, one per method, at one uncertainty sample.

- ``energy``: the residual energy of Eq. 17 (all modes weighted alike, Eq. 20);
- ``modal``: Eq. 28, each mode's residual energy weighted by alpha_i of Eq. 27; without an
  energy output (no M), the same quantity from each mode's residual amplitude in the output
  (cosim.output_modes);
- ``observability``: Eq. 31, weighted by gamma_i^2 of Eq. 30;
- ``direct``: the residual vibration after T itself, the peak of |y - y_f| over the sample's
  settle window (cosim.settle). Not the performance index at T: a shaper can make that small at
  the one instant while the modes go on ringing, and an index that is 0 for a machine at rest
  is satisfied by not moving at all; the residual after T is neither.

The modal quantities of every sample come from that sample's own linearization about the
equilibrium of the final reference (cosim.linearize, cosim.modal), computed once per sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim.errors import BadInput
from cosim.expression import REFERENCE, Expression, parse_expression
from cosim.linearize import linear_model
from cosim.modal import Modes, modal_analysis
from cosim.output_modes import OutputModes, check_row, from_linearization
from cosim.settle import MODAL_COST, RESIDUAL
from cosim.spec import MASS_METHODS  # they need M; the modal method has a route without it

MODAL_METHODS = ("energy", "modal", "observability")

# Central differences on an expression: truncation ~h^2 against rounding ~eps/h.
EXPRESSION_STEP = np.finfo(float).eps ** (1 / 3)


@dataclass(frozen=True)
class SampleModel:
    """One sample's linear view: its modes seen from the output of interest, and the equilibrium
    it should come to rest in.

    `modes` are the paper's mass-normalised modes (from an energy output's M and K), None without
    one; `output_modes` are the modes as the output sees them (from A and C, or identified),
    which the modal method uses where there is no M."""

    parameters: dict[str, float]
    modes: Modes | None
    rates: list[str]  # rates[i] is the rate state of modes.positions[i]
    target: np.ndarray  # equilibrium positions at the final reference, over modes.positions
    poles: np.ndarray  # eigenvalues of the linearization (root locus, Fig. 9)
    output_modes: OutputModes | None = None
    states: tuple[str, ...] = ()  # the linearization's states, the order of `equilibrium`
    equilibrium: np.ndarray | None = None  # the state at rest at the final reference
    linearized: OutputModes | None = None  # beside identified modes, where Model Exchange allows
    output_final: float | None = None  # identified: the output's value at the final equilibrium

    @property
    def route(self) -> str:
        """Where the modal method's modes come from: "M, K" or the output modes' source."""
        if self.modes is not None:
            return "M, K"
        return self.output_modes.source if self.output_modes is not None else "none"

    def flexible_modes(self) -> list[tuple[float, float]]:
        """(frequency [Hz], damping) of the oscillating modes, lowest first (classic shapers)."""
        if self.modes is not None:
            m = self.modes
            picked = [i for i in np.argsort(m.frequencies) if not m.rigid[i]]
        else:
            m = self.output_modes
            picked = [i for i in np.argsort(m.frequencies) if m.oscillatory[i]]
        return [(m.frequencies[i] / (2 * np.pi), float(np.nan_to_num(m.damping[i], nan=0.0)))
                for i in picked]


def output_row(lin, expression: Expression, y0: np.ndarray, reference: float) -> np.ndarray:
    """The row of C of ``expression`` over the states at the operating point: the chain rule over
    the states and outputs it names, its partial derivatives by central differences (an
    expression is smooth and cheap to evaluate)."""
    n = len(lin.states)
    C = np.asarray(lin.system.C, dtype=float)
    rows = {name: np.eye(n)[i] for i, name in enumerate(lin.states)}
    rows.update({name: C[i] for i, name in enumerate(lin.outputs)})
    if expression.variable is not None:
        return rows[expression.variable].copy()
    point = {name: float(lin.x[i]) for i, name in enumerate(lin.states)}
    point.update({name: float(y0[i]) for i, name in enumerate(lin.outputs)})
    point[REFERENCE] = float(reference)
    row = np.zeros(n)
    for name in expression.plant_names:
        h = EXPRESSION_STEP * max(1.0, abs(point[name]))
        up, down = dict(point), dict(point)
        up[name] += h
        down[name] -= h
        slope = float(expression.evaluate(up) - expression.evaluate(down)) / (2 * h)
        row += slope * rows[name]
    return row


def sample_model(plant, parameters: dict[str, float], output: str, final: float,
                 energy: str | None = None) -> SampleModel:
    """Linearize ``plant`` (a cosim.plant.Plant) at ``parameters`` about the equilibrium of the
    final reference ``final`` and analyse its modes as seen from ``output`` (a variable or an
    expression); with ``energy`` (an output's name) also the paper's M, K modes."""
    expression = parse_expression(output)
    plant.set_parameters(parameters)
    functions = plant.model_functions(energy)
    try:
        u = np.array([final])
        lin = linear_model(functions, u=u, energy=energy is not None)
        y0 = functions.output_values(lin.x, u)
    finally:
        functions.close()
    row = output_row(lin, expression, y0, final)
    check_row(row, np.asarray(lin.system.C, dtype=float), output)
    A = np.asarray(lin.system.A, dtype=float)
    seen = from_linearization(A, row, lin.states, output)
    poles = np.linalg.eigvals(A)
    x = np.asarray(lin.x, dtype=float)
    if energy is None:
        return SampleModel(dict(parameters), None, [], np.zeros(0), poles, seen,
                           tuple(lin.states), x)
    modes = modal_analysis(lin, output, row=row)
    index = {name: i for i, name in enumerate(lin.states)}
    target = np.array([lin.x[index[n]] for n in modes.positions])
    rates = [lin.rates[lin.positions.index(p)] for p in modes.positions]
    return SampleModel(dict(parameters), modes, rates, target, poles, seen, tuple(lin.states), x)


class CostModel:
    """Turns final values (as cosim.evaluation.Evaluator returns them) into design costs.

    ``performance``, the spec's index (a variable or an expression over the values' names and
    ``r``, the reference at the final time ``reference``), is what `performance_values` reads."""

    def __init__(self, names: list[str], samples: list[SampleModel] | None = None,
                 performance: str | None = None, reference: float = 1.0):
        self.names = names
        self.index = {name: i for i, name in enumerate(names)}
        self.residual = names.index(RESIDUAL)
        self.performance = None if performance is None else parse_expression(performance)
        self.reference = float(reference)
        self.samples = samples or []
        if self.samples:
            first = self.samples[0]
            if first.modes is not None:
                self._positions = [self.index[p] for p in first.modes.positions]
                self._rates = [self.index[r] for r in first.rates]
            self._states = [self.index[s] for s in first.states]
            self._fitted = self.index.get(MODAL_COST)

    def performance_values(self, values: np.ndarray) -> np.ndarray:
        """The performance index of ``values[..., q]`` (the last axis over `names`)."""
        def look(name):
            return self.reference if name == REFERENCE else values[..., self.index[name]]
        return np.broadcast_to(self.performance.evaluate(look), values.shape[:-1])

    def costs(self, values: np.ndarray, method: str) -> np.ndarray:
        """``values[..., j, q]`` -> cost of ``method`` at each sample j (trailing axes kept)."""
        if method == "direct":
            return values[..., self.residual]
        if method not in MODAL_METHODS:
            raise BadInput(f"unknown method {method!r}")
        if not self.samples:
            raise BadInput(f"the {method} method needs each sample's modes")
        out = np.empty(values.shape[:-1])
        for j, sample in enumerate(self.samples):
            modes = sample.modes
            if modes is None:
                if method in MASS_METHODS:
                    raise BadInput(f"the {method} method needs M, from an energy output")
                if sample.equilibrium is None:  # identified: fitted to the output after T
                    out[..., j] = values[..., j, self._fitted]
                    continue
                error = values[..., j, self._states] - sample.equilibrium
                out[..., j] = sample.output_modes.residual_cost(error)
                continue
            q = values[..., j, self._positions]
            v = values[..., j, self._rates]
            projection = modes.shapes.T @ modes.mass
            y = (q - sample.target) @ projection.T
            ydot = v @ projection.T
            energies = 0.5 * (ydot**2 + modes.frequencies**2 * y**2)
            out[..., j] = energies @ modes.weights[method]
        return out


def sample_model_task(setup, parameters: dict[str, float], output: str) -> SampleModel:
    """A task for an executor: one sample's linear model, made in a worker (the FMU's code
    runs there, not in the directing process)."""
    from cosim.evaluation import _where, reporting, worker_runner

    plant = worker_runner(setup).plant
    with reporting(_where(parameters, "linearizing"), setup.time_limit):
        return sample_model(plant, {**setup.parameters, **parameters}, output, setup.final,
                            setup.energy)


def identified_model(plant, parameters: dict[str, float], output: str, initial: float,
                     final: float, final_time: float, describe: str = "",
                     before_run=None) -> SampleModel:
    """One sample's modes identified from ``plant``'s co-simulated responses about the
    equilibrium of ``final`` (cosim.identify), with the linearization's beside them where the
    FMU has Model Exchange (for the report to compare)."""
    from cosim.identify import identify

    found = identify(plant, parameters, output, initial, final, final_time, describe, before_run)
    modes = found.modes
    poles = np.concatenate([modes.eigenvalues, np.conj(modes.eigenvalues[modes.oscillatory])])
    linearized = None
    if "ModelExchange" in plant.kinds:
        linearized = sample_model(plant, parameters, output, final).output_modes
    return SampleModel(dict(parameters), None, [], np.zeros(0), poles, modes,
                       linearized=linearized, output_final=found.y_f)


def identified_model_task(setup, parameters: dict[str, float], output: str,
                          final_time: float) -> SampleModel:
    """A task for an executor: one sample's identified modes, made in a worker."""
    from cosim.evaluation import _STATUS, _describe, _where, reporting, worker_runner

    plant = worker_runner(setup).plant
    describe = _describe(parameters)
    with reporting(_where(parameters, "identifying its modes"), setup.time_limit):
        return identified_model(plant, {**setup.parameters, **parameters}, output, setup.initial,
                                setup.final, final_time, describe, _STATUS.restart_clock)


def identified_or_failure_task(setup, parameters: dict[str, float], output: str,
                               final_time: float) -> SampleModel | str:
    """``identified_model_task``, or the message of the failure that stopped it (for
    --skip-failed-samples, which drops such samples)."""
    from cosim.errors import SimulationFailed

    try:
        return identified_model_task(setup, parameters, output, final_time)
    except SimulationFailed as failure:
        return str(failure)
