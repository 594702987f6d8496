"""The direct method: the minimax of the residual vibration after T (cosim.design's epigraph over
the settle windows' time points), through the command line a user runs."""

import dataclasses
import json

import pytest
from conftest import OSCILLATOR, cosim
from small_spec import small_spec


def evaluate(spec, shapers, *options):
    result = cosim("evaluate", spec, *shapers, "--json", *options)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)["shapers"]


def test_direct_has_the_lowest_worst_residual_on_a_small_spec(tmp_path):
    """Four samples of k in [0.7, 1.3], a four-impulse filter over T = 12 s: the direct design
    leaves a worst-case residual on its samples at least 10% below the modal design's (which
    minimises Eq. 28 at T instead, and is one of direct's starts), and the worst cost the
    design reports is the residual `cosim evaluate` measures, co-simulated, to 1e-6 (the design
    judged its candidates by superposition, exact for this linear plant to ~1e-7)."""
    spec = tmp_path / "small.toml"
    spec.write_text(small_spec(OSCILLATOR, iterations=25))
    out = tmp_path / "out"
    result = cosim("design", spec, "--out", out)
    assert result.returncode == 0, result.stderr[-2000:]
    shapers = [out / "shaper-direct.toml", out / "shaper-modal.toml"]
    direct, modal = evaluate(spec, shapers)
    assert direct["residual_max"] < 0.9 * modal["residual_max"], (direct, modal)
    results = json.loads((out / "results.json").read_text())
    reported = results["designs"]["direct"]["worst_cost"]
    # the design's samples: the spec's four, plus any an exchange round added
    added = results["designs"]["direct"]["added_samples"]
    if not added:
        assert reported == pytest.approx(direct["residual_max"], abs=1e-6)
    else:  # the added samples can only raise the design's worst over the spec's four
        assert reported >= direct["residual_max"] - 1e-6


@pytest.mark.slow
@pytest.mark.timeout(1800)
@pytest.mark.xdist_group("design-crane")
def test_direct_meets_the_residual_target_on_the_crane(bundled_designs):
    """specs/crane.toml with direct added (minutes: the crane fails the linearity check, so
    every candidate's settle window is co-simulated), on the validation grid (33 samples): the
    worst-case residual of direct at most the best of the energy, modal and observability
    designs'. The design is the session's of the crane (tests/conftest.py adds direct to it,
    the one design test_design checks against the paper). (The oscillator's target:
    test_design.test_oscillator_direct_design_of_the_residual.)"""
    out = bundled_designs("crane")
    spec = out.parent / "crane.toml"
    assert '"direct"]' in spec.read_text()
    methods = ("direct", "energy", "modal", "observability")
    worst = {m: e["residual_max"] for m, e in zip(methods, evaluate(
        spec, [out / f"shaper-{m}.toml" for m in methods], "--samples", 33))}
    assert worst["direct"] <= min(worst[m] for m in methods[1:]), worst


def test_direct_is_refused_where_the_residual_cannot_be_measured(tmp_path):
    """A window without y_f (a plant without Model Exchange, no identified modes) has no
    residual to minimise: direct is refused with a line saying why; other methods pass."""
    from cosim.errors import BadInput
    from cosim.run.settle import window_for
    from cosim.spec.reader import load_spec
    from cosim.study.run import check_direct

    spec = tmp_path / "small.toml"
    spec.write_text(small_spec(OSCILLATOR))
    loaded = load_spec(spec)
    unknown = [window_for(None, "y", 0.02, duration=10.0)]
    with pytest.raises(BadInput, match="needs the output's value at the final equilibrium"):
        check_direct(loaded, unknown)
    check_direct(dataclasses.replace(loaded, methods=("modal",)), unknown)
