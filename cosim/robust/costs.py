"""Design costs of a final state, one per method, at one uncertainty sample.

- ``energy``: the residual energy of Eq. 17 (all modes weighted alike, Eq. 20);
- ``modal``: Eq. 28, each mode's residual energy weighted by alpha_i of Eq. 27; without an
  energy output (no M), the same quantity from each mode's residual amplitude in the output
  (cosim.modes.output_modes);
- ``observability``: Eq. 31, weighted by gamma_i^2 of Eq. 30;
- ``direct``: the residual vibration after T itself, the peak of |y - y_f| over the sample's
  settle window (cosim.run.settle). Not the performance index at T: a shaper can make that small at
  the one instant while the modes go on ringing, and an index that is 0 for a machine at rest
  is satisfied by not moving at all; the residual after T is neither.

The modal quantities of every sample come from that sample's own linearization about the
equilibrium of the final reference (cosim.modes.linearize, cosim.modes.modal), computed once per sample.
"""

from __future__ import annotations

import numpy as np

from cosim.common.expression import REFERENCE, parse_expression
from cosim.errors import BadInput
from cosim.modes.model import SampleModel
from cosim.run.settle import MODAL_COST, RESIDUAL
from cosim.spec.model import (
    MASS_METHODS,  # they need M; the modal method has a route without it
    MODAL_METHODS,
)

# The step of ``CostModel.state_gradient``'s central differences, relative to the states' size.
STATE_STEP = 1e-3


class CostModel:
    """Turns final values (as cosim.evaluation.runner.Evaluator returns them) into design costs.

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
        self._stacks: dict[str, tuple | None] = {}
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

    def quadratic(self, method: str) -> bool:
        """Whether ``method``'s cost is a quadratic form in the final states at every sample."""
        return method in MODAL_METHODS and bool(self.samples) and all(
            s.modes is not None or s.equilibrium is not None for s in self.samples)

    def state_gradient(self, values: np.ndarray, method: str) -> np.ndarray | None:
        """``g[..., j, k]``: d cost_j / d state k at ``values[..., j, q]`` for a method whose
        cost is a quadratic form in the states (energy, modal, observability over linearized
        modes); None for the others (direct; modes identified from responses, whose cost is
        fitted to the window). Central differences of a quadratic are exact but for rounding,
        whatever the step: ``STATE_STEP`` keeps that rounding near 1e-13 of the gradient."""
        if not self.quadratic(method):
            return None
        if all(sample.modes is not None for sample in self.samples):
            return self._modal_gradient(values, method)
        states = self._states
        gradient = np.empty(values.shape[:-1] + (len(states),))
        for k, q in enumerate(states):
            h = STATE_STEP * max(1.0, float(np.max(np.abs(values[..., q]))))
            up, down = values.copy(), values.copy()
            up[..., q] += h
            down[..., q] -= h
            gradient[..., k] = (self.costs(up, method) - self.costs(down, method)) / (2 * h)
        return gradient

    def _stacked(self, method: str):
        """Every sample's P = Phi^T M ``[sample, mode, position]``, target ``[sample, position]``
        and weights w and w omega^2 ``[sample, mode]`` side by side, where all samples have
        linearized modes of one size (else None)."""
        if method not in self._stacks:
            stacked = None
            if self.samples and all(s.modes is not None for s in self.samples):
                shapes = {s.modes.shapes.shape for s in self.samples}
                if len(shapes) == 1:
                    modes = [s.modes for s in self.samples]
                    weights = np.stack([m.weights[method] for m in modes])
                    stacked = (np.stack([m.shapes.T @ m.mass for m in modes]),
                               np.stack([s.target for s in self.samples]), weights,
                               weights * np.stack([m.frequencies**2 for m in modes]))
            self._stacks[method] = stacked
        return self._stacks[method]

    def _modal_gradient(self, values: np.ndarray, method: str) -> np.ndarray:
        """state_gradient in closed form over linearized modes: with y = P (q - q_f) and
        ydot = P v (P = Phi^T M), cost = sum_i w_i (ydot_i^2 + omega_i^2 y_i^2) / 2, so
        d cost / d q = (w omega^2 y) P and d cost / d v = (w ydot) P; 0 for the other states."""
        column = {q: k for k, q in enumerate(self._states)}
        positions = [column[q] for q in self._positions]
        rates = [column[q] for q in self._rates]
        gradient = np.zeros(values.shape[:-1] + (len(self._states),))
        stacked = self._stacked(method)
        if stacked is not None:
            projection, target, weights, stiff = stacked
            y = np.einsum("jmp,...jp->...jm", projection, values[..., self._positions] - target)
            ydot = np.einsum("jmp,...jp->...jm", projection, values[..., self._rates])
            gradient[..., positions] = np.einsum("...jm,jmp->...jp", stiff * y, projection)
            gradient[..., rates] = np.einsum("...jm,jmp->...jp", weights * ydot, projection)
            return gradient
        for j, sample in enumerate(self.samples):
            modes = sample.modes
            projection = modes.shapes.T @ modes.mass
            weights = modes.weights[method]
            y = (values[..., j, self._positions] - sample.target) @ projection.T
            ydot = values[..., j, self._rates] @ projection.T
            gradient[..., j, positions] = (weights * modes.frequencies**2 * y) @ projection
            gradient[..., j, rates] = (weights * ydot) @ projection
        return gradient

    def costs(self, values: np.ndarray, method: str) -> np.ndarray:
        """``values[..., j, q]`` -> cost of ``method`` at each sample j (trailing axes kept)."""
        if method == "direct":
            return values[..., self.residual]
        if method not in MODAL_METHODS:
            raise BadInput(f"unknown method {method!r}")
        if not self.samples:
            raise BadInput(f"the {method} method needs each sample's modes")
        stacked = self._stacked(method)
        if stacked is not None:
            projection, target, weights, stiff = stacked
            y = np.einsum("jmp,...jp->...jm", projection, values[..., self._positions] - target)
            ydot = np.einsum("jmp,...jp->...jm", projection, values[..., self._rates])
            return 0.5 * np.einsum("...jm,jm->...j", ydot**2, weights) + \
                0.5 * np.einsum("...jm,jm->...j", y**2, stiff)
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
