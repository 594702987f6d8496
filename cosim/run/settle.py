"""Residual vibration after the final time T: the settle window and what a run does in it.

F (Eq. 38) and the design costs are read at the single instant T, where a shaper can make them
small while the modes go on ringing. So every evaluation run continues past T with the input held
at its final value over a settle window, and ``residual`` is the peak of |y - y_f| there (y the
spec's output, y_f its value at the equilibrium of the final reference), ``settling_time`` the
time after T from which |y - y_f| stays inside the settle band.

The window (``window_for``) comes from each sample's linearization about the final equilibrium
(``settle_model``): by default three periods of its slowest flexible mode. Output points: the
peak of a signal whose fastest component has period P, sampled every h = P / N, is missed by at
most 1 - cos(pi / N) of its height; the vertex of a parabola through the three samples around
each candidate peak errs by a fraction falling as N^-4 (for a sinusoid, worst over its phase:
2.3e-4 at N = 20, 1.4e-5 at N = 40, 8.9e-7 at N = 80), so ``FINE_POINTS`` = 160 per period of
the fastest flexible mode puts the peak within about 6e-8 of its height.

Reading the FMU 160 times per fastest period would cost a communication step each (about 13 us
of Python and FMI calls per point, measured on the bundled oscillator), twenty times the cost
per unit of simulated time of the run up to T. The run therefore communicates only
``SYNC_POINTS`` times per slowest period, reading the co-simulated state x_k and output y_k
there, and between those points fills the fine grid with the linearization's increment,
y(t_k + tau) = y_k + c (expm(A tau) - I)(x_k - x_eq). That is exact for a linear plant and,
since every point restarts from the co-simulated state, off by only the nonlinearity's effect
over one interval for a nonlinear one (2.4e-8 of the move on the crane, bench/settle.py).
Where there is no linearization (no Model Exchange), the window is co-simulated point by point:
``DENSE_FINE_POINTS`` per fastest period where identified modes give the periods and y_f, else
``DENSE_POINTS`` over a window the spec must give, and without y_f the residual is unknown (nan).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from cosim.errors import BadInput, SimulationFailed

WINDOW_PERIODS = 3  # the default window: this many periods of the slowest flexible mode
DEFAULT_BAND = 0.02  # the default settle band, a fraction of the move
FINE_POINTS = 160  # fine output points per period of the fastest flexible mode (see above)
SYNC_POINTS = 4  # communication points per period of the slowest flexible mode
# The direct design's constraints: |y - y_f| at this many of the fine points per fastest period
# (every FINE_POINTS / DESIGN_POINTS-th); between them a lobe's top can hide by at most
# 1 - cos(pi / 32) = 0.5% of its height, which the final, refined residual then shows.
DESIGN_POINTS = 32
DENSE_POINTS = 2001  # output points of a window co-simulated point by point, periods unknown
# ... and per fastest period where the periods are known: a parabola's vertex then errs by at
# most about 3.5e-5 of the peak (see above)
DENSE_FINE_POINTS = 32
# An eigenvalue is oscillatory (a flexible mode) when |Im| exceeds this fraction of |lambda|.
OSCILLATORY = 1e-9

# The names under which a run's residual and settling time travel beside the FMU's states and
# outputs (cosim.evaluation.runner): parenthesised, so no FMU variable can take them.
RESIDUAL = "(residual)"
SETTLING_TIME = "(settling time)"
# ... and, for identified modes, the modal cost of Eq. 28 fitted to the window (cosim.modes.identify)
MODAL_COST = "(modal cost)"


def flexible_periods(eigenvalues: np.ndarray) -> tuple[float | None, float | None]:
    """Undamped periods 2 pi / |lambda| of the slowest and fastest oscillatory eigenvalues."""
    eigenvalues = np.asarray(eigenvalues, dtype=complex)
    size = np.abs(eigenvalues)
    flexible = size[np.abs(eigenvalues.imag) > OSCILLATORY * np.maximum(size, 1e-300)]
    if flexible.size == 0:
        return None, None
    return 2 * math.pi / float(flexible.min()), 2 * math.pi / float(flexible.max())


@dataclass(frozen=True, eq=False)  # compared and hashed by identity: it holds arrays
class Window:
    """The settle window of one sample: ``duration`` seconds past T, output points every
    ``step`` seconds, communication points every ``intervals``-th of the window.

    ``increments[m]`` = c (expm(A m step) - I) over the states, m = 0 .. points per interval - 1,
    fills the fine grid between communication points from the co-simulated state's offset from
    ``equilibrium``; None: every output point is a communication point. ``target`` is y_f (None:
    the values are y itself, for a caller that fits y_f), ``band`` the settle band's half-width.
    """

    output: str
    duration: float
    step: float
    intervals: int
    target: float | None
    band: float
    increments: np.ndarray | None = field(default=None, repr=False)
    equilibrium: np.ndarray | None = field(default=None, repr=False)
    A: np.ndarray | None = field(default=None, repr=False)
    c: np.ndarray | None = field(default=None, repr=False)
    stride: int = 1  # every stride-th fine point is a design point
    modes: object | None = field(default=None, repr=False)  # identified OutputModes to fit

    def design(self, values: np.ndarray) -> np.ndarray:
        """The fine values at the design points (DESIGN_POINTS per fastest period)."""
        return np.asarray(values)[:: self.stride]

    @property
    def points_per_interval(self) -> int:
        return 1 if self.increments is None else len(self.increments)

    @property
    def communication_points(self) -> np.ndarray:
        """Seconds past T of the points where the run reads the FMU, the window's end last."""
        return self.duration * np.arange(1, self.intervals + 1) / self.intervals

    def whole(self) -> np.ndarray:
        """c (expm(A m step) - I) for every fine point of the window (m = 0 .. all): the window
        propagated from the state at T alone, for a plant judged by superposition (linear)."""
        count = self.intervals * self.points_per_interval + 1
        return _increments(self.A, self.c, self.step, count)


