"""Modes as the output sees them, without a mass matrix (Kumar & Singh 2010, Eq. 28 rewritten).

With mass-normalised modes, Eq. 28's weighted term of mode i is

    alpha_i * 1/2 (ydot_i^2 + w_i^2 (y_i - y_i^f)^2)
        = w_1^2 / 2 * [ (c_i (y_i - y_i^f))^2 + (c_i ydot_i / w_i)^2 ],

w_1^2/2 times the squared amplitude of mode i's residual oscillation in the output after T
(alpha_i of Eq. 27). The amplitude does not depend on how the modes are scaled, so it can be had
from any description of the plant that shows the modes in the output:

- a linearization's A and C (`from_linearization`): the state error at T projected onto A's
  complex eigenvectors, each mode's share of the output (exact for damped modes too);
- identified modes fitted to the co-simulated output after T (cosim.modes.identify).

Either way the cost of the modal method is `modal_cost(amplitudes, frequencies)`. No I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim.errors import BadInput

__all__ = ["OutputModes", "check_row", "from_linearization", "modal_cost", "lowest_frequency"]

# An eigenvalue with |Im| below this fraction of its magnitude is real (a first-order lag, an
# overdamped mode's half, a rigid mode).
REAL_TOLERANCE = 1e-9


@dataclass(frozen=True)
class OutputModes:
    """The modes of a linear model, each as one eigenvalue (Im >= 0; a conjugate pair is one
    mode), sorted by frequency.

    - `eigenvalues`: lambda_i (rad/s); `frequencies` |lambda_i|; `damping` -Re/|lambda|;
      `oscillatory`: the mode is a conjugate pair (else a real eigenvalue);
    - `states`: the state names of the model the `projection` acts on (empty for identified
      modes, which have no states);
    - `projection[i]`: the row of V^-1 that takes a state error to mode i's coordinate;
    - `shares[i]`: mode i's eigenvector seen by the output, c v_i;
    - `source`: "linearized" (from A, C) or "identified" (from co-simulated responses).
    """

    output: str
    eigenvalues: np.ndarray
    frequencies: np.ndarray
    damping: np.ndarray
    oscillatory: np.ndarray
    states: tuple[str, ...] = ()
    projection: np.ndarray | None = None
    shares: np.ndarray | None = None
    source: str = "linearized"

    @property
    def rigid(self) -> np.ndarray:
        """Modes with no oscillation to shape (real eigenvalues): what classic shapers skip."""
        return ~self.oscillatory

    def amplitudes(self, error: np.ndarray) -> np.ndarray:
        """Each mode's residual amplitude in the output for state errors x(T) - x_f (states on
        the last axis; leading axes broadcast): 2 |c v_i w_i e| for a pair, |c v_i w_i e| for a
        real eigenvalue."""
        if self.projection is None:
            raise ValueError("identified modes have no states; fit them to the output instead")
        coordinates = np.asarray(error, dtype=float) @ self.projection.T
        factor = np.where(self.oscillatory, 2.0, 1.0)
        return factor * np.abs(coordinates * self.shares)

    def residual_cost(self, error: np.ndarray) -> np.ndarray:
        """The modal cost of Eq. 28 for state errors (see `modal_cost`)."""
        return modal_cost(self.amplitudes(error), self.frequencies, self.oscillatory)

    def __str__(self) -> str:
        lines = [f"modes seen from output {self.output} ({self.source}, from the output alone)",
                 f"{'mode':>4}  {'omega [rad/s]':>13}  {'f [Hz]':>9}  {'damping':>8}"]
        for i, (w, z) in enumerate(zip(self.frequencies, self.damping)):
            kind = "" if self.oscillatory[i] else "  real"
            lines.append(f"{i + 1:>4}  {w:>13.6g}  {w / (2 * np.pi):>9.4g}  {z:>8.4g}{kind}")
        return "\n".join(lines)


def lowest_frequency(frequencies: np.ndarray, oscillatory: np.ndarray) -> float:
    """w_1 of Eq. 27: the lowest frequency of an oscillating mode (else the lowest nonzero)."""
    frequencies = np.asarray(frequencies, dtype=float)
    pool = frequencies[np.asarray(oscillatory, dtype=bool)]
    if pool.size == 0:
        pool = frequencies[frequencies > 0]
    return float(pool.min()) if pool.size else 1.0


def modal_cost(amplitudes: np.ndarray, frequencies: np.ndarray,
               oscillatory: np.ndarray) -> np.ndarray:
    """Eq. 28 from each mode's residual amplitude a_i in the output: w_1^2/2 * sum_i a_i^2
    (modes on the last axis of ``amplitudes``)."""
    w1 = lowest_frequency(frequencies, oscillatory)
    return 0.5 * w1**2 * np.sum(np.asarray(amplitudes, dtype=float) ** 2, axis=-1)


def check_row(row: np.ndarray, C: np.ndarray, output: str) -> None:
    """Refuse an output that does not see the states to first order (an energy, whose gradient
    vanishes at the equilibrium): no mode would show in it."""
    size = float(np.max(np.abs(row), initial=0.0))
    # finite differences leave ~1e-16 relative noise on a zero row; that small is zero
    if size == 0.0 or size <= np.sqrt(np.finfo(float).eps) * float(np.max(np.abs(C), initial=0.0)):
        raise BadInput(
            f"output {output!r} does not depend on the states to first order at the equilibrium "
            "(its row of C is zero), so no mode shows in it; choose a displacement output"
        )


def from_linearization(A: np.ndarray, row: np.ndarray, states, output: str) -> OutputModes:
    """The `OutputModes` of x' = A x seen through the output row ``row`` (over the states)."""
    A = np.asarray(A, dtype=float)
    values, vectors = np.linalg.eig(A)
    size = max(float(np.max(np.abs(values), initial=0.0)), np.finfo(float).tiny)
    real = np.abs(values.imag) <= REAL_TOLERANCE * np.maximum(np.abs(values), size * 1e-12)
    keep = np.flatnonzero(real | (values.imag > 0))
    inverse = np.linalg.inv(vectors)
    frequencies = np.abs(values[keep])
    order = np.lexsort((values[keep].imag, frequencies))
    keep = keep[order]
    lam = values[keep]
    lam = np.where(real[keep], lam.real + 0j, lam)
    magnitude = np.abs(lam)
    with np.errstate(invalid="ignore", divide="ignore"):
        damping = np.where(magnitude > 0, -lam.real / magnitude, np.nan)
    return OutputModes(
        output=output,
        eigenvalues=lam,
        frequencies=magnitude,
        damping=damping,
        oscillatory=~real[keep],
        states=tuple(states),
        projection=inverse[keep],
        shares=np.asarray(row, dtype=float) @ vectors[:, keep],
    )
