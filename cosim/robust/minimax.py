"""The minimax time-delay filter (Eq. 18): the amplitudes and switching times of Eq. 16 that make
the worst cost over the uncertainty samples as small as possible.

In epigraph form: minimise s over (A_0..A_{n-1}, t_1..t_{n-2}, s) subject to
w_j cost_j(A, t) <= s for every sample j (w_j its probability weight, 1 for uniform), sum A_i = 1,
t_0 = 0 < t_1 < ... < t_{n-1} = T with the minimum spacing between neighbours, and the amplitude
bounds; solved with scipy.optimize's SLSQP from several seeded starts, the best kept. Each
candidate's costs come from co-simulating the plant at every sample (cosim.evaluation.runner); their
gradients from forward differences, or in closed form where candidates are superposed. Each
start is one task (cosim.robust.corrected.start_task), run whole inside one worker process
against that worker's own plant: the starts are independent, so they spread over the workers
with no traffic per candidate.

``direct`` minimises the worst-case residual after T, max_j w_j max_t |y_j(t) - y_f,j| over the
settle windows (cosim.run.settle). The inner max over time is not smooth (the lobe that is highest
changes as the shaper changes, and at the minimax several are equally high), so it goes into the
epigraph too, as a semi-infinite program discretised on fixed time points: w_j |y_j(t_m) - y_f,j|
<= s for every sample j and every design point t_m of its window (DESIGN_POINTS per period of
the fastest mode). Each constraint is a smooth function of the shaper wherever y_j(t_m) is not
0, and those where it is are far from active. A smooth bound on the peak (a p-norm or log-sum-exp
over t) would need one constraint per sample but either overestimates the peak by a factor that
depends on how many points lie near it, or becomes as stiff as the max itself when made tight;
the points cost nothing extra to get (one run gives the whole window), and the lobes' tops can
hide between them by at most 0.5% of their height. The design's reported worst cost is the
refined peak of every window, as evaluations measure it.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from cosim.errors import BadInput
from cosim.evaluation.runner import Runner
from cosim.modes.model import SampleModel
from cosim.robust.costs import CostModel
from cosim.run.settle import Window
from cosim.shapers.filter import Shaper

# Forward-difference steps on amplitudes and on times [s]. The plant's integrator is good to
# ~1e-8 relative, so a step of 1e-5 keeps the noise in a difference quotient near 1e-3 of the
# state's sensitivity, while the truncation error (the step times the curvature) stays smaller.
AMPLITUDE_STEP = 1e-5
TIME_STEP = 1e-5
# A start ends when its iterates' worst cost has not come down by this fraction over this many
# iterations; past that SLSQP only creeps (seen on both bundled plants).
STALL_ITERATIONS = 30
# Gradients in closed form where they can be had (superposed step responses and a cost that is
# a quadratic form in the states); False: forward differences everywhere.
EXACT_GRADIENTS = True
STALL_FRACTION = 1e-6
# A start's costs do not move with the impulse times where their differences are below this
# fraction of the amplitudes' (a plant stepping in whole fixed steps, see Problem.time_grid)
QUANTIZED = 1e-6


@dataclass(frozen=True)
class Filter:
    """The shape of the filter sought: ``impulses`` impulses from 0 to ``final_time`` with at
    least ``min_spacing`` between neighbours, amplitudes within ``amplitude_bounds``."""

    impulses: int
    final_time: float
    amplitude_bounds: tuple[float, float] = (0.0, 1.0)
    min_spacing: float = 0.0

    @property
    def size(self) -> int:
        return 2 * self.impulses - 2  # amplitudes and interior times

    def shaper(self, x: np.ndarray, method: str = "custom") -> Shaper:
        return Shaper(self.amplitudes(x), _strictly_ascending(self.times(x)), method)

    def amplitudes(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x[: self.impulses], dtype=float)

    def times(self, x: np.ndarray) -> np.ndarray:
        return np.concatenate([[0.0], x[self.impulses:], [self.final_time]])

    def vector(self, shaper: Shaper) -> np.ndarray:
        return np.concatenate([shaper.amplitudes, shaper.times[1:-1]])

    def repair(self, x: np.ndarray) -> np.ndarray:
        """The nearest admissible point: amplitudes in bounds summing to one, times ordered with
        the minimum spacing (SLSQP ends within its tolerance of the constraints, not on them)."""
        x = np.array(x, dtype=float)
        low, high = self.amplitude_bounds
        a = np.clip(x[: self.impulses], low, high)
        for _ in range(50):  # spread the sum's error over the amplitudes that can take it
            error = 1.0 - a.sum()
            if abs(error) < 1e-15:
                break
            free = (a < high) if error > 0 else (a > low)
            if not free.any():
                break
            a[free] += error / free.sum()
            a = np.clip(a, low, high)
        t = self.times(x)
        for i in range(1, self.impulses - 1):
            t[i] = max(t[i], t[i - 1] + self.min_spacing)
        for i in range(self.impulses - 2, 0, -1):
            t[i] = min(t[i], t[i + 1] - self.min_spacing)
        x[: self.impulses] = a
        x[self.impulses:] = t[1:-1]
        return x

    def random_start(self, rng: np.random.Generator) -> np.ndarray:
        low, high = self.amplitude_bounds
        a = rng.dirichlet(np.ones(self.impulses))
        a = low + (min(high, 1.0) - low) * a
        gaps = rng.dirichlet(np.full(self.impulses - 1, 2.0))
        free = self.final_time - self.min_spacing * (self.impulses - 1)
        t = np.cumsum(self.min_spacing + free * gaps)[:-1]
        return self.repair(np.concatenate([a, t]))

    def admissible(self, shaper: Shaper) -> Shaper:
        """``shaper`` fitted to this filter, to start the optimizer from a classic shaper: times
        scaled into [0, T], a zero impulse added at T, then the smallest impulses merged into
        their nearer neighbour (or zero impulses put into the widest gaps) to make the count."""
        a, t = list(shaper.amplitudes), list(shaper.times)
        T = self.final_time
        if t[-1] > T:
            t = [v * T / t[-1] for v in t]
        if t[-1] < T:
            a.append(0.0)
            t.append(T)
        t[0] = 0.0
        while len(a) > self.impulses:
            i = 1 + int(np.argmin(a[1:-1]))  # the first and last impulse stay at 0 and T
            j = i - 1 if t[i] - t[i - 1] < t[i + 1] - t[i] else i + 1
            if 0 < j < len(a) - 1 and a[i] + a[j] > 0:
                t[j] = (a[i] * t[i] + a[j] * t[j]) / (a[i] + a[j])
            a[j] += a[i]
            del a[i], t[i]
        while len(a) < self.impulses:
            i = int(np.argmax(np.diff(t)))
            a.insert(i + 1, 0.0)
            t.insert(i + 1, 0.5 * (t[i] + t[i + 1]))
        x = np.concatenate([a, t[1:-1]])
        return self.shaper(self.repair(x), shaper.method)


@dataclass(frozen=True)
class Problem:
    """One method's minimax problem, everything a worker needs to solve it from a start."""

    method: str
    filter: Filter
    samples: tuple[dict[str, float], ...]
    weights: np.ndarray
    models: tuple[SampleModel, ...] | None
    stop_time: float | None = None
    max_iterations: int = 200
    tolerance: float = 1e-10
    superposition: bool = False  # candidates by superposed step responses (linear plants only)
    # candidates co-simulated, the search guided by superposition corrected to the co-simulation
    # (cosim.robust.corrected: nearly linear plants, methods whose cost is quadratic in states)
    corrected: bool = False
    # each sample's settle window: direct minimises the residual in it, and the modal method on
    # identified modes fits its cost to the output there
    windows: tuple[Window, ...] | None = None
    # the fixed internal step of a Co-Simulation whose output is piecewise constant in the
    # impulse times (cosim.control.interface.fixed_step): impulse times are put on its grid and
    # their differences taken over one whole step
    time_grid: float | None = None

    def __post_init__(self):
        if self.stop_time is None:
            object.__setattr__(self, "stop_time", self.filter.final_time)