def window_for(model: SettleModel | None, output: str, band: float,
               duration: float | None = None) -> Window:
    """The settle window of a sample with linear view ``model`` (None: no linearization).

    ``duration`` (the spec's ``settle_window``) overrides the default of WINDOW_PERIODS periods
    of the slowest flexible mode; ``band`` is the settle band's half-width in the output's units.
    Raises BadInput where neither gives a duration.
    """
    if model is None:
        if duration is None:
            raise BadInput("the residual after T needs [manoeuvre] settle_window (seconds) for a "
                           "plant without Model Exchange, whose modes cosim cannot linearize")
        return Window(output, float(duration), float(duration) / (DENSE_POINTS - 1),
                      DENSE_POINTS - 1, None, band)
    if model.A is None:  # modes known (identified from responses) but no state matrix
        duration = float(duration) if duration is not None else (
            WINDOW_PERIODS * model.slowest_period)
        points = max(1, math.ceil(DENSE_FINE_POINTS * duration / model.fastest_period))
        return Window(output, duration, duration / points, points, model.y_f, band,
                      stride=max(1, DENSE_FINE_POINTS // DESIGN_POINTS))
    if model.slowest_period is None and duration is None:
        raise BadInput("the plant has no flexible mode at this sample to size the settle window "
                       "by; give [manoeuvre] settle_window (seconds)")
    duration = float(duration) if duration is not None else WINDOW_PERIODS * model.slowest_period
    slowest = model.slowest_period or duration
    fastest = model.fastest_period or duration
    intervals = max(1, math.ceil(SYNC_POINTS * duration / slowest))
    per_interval = max(1, math.ceil(FINE_POINTS * (duration / intervals) / fastest))
    step = duration / (intervals * per_interval)
    increments = _increments(model.A, model.c, step, per_interval)
    return Window(output, duration, step, intervals, model.y_f, band, increments, model.x,
                  model.A, model.c, stride=max(1, FINE_POINTS // DESIGN_POINTS))


def _increments(A: np.ndarray, c: np.ndarray, step: float, count: int) -> np.ndarray:
    """c (expm(A m step) - I) for m = 0 .. count - 1: rows c Phi^m, Phi = expm(A step)."""
    from scipy.linalg import expm

    phi = expm(np.asarray(A) * step)
    rows = np.empty((count, len(c)))
    rows[0] = np.asarray(c, dtype=float)
    done, power = 1, phi  # rows[:done] are c Phi^m; power is Phi^done
    while done < count:  # doubling: rows[done:2 done] = rows[:done] Phi^done
        more = min(done, count - done)
        rows[done:done + more] = rows[:more] @ power
        done += more
        if done < count:
            power = power @ power
    return rows - rows[0]


@dataclass(frozen=True)
class Residual:
    """What a run did in its settle window: ``peak`` of |y - y_f|, the ``settling_time`` after T
    into the band (inf where it has not settled by the window's end, 0 where it never left the
    band), and the fine ``times`` (seconds past T) and ``values`` y - y_f it was read from."""

    peak: float
    settling_time: float
    times: np.ndarray = field(repr=False)
    values: np.ndarray = field(repr=False)


def measure_residual(times: np.ndarray, values: np.ndarray, band: float) -> Residual:
    """The peak of |values| (a parabola through the three samples around each local maximum that
    could be the largest: the sampled peak is off by less than 1 - cos(pi / N) of it) and the
    settling time into ``band`` (linear between the samples where |values| crosses it)."""
    magnitude = np.abs(values)
    peak = float(magnitude.max())
    for i in _candidates(magnitude, peak):
        peak = max(peak, _vertex(magnitude[i - 1], magnitude[i], magnitude[i + 1]))
    outside = np.flatnonzero(magnitude > band)
    if outside.size == 0:
        settling = 0.0
    elif outside[-1] == len(magnitude) - 1:
        settling = math.inf
    else:
        i = outside[-1]
        a, b = magnitude[i], magnitude[i + 1]
        settling = float(times[i] + (times[i + 1] - times[i]) * (a - band) / (a - b))
    return Residual(peak, settling, times, values)


def continue_over(window: Window, start: float, y: float, x: np.ndarray,
                  step: Callable[[float], tuple[float, np.ndarray]], plant) -> Residual:
    """A run's continuation from its end (time ``start``, output ``y``, states ``x``) over
    ``window`` with the input held: ``step(t)`` advances the run to time ``t`` and returns the
    output and states there. At each communication point the output is y there, and between
    points y_k + c (expm(A tau) - I)(x_k - x_eq) from the window's increments (every point
    co-simulated where the window has none); the residual is measured on y - y_f (``values``
    being y itself, with a nan peak and settling time, where y_f is unknown). ``plant`` (its
    ``name`` and ``describe_parameters()``) is named where the values turn non-finite."""
    target = 0.0 if window.target is None else window.target
    blocks = []
    for point in window.communication_points:
        if window.increments is None:
            blocks.append([y - target])
        else:
            blocks.append(y - target + window.increments @ (x - window.equilibrium))
        y, x = step(start + point)
    if not math.isfinite(y) or not np.all(np.isfinite(x)):
        raise SimulationFailed(f"{plant.name} returned non-finite values in the settle window "
                               f"after T with {plant.describe_parameters()}")
    blocks.append([y - target])
    values = np.concatenate(blocks)
    times = window.step * np.arange(len(values))
    if window.target is None:  # y_f unknown: the values are y itself, for a fit of y_f
        return Residual(math.nan, math.nan, times, values)
    return measure_residual(times, values, window.band)


# a sampled lobe top lies below the true one by at most 1 - cos(pi / N) of it at N points per
# fastest period; N >= 32 on every grid here, and twice that margin is kept: only lobes within
# it of the highest sample can hold the peak, and only they are refined
_CANDIDATE_FRACTION = 2 * (1 - math.cos(math.pi / 32))


def _candidates(magnitude: np.ndarray, peak: float) -> np.ndarray:
    inner = magnitude[1:-1]
    local = (inner >= magnitude[:-2]) & (inner >= magnitude[2:])
    local &= inner >= peak * (1 - _CANDIDATE_FRACTION)
    return np.flatnonzero(local) + 1


def _vertex(a: float, b: float, c: float) -> float:
    """The largest value of the parabola through (-1, a), (0, b), (1, c), within [-1, 1]."""
    curvature = a - 2 * b + c
    if curvature >= 0:  # not a maximum (|y - y_f| at a zero crossing, or flat)
        return b
    offset = 0.5 * (a - c) / curvature
    if abs(offset) > 1:
        return b
    return float(b - 0.25 * (a - c) * offset)


@dataclass(frozen=True)
class SettleModel:
    """One sample's linear view for the settle window: the equilibrium of the final reference
    (states ``x``, output value ``y_f``), the state matrix ``A`` and the output's row ``c`` of C
    there, and the periods of its slowest and fastest flexible modes (None without any). Modes
    identified from responses alone give ``y_f`` and the periods with ``A``, ``c``, ``x`` None:
    the window is then co-simulated point by point."""

    parameters: dict[str, float]
    states: list[str]
    x: np.ndarray
    y_f: float
    A: np.ndarray
    c: np.ndarray
    slowest_period: float | None
    fastest_period: float | None
