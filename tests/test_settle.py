"""The settle window after T (cosim.run.settle, cosim.fmi.plant's continued run): the residual against the
oscillator's closed form, the window's size from the modes, the dense path, bad input."""

import json
import math

import numpy as np
import pytest
from closed_form import oscillator_matrices, shaped_response
from conftest import CRANE, OSCILLATOR, ROOT, SPECS, cosim
from scipy.linalg import expm
from scipy.optimize import minimize_scalar

from cosim.errors import BadInput
from cosim.evaluation.runner import Runner, RunSetup
from cosim.fmi.plant import Plant
from cosim.modes.model import SettleModel, settle_model
from cosim.run.settle import FINE_POINTS, WINDOW_PERIODS, Window, measure_residual, window_for
from cosim.shapers.filter import Shaper, read_shaper

MODAL = read_shaper(ROOT / "specs" / "paper" / "table1-modal.toml")
# the spec's design grid over k (specs/oscillator.toml: 9 samples of [0.6, 1.4])
GRID = np.linspace(0.6, 1.4, 9)


def exact_residual(k, shaper, duration, kd=0.1, band=None):
    """Peak of |x3 - 1| over [T, T + duration] for Eq. 8 with PD (x_f = 1 for every mass): the
    state at T from the matrix exponential, then e(t) = [0 0 1 0 0 0] expm(A t)(x_T - x_f),
    maximised on a grid of 4e4 points and polished by a bounded scalar search at each of the
    five highest lobes; and the last time |e| leaves ``band``."""
    A, B = oscillator_matrices(k=k, kd=kd)
    x_T = shaped_response(A, B, shaper.amplitudes, shaper.times, shaper.final_time)
    offset = x_T - np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    values, vectors = np.linalg.eig(A)
    weights = np.linalg.solve(vectors, offset) * vectors[2]

    def error(t):
        return float(np.real(weights @ np.exp(values * t)))

    times = np.linspace(0.0, duration, 40_001)
    magnitude = np.abs(np.real(np.exp(np.outer(times, values)) @ weights))
    peak = float(magnitude.max())
    h = times[1]
    inner = magnitude[1:-1]
    lobes = np.flatnonzero((inner >= magnitude[:-2]) & (inner >= magnitude[2:])) + 1
    for i in lobes[np.argsort(-magnitude[lobes])][:5]:
        low, high = max(0.0, times[i] - h), min(duration, times[i] + h)
        found = minimize_scalar(lambda t: -abs(error(t)), bounds=(low, high), method="bounded",
                                options={"xatol": 1e-12})
        peak = max(peak, -found.fun)
    settling = None
    if band is not None:
        outside = np.flatnonzero(magnitude > band)
        settling = 0.0 if outside.size == 0 else float(times[outside[-1]])
        if outside.size and outside[-1] == len(times) - 1:
            settling = math.inf
    return peak, settling


@pytest.fixture(scope="module")
def oscillator():
    plant = Plant(OSCILLATOR)
    plant.set_parameters({"kp": 5.0, "kd": 0.1})
    yield plant
    plant.close()


def test_the_residual_matches_the_closed_form_at_every_grid_sample(oscillator):
    """Co-simulated to T, then continued over three periods of the slowest mode: the peak of
    |y - y_f| agrees with the matrix exponential to 1e-6 of the move at each of the nine k."""
    for k in GRID:
        model = settle_model(oscillator, {"k": k}, "y", 1.0)
        assert model.y_f == pytest.approx(1.0, abs=1e-9)  # x3 at rest where r = 1
        window = window_for(model, "y", 0.02)
        oscillator.set_parameters({"k": k})
        result = oscillator.run(MODAL, window=window)
        expected, settling = exact_residual(k, MODAL, window.duration, band=0.02)
        assert result.residual.peak == pytest.approx(expected, abs=1e-6), k
        assert result.residual.settling_time == pytest.approx(settling, abs=window.step), k


