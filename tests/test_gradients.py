"""Closed-form gradients of the minimax costs (cosim.robust.minimax.CandidateCosts.exact_jacobian)
against difference quotients of the same costs, on both bundled plants: where the candidates'
final states come from superposed step responses (cosim.evaluation.runner.SuperposedRunner), the
derivatives with respect to each amplitude and each switching time follow from the step
response and its time derivative, and a design's cost is a quadratic form in those states.

The crane fails the linearity check, so its designs co-simulate (forward differences there);
the superposed costs are still a smooth function of the shaper whose derivative the closed form
must give, which is what is compared on it."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import FMUS

from cosim.evaluation.runner import RunSetup, SuperposedRunner, worker_runner
from cosim.modes.model import sample_model
from cosim.robust import minimax
from cosim.robust.minimax import CandidateCosts, Filter, Problem

PLANTS = {
    # FMU, fixed parameters, the uncertain one and its samples, T
    "oscillator": ("ThreeMassOscillator.fmu", {"kp": 5.0, "kd": 0.1}, "k", (0.6, 1.0, 1.4), 12.0),
    "crane": ("DoublePendulumCrane.fmu", {"l2": 0.3, "kp": 10.0, "kd": 1.0}, "ratio",
              (2.0, 8.0), 6.0),
}


@pytest.fixture(scope="module", params=sorted(PLANTS))
def plant(request):
    name, parameters, uncertain, values, T = PLANTS[request.param]
    setup = RunSetup.from_file(FMUS / name, parameters=parameters, initial=0.0, final=1.0)
    runner = worker_runner(setup)
    samples = tuple({uncertain: v} for v in values)
    models = tuple(sample_model(runner.plant, {**parameters, **s}, "y", 1.0, "E")
                   for s in samples)
    return request.param, SuperposedRunner(runner, samples, T), samples, models, T



def central_differences(costs: CandidateCosts, x: np.ndarray, h: float) -> np.ndarray:
    """``[constraint, parameter]``: central differences of the scaled constraints at ``x``."""
    columns = []
    for i in range(len(x)):
        up, down = x.copy(), x.copy()
        up[i] += h
        down[i] -= h
        columns.append((costs.scaled(up).copy() - costs.scaled(down).copy()) / (2 * h))
    return np.stack(columns, axis=1)

@pytest.mark.parametrize("method", ["energy", "modal", "observability"])
def test_closed_form_gradient_matches_difference_quotients(plant, method):
    name, runner, samples, models, T = plant
    filt = Filter(6, T)
    problem = Problem(method, filt, samples, np.ones(len(samples)), models)
    costs = CandidateCosts(runner, problem)
    assert costs.exact  # superposed runs and a quadratic cost: no differences needed
    rng = np.random.default_rng(3)
    x = filt.random_start(rng)
    exact = costs.exact_jacobian(x)
    # central differences of the same (superposed) costs, a step where their truncation and
    # rounding are both far below the agreement asked
    central = central_differences(costs, x, 1e-4)
    scale = np.max(np.abs(exact), axis=1, keepdims=True)
    assert np.max(np.abs(exact - central) / scale) < 1e-5, (name, method)
    # and the forward differences the optimizer used before (and still uses elsewhere) agree
    # to their own truncation error, the step times the curvature
    minimax.EXACT_GRADIENTS = False
    try:
        forward = CandidateCosts(runner, problem)
        assert not forward.exact
        quotients = forward.scaled_jacobian(x)
    finally:
        minimax.EXACT_GRADIENTS = True
    assert np.max(np.abs(exact - quotients) / scale) < 1e-3, (name, method)
    assert np.max(np.abs(exact)) > 0  # a gradient that says something


def test_co_simulated_costs_keep_forward_differences(plant):
    name, runner, samples, models, T = plant
    problem = Problem("modal", Filter(6, T), samples, np.ones(len(samples)), models)
    costs = CandidateCosts(worker_runner(runner.setup), problem)  # a run per candidate
    assert not costs.exact and costs.exact_jacobian(Filter(6, T).random_start(
        np.random.default_rng(0))) is None


def test_direct_closed_form_gradient_matches_difference_quotients(plant):
    """direct's constraints w_j |y_j(t_m) - y_f,j| at every design point of every window, on
    superposed runs: their closed-form derivatives (the window's propagation of the state
    sensitivities, chained with the output's partials and |.|'s sign) against central
    differences of the same superposed constraints, to 1e-5 of the largest derivative (rows
    whose value is within 1e-6 of the largest of 0 are left out: |.| has no derivative
    there, and no such point is ever an active constraint)."""
    from cosim.modes.model import settle_model
    from cosim.run.settle import window_for

    name, runner, samples, models, T = plant
    parameters = PLANTS[name][1]
    windows = tuple(window_for(settle_model(runner.runner.plant, {**parameters, **s}, "y", 1.0),
                               "y", 0.02) for s in samples)
    filt = Filter(6, T)
    problem = Problem("direct", filt, samples, np.ones(len(samples)), None, windows=windows)
    costs = CandidateCosts(runner, problem)
    assert costs.exact
    x = filt.random_start(np.random.default_rng(4))
    exact = costs.exact_jacobian(x)
    base = costs.scaled(x).copy()
    assert exact.shape == (len(base), filt.size)
    central = central_differences(costs, x, 1e-6)
    away = base > 1e-6 * np.max(base)
    scale = np.max(np.abs(exact[away]))
    assert np.max(np.abs(exact[away] - central[away])) / scale < 1e-5, name
    assert away.sum() > 0.9 * len(base)  # the comparison covers nearly every point
