"""Designs on superposition corrected by co-simulation (cosim.robust.corrected), on the bundled
crane: a nearly linear plant (its co-simulated and superposed final states differ by ~2e-3 of
the step's largest change), the case the corrected path is for.

What must hold: the corrected model agrees with the co-simulation in value and gradient at its
point (so its error is second order in the distance from it); a start designed this way ends
where co-simulating every candidate ends, with a fraction of the runs; its reported costs are
co-simulated; a step the co-simulation finds worse is halved back."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import FMUS

from cosim.evaluation.runner import RunSetup, SuperposedRunner, worker_runner
from cosim.modes.model import sample_model
from cosim.robust import corrected
from cosim.robust.corrected import CorrectedRunner, correction, solve_corrected
from cosim.robust.minimax import CandidateCosts, Filter, Problem, StartResult, solve_start

T = 6.0
PARAMETERS = {"l2": 0.3, "kp": 10.0, "kd": 1.0}


@pytest.fixture(scope="module")
def crane():
    setup = RunSetup.from_file(FMUS / "DoublePendulumCrane.fmu", parameters=PARAMETERS,
                               initial=0.0, final=1.0)
    runner = worker_runner(setup)
    samples = tuple({"ratio": v} for v in (2.0, 5.0, 8.0))
    models = tuple(sample_model(runner.plant, {**PARAMETERS, **s}, "y", 1.0, "E")
                   for s in samples)
    superposed = SuperposedRunner(runner, samples, T)
    return runner, superposed, samples, models


def problem_for(crane, method="modal") -> Problem:
    _, _, samples, models = crane
    return Problem(method, Filter(6, T), samples, np.ones(len(samples)), models,
                   max_iterations=200, tolerance=1e-10)


def states(runner, shapers, samples):
    n = len(runner.states)
    return runner.final_values(shapers, list(samples), [T] * len(shapers))[..., :n]


def test_the_corrected_model_is_first_order_exact_at_its_point(crane):
    """At its point x0 the model's final states are the co-simulated ones (to rounding), and
    along a direction d its error against co-simulation is second order: halving the distance
    quarters it (ratio 4 within 25%: the forward-difference slope adds an error linear in the
    distance, ~1e-3 of it relative, which the two distances here keep below that). The
    superposed states alone are off by the plant's nonlinearity at any distance."""
    runner, superposed, samples, _ = crane
    problem = problem_for(crane)
    filt = problem.filter
    x0 = filt.random_start(np.random.default_rng(7))
    truth = CandidateCosts(runner, problem)
    model = correction(runner, superposed, truth, problem, x0)
    assert isinstance(model, CorrectedRunner)
    at = filt.shaper(x0)
    exact = states(runner, [at], samples)
    scale = np.max(np.abs(exact))
    assert np.max(np.abs(states(model, [at], samples) - exact)) <= 1e-9 * scale
    plain = superposed.final_values([at], list(samples), [T], outputs=False)[..., :exact.shape[-1]]
    assert np.max(np.abs(plain - exact)) > 1e-5 * scale  # the defect the model corrects
    direction = np.random.default_rng(8).normal(size=filt.size)
    direction[:filt.impulses] -= direction[:filt.impulses].mean()  # keep sum A = 1
    errors = []
    for distance in (0.02, 0.01):
        shaper = filt.shaper(x0 + distance * direction)
        errors.append(np.max(np.abs(states(model, [shaper], samples)
                                    - states(runner, [shaper], samples))))
    assert 3.0 <= errors[0] / errors[1] <= 5.0, errors


def test_corrected_gradients_match_forward_differences_of_the_cosimulation(crane):
    """The model's state sensitivities at its point (exact superposed ones plus the defect's
    slope) against central differences of the co-simulated final states: they agree to 1e-4 of
    the largest sensitivity (the model's slope is a forward difference with step 1e-5; its
    truncation is that step times the defect's curvature, the co-simulation's rounding over the
    step about 1e-8 / 1e-5 of a state's change)."""
    runner, superposed, samples, _ = crane
    problem = problem_for(crane)
    filt = problem.filter
    x0 = filt.random_start(np.random.default_rng(11))
    model = correction(runner, superposed, CandidateCosts(runner, problem), problem, x0)
    analytic = model.sensitivities(filt.shaper(x0), list(samples), T)  # [sample, state, param]
    central = np.empty_like(analytic)
    h = 1e-4
    for i in range(filt.size):
        up, down = x0.copy(), x0.copy()
        up[i] += h
        down[i] -= h
        pair = states(runner, [filt.shaper(up), filt.shaper(down)], samples)
        central[..., i] = (pair[0] - pair[1]) / (2 * h)
    assert np.max(np.abs(analytic - central)) <= 1e-4 * np.max(np.abs(central))