def test_the_default_window_is_three_periods_of_the_slowest_mode(oscillator):
    """The slowest flexible mode of Eq. 8 with kp = 5 at k = 1 (omega = 0.5747 rad/s, the
    linearization's smallest |lambda|): a window of 3 * 2 pi / omega; the fine output points
    are FINE_POINTS per period of the fastest mode (2.499 rad/s)."""
    model = settle_model(oscillator, {"k": 1.0}, "y", 1.0)
    A, _ = oscillator_matrices(k=1.0)
    omega = np.abs(np.linalg.eigvals(A))
    window = window_for(model, "y", 0.02)
    assert window.duration == pytest.approx(WINDOW_PERIODS * 2 * np.pi / omega.min(), rel=1e-7)
    assert window.step <= 2 * np.pi / omega.max() / FINE_POINTS
    assert window.step >= 0.9 * 2 * np.pi / omega.max() / FINE_POINTS
    fixed = window_for(model, "y", 0.02, duration=5.0)
    assert fixed.communication_points[-1] == pytest.approx(5.0)


def test_the_settling_time_matches_the_closed_form_with_more_damping():
    """With kd = 2 the slowest mode decays with rate 0.0092/s (Eq. 8's eigenvalues): over a
    300 s window the unshaped step's |y - y_f| enters a 10% band for good, at the time the
    closed form gives to within one fine step."""
    with Plant(OSCILLATOR) as plant:
        plant.set_parameters({"kp": 5.0, "kd": 2.0, "k": 1.0})
        model = settle_model(plant, {"kp": 5.0, "kd": 2.0, "k": 1.0}, "y", 1.0)
        window = window_for(model, "y", 0.1, duration=300.0)
        result = plant.run(Shaper.step(), stop_time=12.0, window=window)
    step = Shaper((1.0, 0.0), (0.0, 12.0))
    peak, settling = exact_residual(1.0, step, 300.0, kd=2.0, band=0.1)
    assert result.residual.peak == pytest.approx(peak, abs=1e-6)
    assert 12 < settling < 290
    assert result.residual.settling_time == pytest.approx(settling, abs=window.step)


def test_the_propagated_window_equals_the_co_simulated_one_on_the_nonlinear_crane():
    """Between communication points the fine output comes from the linearization about the
    final equilibrium; on the large-angle crane, co-simulating every fine point instead changes
    no value by more than 1e-6 of the move (the residual angles are small)."""
    shaper = read_shaper(ROOT / "specs" / "paper" / "table3-modal.toml")
    with Plant(CRANE) as plant:
        model = settle_model(plant, {"ratio": 8.0}, "y", 1.0)
        window = window_for(model, "y", 0.02)
        dense = Window("y", window.duration, window.step,
                       window.intervals * window.points_per_interval, window.target, 0.02)
        plant.set_parameters({"ratio": 8.0})
        fast = plant.run(shaper, window=window).residual
        slow = plant.run(shaper, window=dense).residual
    np.testing.assert_allclose(fast.times, slow.times, rtol=1e-12)
    assert np.max(np.abs(fast.values - slow.values)) < 1e-6
    assert fast.peak == pytest.approx(slow.peak, abs=1e-6)
    assert fast.peak > 1e-3  # there is a residual to get right


