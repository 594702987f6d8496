"""Modes identified from co-simulated responses (cosim.identify), against the linearization's
(item 2's A, C form) on the bundled oscillator, driven through its Co-Simulation interface only."""

from pathlib import Path

import numpy as np
import pytest

from cosim import identify as identification
from cosim.costs import sample_model
from cosim.identify import IdentificationFailed, fitted_cost, identify, window_times
from cosim.plant import Plant
from cosim.shaper import Shaper, read_shaper
from cosim.spec import load_spec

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
