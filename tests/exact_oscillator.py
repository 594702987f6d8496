"""An exact reference for the bundled oscillator's physics (Kumar & Singh 2010, Eq. 8 with the
collocated PD of Eq. 35: unit masses, kp = 5, kd = 0.1): the residual after T of a shaper by
the matrix exponential of the linear closed loop, independent of any FMU or integrator."""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm


def closed_loop(k: float, kp: float = 5.0, kd: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """A, B of x' = A x + B r, x = (x1, x2, x3, v1, v2, v3)."""
    A = np.zeros((6, 6))
    A[0:3, 3:6] = np.eye(3)
    A[3] = [-k - kp, k, 0, -kd, 0, 0]
    A[4] = [k, -2 * k, k, 0, 0, 0]
    A[5] = [0, k, -k, 0, 0, 0]
    B = np.array([0, 0, 0, kp, 0, 0], dtype=float)
    return A, B


def residual(amplitudes, times, k: float, window: float = 20.0, step: float = 0.01) -> float:
    """max |x3 - 1| over [T, T + window] (every ``step`` s) after the shaper's staircase from
    0 to 1, T its last impulse time."""
    A, B = closed_loop(k)
    x = np.zeros(6)
    level, previous = 0.0, 0.0
    for a, t in zip(amplitudes, times):
        if t > previous:
            x = _advance(A, B, x, level, t - previous)
        level += a
        previous = t
    x_eq = -np.linalg.solve(A, B * level)
    propagate = expm(A * step)
    worst = 0.0
    offset = x - x_eq
    for _ in range(int(round(window / step)) + 1):
        worst = max(worst, abs(offset[2] + x_eq[2] - 1.0))
        offset = propagate @ offset
    return worst


def _advance(A, B, x, r, h):
    n = len(x)
    M = np.zeros((n + 1, n + 1))  # the augmented exponential carries the held input exactly
    M[:n, :n], M[:n, n] = A * h, B * r * h
    return (expm(M) @ np.concatenate([x, [1.0]]))[:n]


def worst_residual(amplitudes, times, ks) -> float:
    return max(residual(amplitudes, times, k) for k in ks)