@dataclass
class StartResult:
    """One start's outcome (after scipy.optimize's OptimizeResult)."""

    start: str
    shaper: Shaper
    worst: float  # max_j w_j cost_j at the (repaired) end point
    costs: np.ndarray  # cost_j at each sample, unweighted
    success: bool
    message: str
    nit: int
    nfev: int  # candidates whose costs were computed (a gradient counts its perturbed points)
    runs: int  # co-simulations


@dataclass
class DesignResult:
    """What one minimax design did: the best of its starts."""

    method: str
    shaper: Shaper
    worst: float  # max_j w_j cost_j on the design samples
    costs: np.ndarray  # cost_j at each design sample, unweighted
    success: bool
    message: str
    nfev: int
    runs: int
    starts: list[StartResult] = field(default_factory=list)
    added_samples: list[dict[str, float]] = field(default_factory=list)  # by exchange rounds

    def after(self, previous: DesignResult, added: list[dict[str, float]]) -> DesignResult:
        """This design, solved again from ``previous`` with the ``added`` samples (an exchange
        round), carrying the earlier starts and their effort along."""
        self.starts = previous.starts + self.starts
        self.runs += previous.runs
        self.nfev += previous.nfev
        self.added_samples = previous.added_samples + list(added)
        return self

    def __str__(self) -> str:
        state = "converged" if self.success else "did not converge"
        return (f"{self.method}: worst cost {self.worst:.6g} ({state}: {self.message}; "
                f"{len(self.starts)} starts, {self.runs} co-simulations)")


