"""Modes identified from co-simulated responses (cosim.modes.identify), against the linearization's
(item 2's A, C form) on the bundled oscillator, driven through its Co-Simulation interface only."""

from pathlib import Path

import numpy as np
import pytest
from conftest import cosim

from cosim.fmi.plant import Plant
from cosim.modes import identify as identification
from cosim.modes.identify import IdentificationFailed, fitted_cost, identify, window_times
from cosim.modes.model import sample_model
from cosim.shapers.filter import Shaper, read_shaper
from cosim.spec.reader import load_spec

ROOT = Path(__file__).resolve().parents[1]
SPEC = load_spec(ROOT / "specs" / "oscillator.toml")


@pytest.fixture(scope="module")
def plants():
    with Plant(SPEC.fmu, interface="CoSimulation") as black_box, Plant(SPEC.fmu) as linear:
        yield black_box, linear


@pytest.mark.parametrize("k", [0.6, 1.4])
def test_identified_modes_and_costs_are_the_linearizations(plants, k):
    black_box, linear = plants
    parameters = {**SPEC.parameters, "k": k}
    found = identify(black_box, parameters, SPEC.output, SPEC.initial, SPEC.final,
                     SPEC.final_time, f"k = {k}")
    model = sample_model(linear, parameters, SPEC.output, SPEC.final)
    # y = x3 sees all three modes of the linear plant: an exact realization of order 6
    assert found.order == 6 and found.unexplained < 1e-6
    assert found.y_f == pytest.approx(SPEC.final, rel=1e-6)  # y = x3 rests at the reference
    np.testing.assert_allclose(found.modes.frequencies, model.output_modes.frequencies, rtol=1e-6)
    np.testing.assert_allclose(found.modes.damping, model.output_modes.damping, rtol=1e-4)
    t = window_times(found.modes)
    modal = [p for p in SPEC.baselines if p.stem.endswith("modal")][0]
    for shaper in (Shaper.step(), read_shaper(modal)):
        black_box.set_parameters(parameters)
        after = black_box.run(shaper, stop_time=SPEC.final_time + t[-1], final=SPEC.final,
                              trajectory=SPEC.final_time + t).trajectory[SPEC.output]
        linear.set_parameters(parameters)
        end = linear.run(shaper, stop_time=SPEC.final_time, final=SPEC.final).states
        x = np.array([end[n] for n in model.states])
        expected = float(model.output_modes.residual_cost(x - model.equilibrium))
        # Eq. 28 from the output after T against Eq. 28 from the state at T
        assert float(fitted_cost(found.modes, t, after)) == pytest.approx(expected, rel=1e-3)


def test_an_output_that_does_not_respond_names_the_sample(plants, monkeypatch):
    black_box, _ = plants
    monkeypatch.setattr(identification, "SETTLE", 1.0)
    with pytest.raises(IdentificationFailed, match="at k = 1: the output does not respond"):
        identify(black_box, {**SPEC.parameters, "k": 1.0}, "0*y", SPEC.initial, SPEC.final,
                 SPEC.final_time, "k = 1")


def test_a_fit_that_explains_too_little_names_the_sample(plants, monkeypatch):
    black_box, _ = plants
    monkeypatch.setattr(identification, "MAX_ORDER", 2)  # one mode for three
    monkeypatch.setattr(identification, "SETTLE", 1.0)  # linear: no need to wait
    with pytest.raises(IdentificationFailed, match=r"at k = 1 leaves .*% of the step response "
                                                   r"unexplained with 2 states \(at most 1%\)"):
        identify(black_box, {**SPEC.parameters, "k": 1.0}, SPEC.output, SPEC.initial,
                 SPEC.final, SPEC.final_time, "k = 1")


def _design(tmp_path, name, plant_lines, methods=("modal",)):
    import json

    from small_spec import small_spec

    text = small_spec(SPEC.fmu.as_posix(), methods=methods, starts=2, iterations=8)
    text = text.replace('energy = "E"\n', plant_lines)
    spec = tmp_path / f"{name}.toml"
    spec.write_text(text)
    out = tmp_path / name
    result = cosim("design", spec, "--out", out)
    results = json.loads((out / "results.json").read_text()) if result.returncode == 0 else None
    return result, results, out


def test_a_design_on_identified_modes_matches_the_linearized_one(tmp_path):
    """The modal method on modes identified through Co-Simulation alone against the same design
    on the linearization's A and C (no energy output either way): the same worst cost (Eq. 28)
    within 2%, the report saying which route gave the modes."""
    identified, found, out = _design(tmp_path, "identified", 'modes = "identified"\n')
    assert identified.returncode == 0, identified.stderr[-2000:]
    linearized, expected, _ = _design(tmp_path, "linearized", "")
    assert linearized.returncode == 0, linearized.stderr[-2000:]
    worst = found["designs"]["modal"]["worst_cost"]
    assert worst == pytest.approx(expected["designs"]["modal"]["worst_cost"], rel=0.02)
    notes = " ".join(found["notes"])
    assert "modes identified at each sample" in notes and "linearized:" in notes
    assert "modes identified at each sample" in (out / "report.html").read_text()


@pytest.mark.parametrize("lines, methods, words", [
    ('modes = "identified"\nenergy = "E"\n', ("energy", "modal"),
     "the energy method needs M, which identified modes"),
    ('modes = "guessed"\n', ("modal",), 'plant.modes (line 6): must be "identified"'),
])
def test_what_identified_modes_cannot_do_is_refused_in_one_line(tmp_path, lines, methods, words):
    result, _, out = _design(tmp_path, "refused", lines, methods)
    assert result.returncode == 2, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and words in result.stderr, result.stderr
    assert not out.exists()


def test_linearized_modes_of_a_co_simulation_only_fmu_are_refused(tmp_path):
    from faulty import faulty_fmu

    fmu = faulty_fmu("FaultyError", tmp_path)
    from small_spec import small_spec

    spec = tmp_path / "spec.toml"
    spec.write_text(small_spec(fmu.as_posix(), methods=("modal",)).replace(
        'energy = "E"\n', 'modes = "linearized"\n'))
    result = cosim("design", spec, "--out", tmp_path / "out")
    assert result.returncode == 2, result.stderr
    assert "plant.modes" in result.stderr and "linearized modes need Model Exchange" in result.stderr
    assert "Co-Simulation only" in result.stderr and 'modes = "identified"' in result.stderr
