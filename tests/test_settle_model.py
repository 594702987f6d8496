"""The settle window's view of a sample (cosim.modes.model.settle_model): Newton's method on the
FMU's directional derivatives, checked against central differences, gives the same x, A, c and
y_f as the sample's full linearization; where Newton does not converge, the equilibrium solve
and central differences give the same view to their own accuracy."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import FMUS

from cosim.evaluation.runner import RunSetup, worker_runner
from cosim.modes.linearize import equilibrium, newton_view, output_jacobian
from cosim.modes.model import sample_model, settle_model

PLANTS = {
    "oscillator": ("ThreeMassOscillator.fmu", {"kp": 5.0, "kd": 0.1, "k": 0.6}),
    "crane": ("DoublePendulumCrane.fmu", {"l2": 0.3, "kp": 10.0, "kd": 1.0, "ratio": 8.0}),
}


@pytest.fixture(scope="module", params=sorted(PLANTS))
def plant(request):
    name, parameters = PLANTS[request.param]
    setup = RunSetup.from_file(FMUS / name, parameters=parameters, initial=0.0, final=1.0)
    return worker_runner(setup).plant, parameters


def test_settle_model_is_the_linearizations_window(plant):
    plant, parameters = plant
    quick = settle_model(plant, parameters, "y", 1.0)
    full = sample_model(plant, parameters, "y", 1.0).settle
    assert np.max(np.abs(quick.x - full.x)) < 1e-12 * max(1.0, np.max(np.abs(full.x)))
    assert np.max(np.abs(quick.A - full.A)) < 1e-9 * np.max(np.abs(full.A))
    assert np.max(np.abs(quick.c - full.c)) < 1e-9
    assert abs(quick.y_f - full.y_f) < 1e-12
    assert quick.slowest_period == pytest.approx(full.slowest_period, rel=1e-9)


def test_without_newton_the_differences_give_the_same_view(plant):
    plant, parameters = plant
    plant.set_parameters(parameters)
    functions = plant.model_functions()
    try:
        u = np.array([1.0])
        # no Newton step allowed from rest at r = 0: not converged, so the caller falls back
        assert newton_view(functions, u, ["y"], iterations=0) is None
        x, A, C = newton_view(functions, u, ["y"])
        found = equilibrium(functions, u)
        differences = output_jacobian(functions, found.x, u)
        assert np.max(np.abs(x - found.x)) < 1e-9
        # central differences are good to ~1e-9 relative on these smooth models
        assert np.max(np.abs(found.A - A)) < 1e-6 * np.max(np.abs(A))
        y = functions.outputs.index("y")
        assert np.max(np.abs(differences[y] - C[y])) < 1e-6
    finally:
        functions.close()
