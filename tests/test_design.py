"""The minimax designs of the bundled specs against the paper (Kumar & Singh 2010, Tables 1, 3;
Figs. 4, 11), through the command line a user runs."""

import json

import numpy as np
import pytest
from closed_form import oscillator_matrices, shaped_response
from conftest import BUNDLED, OSCILLATOR, PAPER, SPECS, cosim, spec_text
from small_spec import small_spec

from cosim.shapers.filter import read_shaper

METHODS = ("energy", "modal", "observability")


def evaluate(spec, shapers, *options):
    result = cosim("evaluate", spec, *shapers, "--costs", "--json", *options)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)["shapers"]


# the full-size designs of the bundled specs and their evaluations on the validation grid
# (minutes; the crane's co-simulates every candidate, direct's too) are the slow tier's
@pytest.fixture(params=[
    pytest.param(name, marks=[pytest.mark.slow, pytest.mark.timeout(1800),
                              pytest.mark.xdist_group(f"design-{name}")])
    for name in BUNDLED
])
def designed(request, bundled_designs):
    """``cosim design`` on a bundled spec with its default settings, the crane's with direct
    added (the session's one design of it, tests/conftest.py: its energy, modal and
    observability shapers are those of the spec as it stands)."""
    return request.param, bundled_designs(request.param)


def worst(entry, key):
    if key == "performance":
        return max(s["performance"] for s in entry["samples"])
    return max(s["costs"][key] for s in entry["samples"])


def test_design_writes_the_documented_files(designed):
    name, out = designed
    methods = METHODS + ("direct",)  # the crane's session design adds it (tests/conftest.py)
    for method in methods:
        shaper = read_shaper(out / f"shaper-{method}.toml")
        assert shaper.method == method
        # impulses below 1e-9 of the move are dropped; a move that then starts late says so
        assert len(shaper.times) <= 6 and min(shaper.amplitudes) >= 1e-9
        if shaper.times[0] != 0.0:
            assert f"<b>{method}</b> starts the move late" in (out / "report.html").read_text()
        assert shaper.final_time == pytest.approx(12.0 if name == "oscillator" else 6.0)
        assert shaper.gain == pytest.approx(1.0, abs=1e-9)  # rest to rest, Eq. 16
    results = json.loads((out / "results.json").read_text())
    assert results["samples"] == {"design": 9, "validation": 33}  # four times finer
    assert set(results["designs"]) == set(methods)
    assert (out / "report.html").is_file()


@pytest.mark.parametrize("validation", [False, True])
def test_each_method_is_at_least_as_good_as_the_papers_shaper(designed, validation):
    """The optimizer finds at least what the paper published: each method's worst-case design
    cost (Eqs. 17, 28, 31) is no worse than that of the paper's shaper for the same method, on
    the design samples and on the validation grid, both evaluated by `cosim evaluate`."""
    name, out = designed
    spec = SPECS / f"{name}.toml"
    paper = [SPECS / "paper" / f"{PAPER[name]}-{m}.toml" for m in METHODS]
    ours = [out / f"shaper-{m}.toml" for m in METHODS]
    options = ("--samples", 33) if validation else ()
    results = evaluate(spec, ours + paper, *options)
    for i, method in enumerate(METHODS):
        mine, theirs = worst(results[i], method), worst(results[i + 3], method)
        # 1e-9 relative: the co-simulation's own reproducibility, nothing more
        assert mine <= theirs * (1 + 1e-9), (method, mine, theirs)


def test_modal_weights_beat_the_unweighted_energy(designed):
    """The paper's conclusion (Figs. 4, 11): the modal and observability shapers have a clearly
    lower worst-case F than the energy shaper; "clearly" here is at most half."""
    name, out = designed
    results = evaluate(SPECS / f"{name}.toml", [out / f"shaper-{m}.toml" for m in METHODS],
                       "--samples", 33)
    energy, modal, observability = (worst(r, "performance") for r in results)
    assert modal <= 0.5 * energy, (modal, energy)
    assert observability <= 0.5 * energy, (observability, energy)


