"""The minimax design of a plant that is nearly, but not quite, linear: solved on each sample's
superposed step responses (cosim.evaluation.runner.SuperposedRunner: final states in closed form,
their gradients exact) corrected to the co-simulation at the current point, then solved again
about the point found, until the co-simulated worst cost stops falling.

At an outer iterate x_k, each sample's co-simulated final state X_j and the superposed one S_j
differ by the defect D_j = X_j - S_j. Its value at x_k and its forward-difference Jacobian there
(the runs of one gradient, restarted from saved FMU states as the plain design takes them) make

    X~_j(x) = S_j(x) + D_j(x_k) + dD_j(x_k) (x - x_k),

a model of X_j that agrees with it in value and gradient at x_k. Eq. 18 over X~ is solved by
SLSQP with exact gradients and no run at all (cosim.robust.minimax.solve_start on a
``CorrectedRunner``); its solution is the next iterate. Where the iteration stands still, the
model's minimax point has the co-simulated problem's values and gradients, so it is a KKT point
of the co-simulated problem: the fixed points are the co-simulated design's. Each outer iteration
costs one gradient's co-simulations (1 + 2n - 2 runs per sample for n impulses) where SLSQP on
the co-simulations takes one gradient per iteration, 20 to 50 of them per start.

The defect's differences are quotients of X - S, not of X alone: S carries the states'
curvature in the impulse times, so what is left in the quotient's truncation error is the
plant's nonlinearity only. Safeguards: an outer step whose co-simulated worst cost is higher is
halved back toward x_k (``HALVINGS`` times at most); the iteration ends when the co-simulated
worst cost falls by less than ``STALL_FRACTION`` (minimax's), or after ``OUTER_ITERATIONS``.
Every cost this returns is co-simulated.

It serves the methods whose cost is a quadratic form in the final states (energy, modal,
observability over linearized modes) and direct, whose constraints are the window's values at
its design points: for it the window values are corrected the same way, each design point's
defect to first order (the superposed window propagates the state at T linearly, the
co-simulated one runs on). Plants qualify where the linearity check found co-simulated and
superposed final states within ``CORRECTION_LIMIT`` of the step's largest change.
"""

from __future__ import annotations

import numpy as np

from cosim.evaluation.runner import (
    Runner,
    RunSetup,
    SuperposedRunner,
    superposed_runner,
    worker_runner,
)
from cosim.robust.minimax import STALL_FRACTION, CandidateCosts, Problem, StartResult, solve_start
from cosim.run.settle import RESIDUAL
from cosim.shapers.filter import Shaper

__all__ = ["CORRECTION_LIMIT", "CorrectedRunner", "HALVINGS", "OUTER_ITERATIONS",
           "solve_corrected", "start_task"]

# The largest discrepancy of the linearity check (relative to the step's largest state change)
# for which designs go this way: the outer iteration converges at a rate of about the relative
# nonlinearity of the costs' curvature, a few iterations at a few per cent.
CORRECTION_LIMIT = 0.05
OUTER_ITERATIONS = 12
HALVINGS = 4
# A corrected solve whose end differs from its start by less than this (relative) stayed put
STILL = 1e-12


class CorrectedRunner:
    """Final states by superposition plus each sample's defect to first order about ``x0`` (see
    the module); for direct the same of each sample's window values at its design points (its
    traces), the residual then their largest magnitude. Shapers with another number of impulses
    than the filter's (the unshaped step) are superposed without correction, which for the step
    itself is its co-simulated response. Its ``runs`` stay 0: it never co-simulates."""

    def __init__(self, superposed: SuperposedRunner, problem: Problem, x0: np.ndarray,
                 defect: np.ndarray, slope: np.ndarray, trace_defects=None, trace_slopes=None):
        self.superposed, self.filter = superposed, problem.filter
        self.samples = list(problem.samples)
        self.names, self.states = superposed.names, superposed.states
        self.x0, self.defect, self.slope = np.asarray(x0, dtype=float), defect, slope
        self.trace_defects, self.trace_slopes = trace_defects, trace_slopes  # [j] per point
        self.residual = self.names.index(RESIDUAL)
        self.runs = 0

    def _offset(self, shaper: Shaper) -> np.ndarray | None:
        if len(shaper.amplitudes) != self.filter.impulses:
            return None
        return self.filter.vector(shaper) - self.x0

    def final_values(self, shapers: list[Shaper], samples: list[dict[str, float]],
                     stop_times: list[float], windows=None, traces: bool = False):
        if list(samples) != self.samples or (windows is not None) != (
                self.trace_defects is not None):
            raise ValueError("a corrected runner answers for its own samples and windows only")
        n = len(self.states)
        if windows is None:
            if traces:
                raise ValueError("traces need the settle windows")
            values = self.superposed.final_values(shapers, samples, stop_times, outputs=False)
        else:
            values, by_sample = self.superposed.final_values(shapers, samples, stop_times,
                                                             windows, traces=True)
        for c, shaper in enumerate(shapers):
            dx = self._offset(shaper)
            if dx is None:
                continue
            values[c, :, :n] += self.defect + self.slope @ dx
            if windows is not None:
                for j in range(len(samples)):
                    by_sample[j][c] += self.trace_defects[j] + self.trace_slopes[j] @ dx
                    values[c, j, self.residual] = np.max(np.abs(by_sample[j][c]))
        if windows is None:
            return values
        return (values, by_sample) if traces else values

    def family_values(self, base: Shaper, variants: list[Shaper], samples, stop_time: float,
                      windows=None, traces: bool = False):
        shapers = [base, *variants]
        return self.final_values(shapers, samples, [stop_time] * len(shapers), windows, traces)

    def sensitivities(self, shaper: Shaper, samples: list[dict[str, float]],
                      stop_time: float) -> np.ndarray:
        """The superposed states' exact derivatives plus the defect's slope."""
        return self.superposed.sensitivities(shaper, samples, stop_time) + self.slope

    def window_sensitivities(self, shaper: Shaper, samples: list[dict[str, float]],
                             stop_time: float, windows) -> list[tuple[np.ndarray, np.ndarray]]:
        """The superposed window values and their exact derivatives, each corrected."""
        parts = self.superposed.window_sensitivities(shaper, samples, stop_time, windows)
        dx = self._offset(shaper)
        return [(e + d + s @ dx, de + s) for (e, de), d, s
                in zip(parts, self.trace_defects, self.trace_slopes)]


