"""The worst case a design reports is the box's, searched for between the validation samples
(cosim.study.worst), not only the grid's: checked on functions whose peaks are known, and on a
whole oscillator design against the closed-form index F at T over a fine grid."""

import json

import numpy as np
import pytest
from closed_form import oscillator_matrices, shaped_response
from conftest import OSCILLATOR, cosim
from small_spec import small_spec

from cosim.robust.sampling import Samples
from cosim.study.worst import GROWTH, brackets, refine_worst


def lobes(x):
    """|sin| lobes, peaks of 1 at x = (2k + 1) pi / 14 between the points of an 11-point grid
    on [0, 1], where the grid sees at most 0.98."""
    return np.abs(np.sin(7.0 * x))


def searched(function, samples, low, high):
    calls = []

    def evaluate(asked):
        calls.append({key: points.copy() for key, points in asked.items()})
        return {key: function(points) for key, points in asked.items()}

    values = {"f": function(samples.values)}
    return refine_worst(evaluate, values, samples, np.array(low), np.array(high))["f"], calls


def test_a_peak_between_grid_points_is_found_within_the_growth_tolerance():
    grid = np.linspace(0.0, 1.0, 11)
    samples = Samples(("x",), grid[:, None], np.ones(11))
    worst, calls = searched(lambda v: lobes(v[:, 0]), samples, [0.0], [1.0])
    assert worst.sampled == pytest.approx(lobes(grid).max())
    assert worst.sampled < 0.99  # the grid misses the peak: the search has work to do
    # it stops once a round adds less than GROWTH, so it ends within about that of the peak
    assert 1.0 - 2 * GROWTH <= worst.value <= 1.0
    x = worst.parameters["x"]
    assert lobes(np.array(x)) == pytest.approx(worst.value)
    # the grid's worst was at x = 0.2 or 0.7 (0.985): the peak found is the neighbouring one
    assert min(abs(x - (2 * k + 1) * np.pi / 14) for k in range(3)) < 0.02
    # every point asked for lies inside the box and inside the first bracket
    first = calls[0]["f"][:, 0]
    j = int(np.argmax(lobes(grid)))
    assert np.all((first > grid[j - 1]) & (first < grid[j + 1]))
    assert worst.evaluated == sum(len(c["f"]) for c in calls)


def test_two_parameters_are_searched_along_each_axis():
    axis = np.linspace(0.0, 1.0, 6)
    grid = np.array([(a, b) for a in axis for b in axis])
    samples = Samples(("a", "b"), grid, np.ones(len(grid)))

    def bump(v):  # one smooth peak of 1 at (0.33, 0.71), off the grid in both
        return np.exp(-((v[:, 0] - 0.33) ** 2 + (v[:, 1] - 0.71) ** 2) / 0.02)

    worst, _ = searched(bump, samples, [0.0, 0.0], [1.0, 1.0])
    assert worst.sampled < 0.85
    assert worst.value > 0.99
    assert worst.parameters["a"] == pytest.approx(0.33, abs=0.03)
    assert worst.parameters["b"] == pytest.approx(0.71, abs=0.03)


def test_a_worst_at_the_edge_of_the_box_is_bracketed_by_the_edge():
    samples = Samples(("x",), np.array([[0.0], [0.5], [1.0]]), np.ones(3))
    assert brackets(samples, 2, np.array([0.0]), np.array([1.0])).tolist() == [[0.5, 1.0]]
    assert brackets(samples, 0, np.array([0.0]), np.array([1.0])).tolist() == [[0.0, 0.5]]
    worst, calls = searched(lambda v: v[:, 0], samples, [0.0], [1.0])  # rising: worst at 1
    assert worst.value == 1.0 and worst.parameters == {"x": 1.0}
    assert len(calls) == 1  # nothing higher inside the bracket: one round


def test_values_that_are_all_zero_or_not_finite_keep_the_samples_worst():
    samples = Samples(("x",), np.linspace(0, 1, 5)[:, None], np.ones(5))
    worst, calls = searched(lambda v: np.zeros(len(v)), samples, [0.0], [1.0])
    assert worst.value == 0.0 and not calls


def test_a_design_reports_the_worst_between_its_validation_samples(tmp_path):
    """The oscillator (k in [0.7, 1.3]) designed with few starts: every shaper's worst F at T in
    results.json is at least the validation grid's, and within the search's tolerance of the
    closed-form F over 601 values of k (Eq. 15's box searched densely); F at the reported
    worst_parameters is the closed form's there."""
    spec = tmp_path / "small.toml"
    spec.write_text(small_spec(OSCILLATOR, starts=1, iterations=4, methods=("modal",)))
    out = tmp_path / "out"
    result = cosim("design", spec, "--out", out)
    assert result.returncode == 0, result.stderr[-2000:]
    document = json.loads((out / "results.json").read_text())
    dense = np.linspace(0.7, 1.3, 601)
    grown = 0
    for entry in document["shapers"]:
        amplitudes, times = entry["amplitudes"], entry["times"]
        stop = entry["stop_time"]

        def F(k, amplitudes=amplitudes, times=times, stop=stop):
            A, B = oscillator_matrices(k=k)
            x = shaped_response(A, B, amplitudes, times, stop)
            return 0.5 * np.hypot(x[5], x[2] - 1.0)

        performance = entry["validation"]["performance"]
        truth = max(F(k) for k in dense)
        grid = max(s["performance"] for s in entry["validation"]["samples"])
        assert performance["max"] >= grid * (1 - 1e-12)
        assert performance["max"] <= truth * (1 + 1e-4)
        assert performance["max"] >= truth * (1 - 2 * GROWTH)
        where = performance["worst_parameters"]["k"]
        assert 0.7 <= where <= 1.3
        assert F(where) == pytest.approx(performance["max"], rel=1e-4)
        grown += performance["max"] > grid * (1 + 1e-6)
        residual = entry["validation"]["residual"]
        assert residual["max"] >= max(s["residual"] for s in entry["validation"]["samples"])
        assert 0.7 <= residual["worst_parameters"]["k"] <= 1.3
    assert grown  # somewhere the grid missed the worst, and the search found more
