"""The settle window's continuation (cosim.run.settle.continue_over), the one piece behind the
bare plant's and the closed loop's runs after T: the output at each communication point and the
linear increments between them, the residual measured on them, and its refusals."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from cosim.errors import SimulationFailed
from cosim.run.settle import SettleModel, Window, continue_over, measure_residual, window_for

# a lightly damped oscillator x'' + 2 zeta w x' + w^2 x = w^2 r, y = x, at rest at y_f = 1
W, ZETA = 2.0, 0.05
A = np.array([[0.0, 1.0], [-W * W, -2 * ZETA * W]])
C = np.array([1.0, 0.0])
PLANT = SimpleNamespace(name="Oscillator", describe_parameters=lambda: "k = 1.3")


def exact(t: float, x0: np.ndarray) -> np.ndarray:
    """The states at t from x0 (offsets from the equilibrium (1, 0)), exactly."""
    from scipy.linalg import expm

    return expm(A * t) @ x0


def window(target=1.0) -> Window:
    model = SettleModel({}, ["x", "v"], np.array([1.0, 0.0]), 1.0, A, C, 2 * math.pi / W,
                        2 * math.pi / W)
    w = window_for(model, "y", 0.02)
    return w if target is not None else Window("y", w.duration, w.step, w.intervals, None,
                                                w.band, w.increments, w.equilibrium, A, C)


def stepper(x0: np.ndarray, start: float, poison_at: float | None = None):
    """step(t): the exact states at t, as a run would co-simulate them; nan from ``poison_at``."""
    calls = []

    def step(t: float):
        calls.append(t)
        x = exact(t - start, x0) + np.array([1.0, 0.0])
        if poison_at is not None and t >= poison_at:
            x = np.array([math.nan, 0.0])
        return float(x[0]), x

    return step, calls


def test_the_continuation_is_the_linear_response_at_every_fine_point():
    w = window()
    start, x0 = 12.0, np.array([0.1, -0.05])
    step, calls = stepper(x0, start)
    residual = continue_over(w, start, 1.0 + x0[0], x0 + [1.0, 0.0], step, PLANT)
    # the run is read at each communication point, T + the window's points, and nowhere else
    np.testing.assert_array_equal(calls, start + w.communication_points)
    per = w.points_per_interval
    assert len(residual.values) == w.intervals * per + 1
    times = w.step * np.arange(len(residual.values))
    np.testing.assert_array_equal(residual.times, times)
    # exact for a linear plant: y - y_f = c expm(A t) x0 at every fine point
    expected = np.array([C @ exact(t, x0) for t in times])
    np.testing.assert_allclose(residual.values, expected, rtol=0, atol=1e-12)
    again = measure_residual(times, residual.values, w.band)
    assert (residual.peak, residual.settling_time) == (again.peak, again.settling_time)
    assert residual.peak == pytest.approx(0.1, rel=0.05)  # the offset at T, decaying


def test_without_y_f_the_values_are_y_and_the_residual_is_unknown():
    w = window(target=None)
    start, x0 = 12.0, np.array([0.1, 0.0])
    step, _ = stepper(x0, start)
    residual = continue_over(w, start, 1.0 + x0[0], x0 + [1.0, 0.0], step, PLANT)
    assert math.isnan(residual.peak) and math.isnan(residual.settling_time)
    assert residual.values[0] == pytest.approx(1.1, abs=1e-15)  # y itself, not y - y_f


def test_non_finite_values_in_the_window_name_the_plant_and_its_parameters():
    w = window()
    start, x0 = 12.0, np.array([0.1, 0.0])
    step, calls = stepper(x0, start, poison_at=start + w.communication_points[1])
    with pytest.raises(SimulationFailed) as raised:
        continue_over(w, start, 1.0 + x0[0], x0 + [1.0, 0.0], step, PLANT)
    assert str(raised.value) == ("Oscillator returned non-finite values in the settle window "
                                 "after T with k = 1.3")
    assert len(calls) == w.intervals  # the window is run to its end, then judged