def correction(runner: Runner, superposed: SuperposedRunner, truth: CandidateCosts,
               problem: Problem, x: np.ndarray) -> CorrectedRunner:
    """The model of the module about ``x``: the co-simulated final states (and for direct the
    window values) there and at the forward-difference neighbours (one family of runs per
    sample), against the superposed ones."""
    filt, samples = problem.filter, list(problem.samples)
    points = truth.perturbations(x)
    base = filt.shaper(x)
    variants = [filt.shaper(p) for p, _ in points]
    shapers = [base, *variants]
    stops = [problem.stop_time] * len(shapers)
    n = len(runner.states)
    windows = list(problem.windows) if truth.direct else None
    truth.nfev += 1 + len(points)

    def slopes(defect):  # [point, ...] -> [..., parameter]
        return np.stack([(defect[1 + i] - defect[0]) / step
                         for i, (_, step) in enumerate(points)], axis=-1)

    if windows is None:
        exact = runner.family_values(base, variants, samples, problem.stop_time)[..., :n]
        approx = superposed.final_values(shapers, samples, stops, outputs=False)[..., :n]
        defect = exact - approx  # [point, sample, state]
        return CorrectedRunner(superposed, problem, x, defect[0], slopes(defect))
    exact, exact_traces = runner.family_values(base, variants, samples, problem.stop_time,
                                               windows, traces=True)
    approx, approx_traces = superposed.final_values(shapers, samples, stops, windows,
                                                    traces=True)
    defect = exact[..., :n] - approx[..., :n]
    traces = [a - b for a, b in zip(exact_traces, approx_traces)]  # [j][point, design point]
    return CorrectedRunner(superposed, problem, x, defect[0], slopes(defect),
                           [t[0] for t in traces], [slopes(t) for t in traces])


def solve_corrected(runner: Runner, superposed: SuperposedRunner, problem: Problem, label: str,
                    start: Shaper) -> StartResult:
    """Eq. 18 from one start by the outer iteration of the module; the result's costs, worst
    cost and run count are the co-simulation's."""
    filt = problem.filter
    runs_before = runner.runs
    truth = CandidateCosts(runner, problem)

    def worst_at(x: np.ndarray) -> tuple[float, np.ndarray]:
        costs = truth.costs_of([x])[0]
        return float(np.max(truth.weights * costs)), costs

    x = filt.repair(filt.vector(start))
    worst, costs = worst_at(x)
    iterations, falls = 0, []
    success, message = False, (f"the co-simulated worst cost still fell after {OUTER_ITERATIONS} "
                               "corrected solves")
    for outer in range(OUTER_ITERATIONS):
        model = correction(runner, superposed, truth, problem, x)
        inner = solve_start(model, problem, label, filt.shaper(x))
        iterations += inner.nit
        step = filt.vector(inner.shaper) - x
        fell = False
        if np.any(np.abs(step) > STILL * np.maximum(1.0, np.abs(x))):
            # (else the corrected solve stayed where it began: x is its fixed point)
            candidate = x + step
            new, new_costs = worst_at(candidate)
            halvings = 0
            while not new < worst and halvings < HALVINGS:  # (a non-finite cost is not lower)
                step = 0.5 * step
                candidate = filt.repair(x + step)
                new, new_costs = worst_at(candidate)
                halvings += 1
            if new < worst:
                fell = True
                falls.append(worst - new)
                x, worst, costs = candidate, new, new_costs
        settled = not fell or falls[-1] < STALL_FRACTION * worst
        if not settled and len(falls) >= 2 and falls[-1] < falls[-2]:
            # the iteration converges linearly: what the later solves would still take off is
            # about the geometric tail of the last two falls
            settled = falls[-1] ** 2 / (falls[-2] - falls[-1]) < STALL_FRACTION * worst
        if settled:
            success = True
            message = (f"worst cost settled: less than {STALL_FRACTION:g} lower to come after "
                       f"{outer + 1} corrected solves (co-simulated costs, superposed gradients "
                       "corrected by co-simulation)")
            break
    return StartResult(label, filt.shaper(x, problem.method), worst, costs, success, message,
                       iterations, truth.nfev, runner.runs - runs_before)


def start_task(setup: RunSetup, problem: Problem, label: str, start: Shaper) -> StartResult:
    """A task for an executor: one start, solved in this worker against its own plant: on its
    samples' superposed step responses where the problem says so (a linear plant), by the outer
    iteration of this module where it says ``corrected``, else co-simulating every candidate."""
    if problem.superposition:
        runner = superposed_runner(setup, problem.samples, problem.stop_time)
        return solve_start(runner, problem, label, start)
    runner = worker_runner(setup)
    if problem.corrected:
        superposed = superposed_runner(setup, problem.samples, problem.stop_time)
        return solve_corrected(runner, superposed, problem, label, start)
    return solve_start(runner, problem, label, start)
