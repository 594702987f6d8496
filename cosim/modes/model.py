"""One sample's linear view of the plant: its linearization about the equilibrium of the final
reference, its modes and modal weights (Eqs. 27 and 30) or the modes the output sees (Eq. 28
rewritten), the output's row of C, and the settle window's model; or the same identified from
co-simulated responses where the FMU has no Model Exchange.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from cosim.common.expression import REFERENCE, Expression, parse_expression
from cosim.modes.linearize import linear_model
from cosim.modes.modal import Modes, modal_analysis
from cosim.modes.output_modes import OutputModes, check_row, from_linearization
from cosim.run.settle import SettleModel, flexible_periods


def settle_model(plant, parameters: dict[str, float], output: str, final: float) -> SettleModel:
    """The settle window's view of ``plant`` (a cosim.fmi.plant.Plant with Model Exchange) at
    ``parameters`` about the equilibrium of the final reference ``final``: Newton's method on the
    FMU's directional derivatives gives x, A and C (checked against central differences along
    one direction), else the equilibrium solve gives x and A (the central differences it ends
    with) and central differences of the outputs C; then y_f and the output's row. No energy
    output, no state-space object: what the window needs, in a fraction of a linearization's
    model evaluations."""
    from cosim.modes.linearize import equilibrium, newton_view, output_jacobian

    expression = parse_expression(output)  # a variable, or an expression over them and r
    plant.set_parameters(parameters)
    functions = plant.model_functions(energy_output=None)
    try:
        u = np.array([final])
        # the FMU's directional derivatives where it has them (the rows of C the output reads)
        quick = newton_view(functions, u, list(expression.plant_names))
        if quick is None:
            found = equilibrium(functions, u)
            x, A = found.x, found.A
            C = output_jacobian(functions, x, u)
        else:
            x, A, C = quick
        y0 = functions.output_values(x, u)
    finally:
        functions.close()
    view = _PointView(list(functions.states), list(functions.outputs), x, C)
    return settle_from(view, expression, y0, final, parameters, A)


class _PointView:
    """What ``output_row`` reads of a linearization: the names, the states and C."""

    def __init__(self, states, outputs, x, C):
        self.states, self.outputs, self.x = states, outputs, x
        self.system = SimpleNamespace(C=C)


def settle_from(lin, expression: Expression, y0: np.ndarray, final: float,
                parameters: dict[str, float], A: np.ndarray) -> SettleModel:
    """The SettleModel of a linear view ``lin`` (states, outputs, x and C, as ``output_row``
    reads them) with outputs ``y0`` at x and state matrix ``A``."""
    point = {**dict(zip(lin.states, lin.x)), **dict(zip(lin.outputs, y0)), REFERENCE: final}
    y_f = float(expression.evaluate(point))
    A = np.asarray(A, dtype=float)
    c = output_row(lin, expression, y0, final)
    slowest, fastest = flexible_periods(np.linalg.eigvals(A))
    return SettleModel(dict(parameters), list(lin.states), np.asarray(lin.x, dtype=float), y_f,
                       A, c, slowest, fastest)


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
    # the settle window's view from the same linearization (one per sample for both)
    settle: SettleModel | None = field(default=None, repr=False, compare=False)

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
    """Linearize ``plant`` (a cosim.fmi.plant.Plant) at ``parameters`` about the equilibrium of the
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
    settle = settle_from(lin, expression, y0, final, parameters, A)
    if energy is None:
        return SampleModel(dict(parameters), None, [], np.zeros(0), poles, seen,
                           tuple(lin.states), x, settle=settle)
    modes = modal_analysis(lin, output, row=row)
    index = {name: i for i, name in enumerate(lin.states)}
    target = np.array([lin.x[index[n]] for n in modes.positions])
    rates = [lin.rates[lin.positions.index(p)] for p in modes.positions]
    return SampleModel(dict(parameters), modes, rates, target, poles, seen, tuple(lin.states), x,
                       settle=settle)


def identified_model(plant, parameters: dict[str, float], output: str, initial: float,
                     final: float, final_time: float, describe: str = "",
                     before_run=None) -> SampleModel:
    """One sample's modes identified from ``plant``'s co-simulated responses about the
    equilibrium of ``final`` (cosim.modes.identify), with the linearization's beside them where the
    FMU has Model Exchange (for the report to compare)."""
    from cosim.modes.identify import identify

    found = identify(plant, parameters, output, initial, final, final_time, describe, before_run)
    modes = found.modes
    poles = np.concatenate([modes.eigenvalues, np.conj(modes.eigenvalues[modes.oscillatory])])
    linearized = None
    if "ModelExchange" in plant.kinds:
        linearized = sample_model(plant, parameters, output, final).output_modes
    return SampleModel(dict(parameters), None, [], np.zeros(0), poles, modes,
                       linearized=linearized, output_final=found.y_f)