def test_a_worker_gives_the_window_trajectory():
    """Runner.window_trajectory: the fine times after T and y - y_f there, as the residual
    measures them (what identified modes are fitted to)."""
    setup = RunSetup.from_file(OSCILLATOR, parameters={"kp": 5.0, "kd": 0.1})
    runner = Runner(setup, OSCILLATOR)
    try:
        model = settle_model(runner.plant, {"kp": 5.0, "kd": 0.1, "k": 0.8}, "y", 1.0)
        window = window_for(model, "y", 0.02)
        times, values = runner.window_trajectory(MODAL, {"k": 0.8}, 12.0, window)
    finally:
        runner.close()
    assert times[0] == 0.0 and times[-1] == pytest.approx(window.duration)
    A, B = oscillator_matrices(k=0.8)
    x_T = shaped_response(A, B, MODAL.amplitudes, MODAL.times, 12.0)
    offset = x_T - np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    for i in (0, len(times) // 3, len(times) - 1):
        assert values[i] == pytest.approx((expm(A * times[i]) @ offset)[2], abs=1e-7)


def test_measure_refines_a_sampled_peak_and_interpolates_the_settling_time():
    """A cosine sampled 20 times per period: the sampled peak misses by up to 1 - cos(pi/20)
    = 1.2%, the parabola through the top three samples by at most 2.3e-4 of it. A decaying
    one: its envelope at the settling time lies within one period's decay of the band."""
    times = np.linspace(0.0, 10.0, 201)
    values = 0.5 * np.cos(2 * np.pi * (times - 0.013))
    result = measure_residual(times, values, band=0.05)
    assert result.peak == pytest.approx(0.5, abs=0.5 * 2.3e-4)
    assert 0.5 - np.max(np.abs(values)) > 10 * (0.5 - result.peak)
    values = 0.5 * np.exp(-0.3 * times) * np.cos(2 * np.pi * (times - 0.013))
    result = measure_residual(times, values, band=0.05)
    assert 0.05 < 0.5 * np.exp(-0.3 * result.settling_time) < 0.05 * np.exp(0.3)
    assert measure_residual(times, 0.01 * values, band=0.05).settling_time == 0.0
    assert math.isinf(measure_residual(times, 10 * values, band=0.05).settling_time)


def test_no_window_without_a_duration():
    """A plant without Model Exchange (no linearization) or without a flexible mode needs the
    spec's settle_window."""
    with pytest.raises(BadInput, match="settle_window"):
        window_for(None, "y", 0.02)
    dense = window_for(None, "y", 0.02, duration=4.0)
    assert dense.increments is None and dense.communication_points[-1] == pytest.approx(4.0)
    rigid = SettleModel({}, ["x", "v"], np.zeros(2), 0.0, np.array([[0.0, 1.0], [0.0, -1.0]]),
                        np.array([1.0, 0.0]), None, None)
    with pytest.raises(BadInput, match="no flexible mode"):
        window_for(rigid, "y", 0.02)
    assert window_for(rigid, "y", 0.02, duration=3.0).duration == 3.0


def test_evaluate_reports_the_residual_of_the_closed_form_at_every_sample():
    """`cosim evaluate --json` on the paper's Table 1 shapers over the spec's nine samples:
    each sample's `residual` is the closed form's peak of |x3 - 1| over three periods of the
    slowest mode (3 * 2 pi / min |lambda| of Eq. 8's A) to 1e-6, and `residual_max` and
    `residual_mean` summarise them."""
    files = [ROOT / "specs" / "paper" / f"table1-{m}.toml" for m in ("energy", "modal")]
    result = cosim("evaluate", SPECS / "oscillator.toml", *files, "--json")
    assert result.returncode == 0, result.stderr
    document = json.loads(result.stdout)["shapers"]
    for path, entry in zip(files, document):
        shaper = read_shaper(path)
        residuals = []
        for sample in entry["samples"]:
            k = sample["parameters"]["k"]
            A, _ = oscillator_matrices(k=k)
            duration = WINDOW_PERIODS * 2 * np.pi / np.abs(np.linalg.eigvals(A)).min()
            expected, _ = exact_residual(k, shaper, duration)
            assert sample["residual"] == pytest.approx(expected, abs=1e-6), (path.name, k)
            residuals.append(sample["residual"])
        assert entry["residual_max"] == max(residuals)
        assert entry["residual_mean"] == pytest.approx(np.mean(residuals), rel=1e-12)
