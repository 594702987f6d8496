"""Design costs of a final state, one per method, at one uncertainty sample.

- ``energy``: the residual energy of Eq. 17 (all modes weighted alike, Eq. 20);
- ``modal``: Eq. 28, each mode's residual energy weighted by alpha_i of Eq. 27;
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
from cosim.linearize import linear_model
from cosim.modal import Modes, modal_analysis
from cosim.settle import RESIDUAL

MODAL_METHODS = ("energy", "modal", "observability")


@dataclass(frozen=True)
class SampleModel:
    """One sample's linear view: its modes seen from the output of interest, and the positions
    of the equilibrium it should come to rest in."""

    parameters: dict[str, float]
    modes: Modes
    rates: list[str]  # rates[i] is the rate state of modes.positions[i]
    target: np.ndarray  # equilibrium positions at the final reference, over modes.positions
    poles: np.ndarray  # eigenvalues of the linearization (root locus, Fig. 9)


def sample_model(plant, parameters: dict[str, float], output: str, final: float) -> SampleModel:
    """Linearize ``plant`` (a cosim.plant.Plant) at ``parameters`` about the equilibrium of the
    final reference ``final`` and analyse its modes as seen from ``output``."""
    plant.set_parameters(parameters)
    functions = plant.model_functions()
    try:
        lin = linear_model(functions, u=np.array([final]))
    finally:
        functions.close()
    modes = modal_analysis(lin, output)
    index = {name: i for i, name in enumerate(lin.states)}
    target = np.array([lin.x[index[n]] for n in modes.positions])
    rates = [lin.rates[lin.positions.index(p)] for p in modes.positions]
    return SampleModel(dict(parameters), modes, rates, target, np.linalg.eigvals(lin.system.A))


class CostModel:
    """Turns final values (as cosim.evaluation.Evaluator returns them) into design costs."""

    def __init__(self, names: list[str], samples: list[SampleModel] | None = None):
        self.names = names
        self.residual = names.index(RESIDUAL)
        self.samples = samples or []
        if self.samples:
            self._positions = [names.index(p) for p in self.samples[0].modes.positions]
            self._rates = [names.index(r) for r in self.samples[0].rates]

    def costs(self, values: np.ndarray, method: str) -> np.ndarray:
        """``values[..., j, q]`` -> cost of ``method`` at each sample j (trailing axes kept)."""
        if method == "direct":
            return values[..., self.residual]
        if method not in MODAL_METHODS:
            raise BadInput(f"unknown method {method!r}")
        if not self.samples:
            raise BadInput(f"the {method} method needs each sample's modes (an energy output and "
                           "a Model Exchange interface)")
        out = np.empty(values.shape[:-1])
        for j, sample in enumerate(self.samples):
            q = values[..., j, self._positions]
            v = values[..., j, self._rates]
            modes = sample.modes
            projection = modes.shapes.T @ modes.mass
            y = (q - sample.target) @ projection.T
            ydot = v @ projection.T
            energies = 0.5 * (ydot**2 + modes.frequencies**2 * y**2)
            out[..., j] = energies @ modes.weights[method]
        return out



def sample_model_task(setup, parameters: dict[str, float], output: str) -> SampleModel:
    """A task for an executor: one sample's linear model, made in a worker (the FMU's code
    runs there, not in the directing process)."""
    from cosim.evaluation import _describe, reporting, worker_runner

    plant = worker_runner(setup).plant
    with reporting(f"{_describe(parameters)} (linearizing)", setup.time_limit):
        return sample_model(plant, {**setup.parameters, **parameters}, output, setup.final)