@pytest.mark.parametrize("method", ["modal", "energy"])
def test_a_corrected_start_ends_where_cosimulating_every_candidate_ends(crane, method):
    """One start from a seeded random point, solved both ways: the worst costs agree to 0.1%
    (each is a local minimax point of the same co-simulated problem, found to the optimizer's
    tolerance with forward-difference gradients whose noise is ~1e-3 relative), the corrected
    one co-simulated (its reported costs are the co-simulated costs of its shaper), with less
    than a third of the runs."""
    runner, superposed, samples, _ = crane
    problem = problem_for(crane, method)
    start = problem.filter.shaper(problem.filter.random_start(np.random.default_rng(5)))
    plain = solve_start(runner, problem, "random", start)
    fast = solve_corrected(runner, superposed, problem, "random", start)
    assert fast.success, fast.message
    assert fast.worst == pytest.approx(plain.worst, rel=1e-3)
    again = CandidateCosts(runner, problem).costs_of([problem.filter.vector(fast.shaper)])[0]
    assert np.allclose(fast.costs, again, rtol=1e-9, atol=0)
    assert fast.worst == pytest.approx(float(np.max(again)), rel=1e-12)
    assert fast.runs < plain.runs / 3, (fast.runs, plain.runs)


def test_a_step_the_cosimulation_finds_worse_is_halved_back(crane, monkeypatch):
    """A corrected solve that lands somewhere worse (here: forced, its first answer moved far
    past the corrected optimum) is halved back toward the current point until the co-simulated
    worst cost is lower: the next outer iteration starts at x0 + (far - x0) / 2^k, k in 1..4,
    and the iteration ends at a point better than its start."""
    runner, superposed, samples, _ = crane
    problem = problem_for(crane)
    filt = problem.filter
    start = filt.shaper(filt.random_start(np.random.default_rng(5)))
    x0 = filt.repair(filt.vector(start))
    begun, far = [], []

    def misled(model, problem_, label, shaper):
        begun.append(filt.vector(shaper))
        result = solve_start(model, problem_, label, shaper)
        if not far:
            x = filt.vector(shaper)
            far.append(filt.repair(x + 8.0 * (filt.vector(result.shaper) - x)))
            return StartResult(label, filt.shaper(far[0]), result.worst, result.costs,
                               result.success, result.message, result.nit, result.nfev, 0)
        return result

    monkeypatch.setattr(corrected, "solve_start", misled)
    result = solve_corrected(runner, superposed, problem, "random", start)
    truth = CandidateCosts(runner, problem)
    worst = {name: float(np.max(truth.costs_of([x])[0])) for name, x in
             (("start", x0), ("far", far[0]))}
    assert worst["far"] > worst["start"], worst  # the far point itself is not taken
    assert len(begun) >= 2
    fractions = [0.5 ** k for k in range(1, corrected.HALVINGS + 1)]
    assert any(np.allclose(begun[1], filt.repair(x0 + f * (far[0] - x0)), rtol=0, atol=1e-12)
               for f in fractions), (begun[1], x0, far[0])
    assert result.worst < worst["start"]


def test_direct_window_values_are_corrected_to_first_order(crane):
    """For direct the model corrects each sample's window values at its design points the same
    way: at its point they are the co-simulated ones (to the co-simulation's own rounding),
    and along a direction their error is second order in the distance (halving it quarters the
    error, 4 within 25%), where the superposed window alone (propagated linearly from the state
    at T) is off by the plant's nonlinearity."""
    from cosim.modes.model import settle_model
    from cosim.run.settle import window_for

    runner, superposed, samples, _ = crane
    samples = samples[:2]
    windows = tuple(window_for(settle_model(runner.plant, {**PARAMETERS, **s}, "y", 1.0), "y",
                               0.02) for s in samples)
    filt = Filter(6, T)
    problem = Problem("direct", filt, samples, np.ones(len(samples)), None, windows=windows)
    x0 = filt.random_start(np.random.default_rng(7))
    model = correction(runner, superposed, CandidateCosts(runner, problem), problem, x0)

    def traces(source, shaper):
        _, by_sample = source.final_values([shaper], list(samples), [T], list(windows),
                                           traces=True)
        return np.concatenate([t[0] for t in by_sample])

    at = filt.shaper(x0)
    exact = traces(runner, at)
    scale = np.max(np.abs(exact))
    assert np.max(np.abs(traces(model, at) - exact)) <= 1e-9 * scale
    assert np.max(np.abs(traces(superposed, at) - exact)) > 1e-4 * scale
    direction = np.random.default_rng(8).normal(size=filt.size)
    direction[:filt.impulses] -= direction[:filt.impulses].mean()
    errors = []
    for distance in (0.02, 0.01):
        shaper = filt.shaper(x0 + distance * direction)
        errors.append(np.max(np.abs(traces(model, shaper) - traces(runner, shaper))))
    assert 3.0 <= errors[0] / errors[1] <= 5.0, errors
    # the model's own derivatives are those of its values (what SLSQP is given)
    (e, de), = model.window_sensitivities(at, list(samples), T, list(windows))[:1]
    assert np.allclose(e, traces(model, at)[:len(e)], rtol=0, atol=1e-12 * scale)
