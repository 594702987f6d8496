"""Closed-form references for the bundled plants' linear behaviour, independent of any FMU."""

import numpy as np
from scipy.linalg import expm


def oscillator_matrices(k=1.0, kp=5.0, kd=0.1, m=(1.0, 1.0, 1.0)):
    """Eq. 8 with the collocated PD of Eq. 35, u = kp*(r - x1) - kd*v1, as x' = A x + B r over
    the states (x1, x2, x3, v1, v2, v3)."""
    M = np.diag(m)
    K = k * np.array([[1.0, -1.0, 0.0], [-1.0, 2.0, -1.0], [0.0, -1.0, 1.0]])
    D = np.array([[1.0], [0.0], [0.0]])
    Minv = np.linalg.inv(M)
    A = np.block([
        [np.zeros((3, 3)), np.eye(3)],
        [-Minv @ (K + kp * D @ D.T), -Minv @ (kd * D @ D.T)],
    ])
    B = np.vstack([np.zeros((3, 1)), Minv @ D * kp])
    return A, B


def shaped_response(A, B, amplitudes, times, stop_time, initial=0.0, final=1.0, x0=None):
    """The exact state at ``stop_time`` of x' = A x + B r with r the staircase of Eq. 16: each
    interval of constant input is one matrix exponential of the augmented system."""
    n = A.shape[0]
    augmented = np.zeros((n + 1, n + 1))
    augmented[:n, :n] = A
    augmented[:n, n:] = B
    x = np.zeros(n) if x0 is None else np.array(x0, dtype=float)
    cumulative = np.concatenate([[0.0], np.cumsum(amplitudes)])
    edges = [0.0] + [t for t in times if 0.0 < t < stop_time] + [stop_time]
    for start, end in zip(edges[:-1], edges[1:]):
        r = initial + (final - initial) * cumulative[np.searchsorted(times, start, side="right")]
        z = expm(augmented * (end - start)) @ np.concatenate([x, [r]])
        x = z[:n]
    return x