class CandidateCosts:
    """The costs of candidates, computed in batches and remembered for the point last asked, and
    their gradients (``scaled_jacobian``: in closed form where ``exact``, else by forward
    differences)."""

    def __init__(self, runner: Runner, problem: Problem):
        self.runner = runner
        self.cost_model = CostModel(runner.names, list(problem.models or []))
        self.method = problem.method
        self.direct = problem.method == "direct"
        self.windows = list(problem.windows) if problem.windows else None
        if self.direct and self.windows is None:
            raise BadInput("the direct method needs each sample's settle window")
        self.filter = filt = problem.filter
        self.samples = list(problem.samples)
        self.weights = np.asarray(problem.weights, dtype=float)
        self.stop_time = problem.stop_time
        self.nfev = 0
        step = self.costs_of([None], [Shaper.step()])[0]
        # s is measured against the unshaped step's worst cost, so that it starts near 1
        self.scale = float(np.max(self.weights * step)) or 1.0
        self._point: bytes | None = None
        self._costs: np.ndarray | None = None
        self._jacobian_point: bytes | None = None
        self._jacobian: np.ndarray | None = None
        self.grid = problem.time_grid
        steps = [AMPLITUDE_STEP] * filt.impulses + [self.grid or TIME_STEP] * (filt.impulses - 2)
        self.steps = np.array(steps)
        # closed-form gradients where the runner and the cost allow them (exact_jacobian), else
        # forward differences; EXACT_GRADIENTS = False forces the differences (a check)
        self.exact = EXACT_GRADIENTS and (
            (self.direct and getattr(runner, "window_sensitivities", None) is not None)
            or (not self.direct and getattr(runner, "sensitivities", None) is not None
                and self.cost_model.quadratic(self.method)))

    def costs_of(self, xs: list[np.ndarray], shapers: list[Shaper] | None = None) -> np.ndarray:
        """Unweighted costs ``[candidate, sample]``."""
        if shapers is None:
            shapers = [self._shaper(x) for x in xs]
        values = self.runner.final_values(shapers, self.samples, [self.stop_time] * len(xs),
                                          self.windows)
        self.nfev += len(xs)
        return self.cost_model.costs(values, self.method)

    def _constraints(self, values: np.ndarray, traces: list[np.ndarray] | None) -> np.ndarray:
        """``[candidate, k]``: the weighted costs w_j cost_j, or for direct w_j |y_j(t_m) -
        y_f,j| at every design point of every sample's window."""
        if not self.direct:
            return self.weights * self.cost_model.costs(values, self.method)
        return np.concatenate([w * np.abs(t) for w, t in zip(self.weights, traces)], axis=1)

    def _shaper(self, x: np.ndarray) -> Shaper:
        return Shaper(self.filter.amplitudes(x),
                      _strictly_ascending(on_grid(self.filter.times(x), self.grid)))

    def scaled(self, x: np.ndarray) -> np.ndarray:
        key = x.tobytes()
        if key != self._point:
            if self.direct:
                values, traces = self.runner.final_values([self._shaper(x)], self.samples,
                                                          [self.stop_time], self.windows,
                                                          traces=True)
                self.nfev += 1
            else:
                values, traces = self.runner.final_values([self._shaper(x)], self.samples,
                                                          [self.stop_time], self.windows), None
                self.nfev += 1
            self._costs = self._constraints(values, traces)[0] / self.scale
            self._point = key
        return self._costs

    def exact_jacobian(self, x: np.ndarray) -> np.ndarray | None:
        """d (w_j cost_j / scale) / d x in closed form where the runner superposes step
        responses (its state sensitivities, cosim.evaluation.runner.SuperposedRunner) and the
        method's cost is a quadratic form in the states, or for direct the window's values at
        its design points (their sensitivities, chained with |.|'s sign); None elsewhere
        (forward differences then)."""
        shaper = self._shaper(x)
        if self.direct:  # w_j |e_j(t_m)| at every design point: w_j sign(e) de/dx
            window_sensitivities = getattr(self.runner, "window_sensitivities", None)
            if window_sensitivities is None:
                return None
            parts = window_sensitivities(shaper, self.samples, self.stop_time, self.windows)
            return np.concatenate([w * np.sign(e)[:, None] * de for w, (e, de)
                                   in zip(self.weights, parts)], axis=0) / self.scale
        sensitivities = getattr(self.runner, "sensitivities", None)
        if sensitivities is None or not self.cost_model.quadratic(self.method):
            return None
        values = self.runner.final_values([shaper], self.samples, [self.stop_time])[0]
        gradient = self.cost_model.state_gradient(values, self.method)
        dx = sensitivities(shaper, self.samples, self.stop_time)  # [j, state, parameter]
        return self.weights[:, None] * np.einsum("jk,jki->ji", gradient, dx) / self.scale

    def scaled_jacobian(self, x: np.ndarray) -> np.ndarray:
        key = x.tobytes()
        if key != self._jacobian_point and self.exact:
            self._jacobian = self.exact_jacobian(x)
            self._jacobian_point = key
        if key != self._jacobian_point:
            base = self.scaled(x)
            points = self.perturbations(x)
            base_shaper = self._shaper(x)
            variants = [self._shaper(p) for p, _ in points]
            if self.direct:
                values, traces = self.runner.family_values(base_shaper, variants, self.samples,
                                                           self.stop_time, self.windows,
                                                           traces=True)
                traces = [t[1:] for t in traces]
            else:
                values, traces = self.runner.family_values(base_shaper, variants, self.samples,
                                                           self.stop_time, self.windows), None
            self.nfev += len(points)
            perturbed = self._constraints(values[1:], traces) / self.scale
            self._jacobian = np.stack([(perturbed[i] - base) / step
                                       for i, (_, step) in enumerate(points)], axis=1)
            self._jacobian_point = key
        return self._jacobian

    def perturbations(self, x: np.ndarray) -> list[tuple[np.ndarray, float]]:
        """The forward-difference neighbours of ``x``, one per parameter, each with its signed
        step (down where up would cross a neighbouring time or T)."""
        points = []
        for i, h in enumerate(self.steps):
            step = h if self._can_step_up(x, i, h) else -h
            p = np.array(x, dtype=float)
            p[i] += step
            points.append((p, step))
        return points

    def _can_step_up(self, x: np.ndarray, i: int, h: float) -> bool:
        """A time step may not cross its neighbour or T (the run needs ascending times)."""
        n = self.filter.impulses
        if i < n:
            return True
        t = self.filter.times(x)
        k = i - n + 1
        return t[k] + h < t[k + 1]