@pytest.mark.slow
@pytest.mark.timeout(1200)
@pytest.mark.xdist_group("design-oscillator")
@pytest.mark.parametrize("designed", ["oscillator"], indirect=True)
def test_oscillator_direct_design_of_the_residual(designed):
    """Minimising the worst-case residual after T over k in [0.6, 1.4] gets it to 0.11 or
    below on the validation grid (the paper's best shaper leaves 0.133, the modal design about
    0.125; the residual, peak |x3 - 1| over three periods of the slowest mode)."""
    _, out = designed
    [result] = evaluate(SPECS / "oscillator.toml", [out / "shaper-direct.toml"], "--samples", 33)
    assert result["residual_max"] <= 0.11


def test_evaluate_matches_the_closed_form_sample_by_sample():
    """`cosim evaluate` on the paper's Table 1 shapers against the exact solution of Eq. 37's
    linear closed loop (matrix exponential), F of Eq. 38 at T = 12 s, to 1e-4 relative."""
    files = [SPECS / "paper" / f"table1-{m}.toml" for m in METHODS]
    results = evaluate(SPECS / "oscillator.toml", files, "--samples", 17)
    for path, result in zip(files, results):
        shaper = read_shaper(path)
        assert len(result["samples"]) == 17
        for sample in result["samples"]:
            A, B = oscillator_matrices(k=sample["parameters"]["k"])
            x = shaped_response(A, B, shaper.amplitudes, shaper.times, 12.0)
            F = 0.5 * np.hypot(x[5], x[2] - 1.0)
            assert sample["performance"] == pytest.approx(F, rel=1e-4)
        assert result["performance_max"] == max(s["performance"] for s in result["samples"])




# three whole designs of one spec, byte for byte: a minute
@pytest.mark.slow
def test_same_spec_and_seed_give_the_same_shaper_files(tmp_path):
    """Starts are seeded and independent of how many workers run them. Two starts a method
    (four, and direct's seeded one, over two workers) of eight iterations: how the starts are
    shared out over the workers does not depend on how long each runs, and a difference that
    the worker count made would show from the first iteration on."""
    spec = tmp_path / "small.toml"
    spec.write_text(small_spec(OSCILLATOR, seed=7, starts=2, iterations=8))
    outputs = []
    for run, workers in enumerate((1, 2, 2)):
        out = tmp_path / f"out{run}"
        result = cosim("design", spec, "--out", out, "--workers", workers)
        assert result.returncode == 0, result.stderr[-2000:]
        outputs.append(out)
    for method in ("modal", "direct"):
        files = [(out / f"shaper-{method}.toml").read_text() for out in outputs]
        assert files[0] == files[1] == files[2]


def test_a_spec_that_still_pairs_direct_with_the_energy_is_told_it_is_gone(tmp_path):
    """`direct` minimises the residual after T, which no shaper satisfies by not moving, so the
    crane's old refusal and its way out, direct_with_energy, are gone: a spec naming the key
    gets one line saying so, and nothing is written."""
    text = spec_text("crane").replace('methods = ["energy", "modal", "observability"]',
                                              'methods = ["direct"]\ndirect_with_energy = true')
    spec = tmp_path / "crane-direct.toml"
    spec.write_text(text)
    out = tmp_path / "out"
    result = cosim("design", spec, "--out", out)
    assert result.returncode == 2
    assert "direct_with_energy" in result.stderr and "is gone" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_an_existing_out_folder_of_another_spec_needs_force(tmp_path, designed):
    name, out = designed
    other = "crane" if name == "oscillator" else "oscillator"
    result = cosim("design", SPECS / f"{other}.toml", "--out", out)
    assert result.returncode == 2
    assert "holds the results of another spec" in result.stderr and "--force" in result.stderr


def test_the_default_out_folder_is_made_where_the_user_runs(tmp_path):
    """As in the README's Quick start: no --out, results in out/<spec name> below the current
    folder, made as needed."""
    spec = tmp_path / "small.toml"
    spec.write_text(small_spec(OSCILLATOR, starts=1, iterations=3))
    work = tmp_path / "work"
    work.mkdir()
    result = cosim("design", spec, cwd=work)
    assert result.returncode == 0, result.stderr[-2000:]
    assert (work / "out" / "small" / "report.html").is_file()
    assert read_shaper(work / "out" / "small" / "shaper-modal.toml").method == "modal"
