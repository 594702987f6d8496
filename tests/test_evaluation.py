"""Runs in workers: the in-process runner, superposition and its linearity check, the
evaluator over a pool."""

from pathlib import Path

import numpy as np
import pytest

from cosim.evaluation.runner import (
    LINEARITY_TOLERANCE,
    Evaluator,
    Runner,
    RunSetup,
    SuperposedRunner,
    linearity_task,
)
from cosim.modes.model import settle_model
from cosim.robust.minimax import Filter
from cosim.run.settle import RESIDUAL, window_for
from cosim.runtime.executors import WorkerPool
from cosim.shapers.filter import read_shaper

ROOT = Path(__file__).resolve().parents[1]
OSCILLATOR = ROOT / "fmus" / "ThreeMassOscillator.fmu"
CRANE = ROOT / "fmus" / "DoublePendulumCrane.fmu"


def random_shapers(count, final_time, seed=3):
    filt = Filter(6, final_time)
    rng = np.random.default_rng(seed)
    return [filt.shaper(filt.random_start(rng)) for _ in range(count)]


def test_superposition_is_exact_for_the_linear_oscillator():
    """Eq. 8 with PD is linear time-invariant: the final state of any staircase is the sum of
    shifted, scaled step responses; the splines through 4001 points and the 1e-8 integrator
    leave agreement to 1e-7."""
    setup = RunSetup.from_file(OSCILLATOR, parameters={"kp": 5.0, "kd": 0.1})
    runner = Runner(setup, OSCILLATOR)
    samples = ({"k": 0.6}, {"k": 1.4})
    superposed = SuperposedRunner(runner, samples, 12.0)
    shapers = random_shapers(5, 12.0) + [read_shaper(ROOT / "specs/paper/table1-modal.toml")]
    stops = [12.0] * len(shapers)
    exact = runner.final_values(shapers, list(samples), stops)
    approx = superposed.final_values(shapers, list(samples), stops)
    np.testing.assert_allclose(approx, exact, atol=1e-7)  # states and outputs y, F, E
    assert superposed.runs == 2 and superposed.superposed == len(shapers) * 2
    runner.close()


def test_the_linearity_check_passes_the_oscillator_and_fails_the_crane():
    """The crane is nonlinear (large-angle EOM): at the bundled 1 m move superposition misses
    by about 1e-3 of the step's largest change; at a 5 m move, where the angles are five times
    larger, by more."""
    oscillator = RunSetup.from_file(OSCILLATOR, parameters={"kp": 5.0, "kd": 0.1})
    linear = linearity_task(oscillator, ({"k": 0.6}, {"k": 1.4}), random_shapers(3, 12.0), 12.0)
    assert linear <= LINEARITY_TOLERANCE
    shapers = random_shapers(3, 6.0)
    samples = ({"ratio": 2.0}, {"ratio": 8.0})
    one = linearity_task(RunSetup.from_file(CRANE, final=1.0), samples, shapers, 6.0)
    five = linearity_task(RunSetup.from_file(CRANE, final=5.0), samples, shapers, 6.0)
    assert one > 100 * LINEARITY_TOLERANCE
    # the leading error is cubic in the angles (sin, cos), relative to a linear scale: ~d^2
    assert five > 10 * one
    print(f"crane nonlinearity: {one:.3g} at 1 m, {five:.3g} at 5 m")


def test_the_evaluator_over_two_workers_equals_one_runner():
    """Bit for bit, final values and the residual and settling time of the settle window."""
    setup = RunSetup.from_file(CRANE)
    shapers = random_shapers(4, 6.0)
    samples = [{"ratio": r} for r in (2.0, 3.5, 5.0, 8.0)]
    runner = Runner(setup, CRANE)
    windows = [window_for(settle_model(runner.plant, s, "y", 1.0), "y", 0.02) for s in samples]
    pool = WorkerPool(2)
    try:
        evaluator = Evaluator(setup, pool, chunks=2)
        values = evaluator.final_values(shapers, samples, [6.0] * 4, windows)
        assert evaluator.runs == 16
    finally:
        pool.shutdown()
    # bit for bit; the (modal cost) quantity is nan without identified modes
    assert np.array_equal(values, runner.final_values(shapers, samples, [6.0] * 4, windows),
                          equal_nan=True)
    assert np.isfinite(values[..., runner.names.index(RESIDUAL)]).all()
    runner.close()
    assert evaluator.names == runner.names


@pytest.mark.parametrize("count", [1, 3])
def test_a_pool_returns_results_in_call_order(count):
    pool = WorkerPool(2)
    try:
        done = []
        results = pool.run_tasks([(pow, (2, n)) for n in range(count * 4)],
                                 lambda i, r: done.append(i))
    finally:
        pool.shutdown()
    assert results == [2**n for n in range(count * 4)]
    assert sorted(done) == list(range(count * 4))