def on_grid(times: np.ndarray, grid: float | None) -> np.ndarray:
    """The impulse times but the last (T) rounded to whole multiples of ``grid`` (None: as
    they are)."""
    if not grid:
        return np.asarray(times, dtype=float)
    t = np.array(times, dtype=float)
    t[:-1] = np.minimum(np.round(t[:-1] / grid) * grid, t[-1])
    return t


def _strictly_ascending(t: np.ndarray) -> np.ndarray:
    """Times a hair apart where an optimizer's iterate made two equal (zero minimum spacing)."""
    t = np.array(t, dtype=float)
    for i in range(1, len(t)):
        if t[i] <= t[i - 1]:
            t[i] = np.nextafter(t[i - 1], np.inf)
    return t


def solve_start(runner: Runner, problem: Problem, label: str, start: Shaper) -> StartResult:
    """Solve Eq. 18 from one start, running the plant with ``runner``."""
    filt = problem.filter
    runs_before = runner.runs
    costs = CandidateCosts(runner, problem)
    n = filt.impulses
    size = filt.size

    def objective(z):
        return z[-1]

    def objective_gradient(z):
        g = np.zeros_like(z)
        g[-1] = 1.0
        return g

    def worst_gap(z):
        return z[-1] - costs.scaled(z[:-1])

    def worst_gap_jacobian(z):
        J = costs.scaled_jacobian(z[:-1])
        return np.hstack([-J, np.ones((J.shape[0], 1))])

    ordering = np.zeros((n - 1, size + 1))
    ordering_offset = np.zeros(n - 1)
    # t_{k+1} - t_k - spacing >= 0 for k = 0..n-2, with t_0 = 0 and t_{n-1} = T fixed
    for k in range(n - 1):
        if k + 1 <= n - 2:
            ordering[k, n + k] = 1.0
        else:
            ordering_offset[k] += filt.final_time
        if k >= 1:
            ordering[k, n + k - 1] = -1.0
        ordering_offset[k] -= filt.min_spacing
    constraints = [
        {"type": "ineq", "fun": worst_gap, "jac": worst_gap_jacobian},
        {"type": "eq", "fun": lambda z: np.sum(z[:n]) - 1.0,
         "jac": lambda z: np.concatenate([np.ones(n), np.zeros(size + 1 - n)])},
        {"type": "ineq", "fun": lambda z: ordering @ z + ordering_offset,
         "jac": lambda z: ordering},
    ]
    low, high = filt.amplitude_bounds
    bounds = [(low, high)] * n + [(0.0, filt.final_time)] * (n - 2) + [(0.0, None)]
    x0 = filt.repair(filt.vector(start))
    z0 = np.concatenate([x0, [float(np.max(costs.scaled(x0)))]])
    # a start whose costs do not move with any impulse time (an FMU stepping in whole fixed
    # steps, its grid unknown) cannot be said to have converged in them: their differences are
    # rounding, a millionth of the amplitudes' at most
    jacobian = np.abs(costs.scaled_jacobian(x0))
    frozen = n > 2 and bool(np.max(jacobian[:, n:], initial=0.0)
                            <= QUANTIZED * np.max(jacobian[:, :n], initial=0.0))
    history = []

    def stall(z):
        """SLSQP often creeps on long after the worst cost has settled: stop it there. The
        measure is the iterate's true worst cost, not s, which runs below it while infeasible."""
        history.append(float(np.max(costs.scaled(z[:-1]))))
        if len(history) > STALL_ITERATIONS:
            before = min(history[:-STALL_ITERATIONS])
            if min(history[-STALL_ITERATIONS:]) > before * (1 - STALL_FRACTION):
                raise StopIteration

    from scipy.optimize import OptimizeWarning, minimize  # a design's workers alone need it

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OptimizeWarning)
        warnings.simplefilter("ignore", RuntimeWarning)
        solution = minimize(objective, z0, jac=objective_gradient, method="SLSQP",
                            bounds=bounds, constraints=constraints, callback=stall,
                            options={"maxiter": problem.max_iterations, "ftol": problem.tolerance})
    success, message = bool(solution.success), str(solution.message)
    if "StopIteration" in message:
        success = True
        message = (f"worst cost settled: less than {STALL_FRACTION:g} lower over the last "
                   f"{STALL_ITERATIONS} iterations")
    if frozen:
        success = False
        message = ("the costs did not change with any impulse time at the start: the plant's "
                   "output is piecewise constant in them (a fixed-step Co-Simulation?), so the "
                   "times were not optimised")
    x = filt.repair(solution.x[:-1])
    if costs.grid:  # the design as it was optimised: its times on the grid
        x[n:] = on_grid(np.concatenate([filt.times(x)[1:-1], [filt.final_time]]),
                        costs.grid)[:-1]
    end_costs = costs.costs_of([x])[0]
    worst = float(np.max(costs.weights * end_costs))
    if not math.isfinite(worst):
        worst = math.inf
    return StartResult(label, filt.shaper(x, problem.method), worst, end_costs, success,
                       message, int(solution.nit), costs.nfev, runner.runs - runs_before)


def best_of(method: str, results: list[StartResult]) -> DesignResult:
    """The design from its starts' outcomes: the lowest worst cost, the earlier start on a tie
    (so the outcome never depends on which start finished first)."""
    best = min(results, key=lambda r: r.worst)
    return DesignResult(
        method=method,
        shaper=Shaper(best.shaper.amplitudes, best.shaper.times, method),
        worst=best.worst,
        costs=best.costs,
        success=best.success,
        message=best.message,
        nfev=sum(r.nfev for r in results),
        runs=sum(r.runs for r in results),
        starts=list(results),
    )


def minimax(runner: Runner, problem: Problem, starts: list[tuple[str, Shaper]]) -> DesignResult:
    """Solve Eq. 18 from each start in this process, one after another; keep the best."""
    return best_of(problem.method, [solve_start(runner, problem, label, shaper)
                                    for label, shaper in starts])
