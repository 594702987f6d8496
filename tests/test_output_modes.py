"""The modal method without M (cosim.modes.output_modes): Eq. 28 from each mode's residual amplitude in
the output, from a linearization's A and C alone."""

from pathlib import Path

import numpy as np
import pytest

from cosim.fmi.plant import Plant
from cosim.modes.model import sample_model
from cosim.modes.output_modes import from_linearization, modal_cost
from cosim.robust.sampling import design_samples
from cosim.shapers.filter import Shaper, read_shaper
from cosim.spec.reader import load_spec

ROOT = Path(__file__).resolve().parents[1]
SPECS = ROOT / "specs"


def test_a_damped_modes_amplitude_is_that_of_its_free_response():
    # one mode, y'' + 2 zeta w y' + w^2 y = 0: y(t) = exp(s t) (a cos wd t + b sin wd t) with
    # a = y(0), b = (y'(0) - s y(0)) / wd; its amplitude at T is sqrt(a^2 + b^2)
    w, zeta = 2.0, 0.15
    s, wd = -zeta * w, w * np.sqrt(1 - zeta**2)
    A = np.array([[0.0, 1.0], [-(w**2), -2 * zeta * w]])
    modes = from_linearization(A, [3.0, 0.0], ["q", "v"], "y")  # y = 3 q
    error = np.array([0.2, -0.7])
    expected = 3.0 * np.hypot(error[0], (error[1] - s * error[0]) / wd)
    np.testing.assert_allclose(modes.amplitudes(error), [expected], rtol=1e-12)
    np.testing.assert_allclose(modes.frequencies, [w], rtol=1e-12)
    np.testing.assert_allclose(modes.damping, [zeta], rtol=1e-12)
    # Eq. 28 for one mode at its own w_1: w^2/2 * amplitude^2
    assert float(modes.residual_cost(error)) == pytest.approx(0.5 * w**2 * expected**2, rel=1e-12)


def test_the_amplitude_ignores_how_the_states_are_scaled():
    rng = np.random.default_rng(3)
    A = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [-3, 1, -0.2, 0], [1, -1, 0, -0.05]], dtype=float)
    row = np.array([0.0, 1.0, 0.0, 0.0])
    error = rng.normal(size=4)
    S = np.diag([2.0, 0.5, 7.0, 0.1])  # x = S z
    Si = np.linalg.inv(S)
    scaled = from_linearization(Si @ A @ S, row @ S, list("abcd"), "y")
    plain = from_linearization(A, row, list("abcd"), "y")
    np.testing.assert_allclose(scaled.amplitudes(Si @ error), plain.amplitudes(error), rtol=1e-10)


def test_modal_cost_weights_every_modes_squared_amplitude_by_the_lowest_frequency():
    # Eq. 28 with Eq. 27: alpha_i E_i = w_1^2/2 a_i^2
    cost = modal_cost(np.array([[1.0, 2.0, 0.5]]), np.array([0.8, 2.0, 3.0]),
                      np.array([True, True, True]))
    assert cost.tolist() == [pytest.approx(0.5 * 0.64 * (1 + 4 + 0.25), rel=1e-15)]


def _costs_both_ways(spec_name, undamped):
    """The modal cost of Eq. 28 by the paper's M, K route and from A and C, at every design
    sample, for the final states of the unshaped step and of the paper's modal shaper."""
    spec = load_spec(SPECS / f"{spec_name}.toml")
    modal = [p for p in spec.baselines if p.stem.endswith("modal")][0]
    shapers = [Shaper.step(), read_shaper(modal)]
    pairs = []
    with Plant(spec.fmu) as plant:
        for sample in design_samples(spec):
            parameters = {**spec.parameters, **undamped, **sample}
            model = sample_model(plant, parameters, spec.output, spec.final, spec.energy)
            for shaper in shapers:
                plant.set_parameters(parameters)
                end = plant.run(shaper, stop_time=spec.final_time, final=spec.final).states
                q = [end[n] for n in model.modes.positions]
                v = [end[n] for n in model.rates]
                x = np.array([end[n] for n in model.states])
                by_mass = model.modes.residual_cost(q, v, model.target, "modal")
                by_output = float(model.output_modes.residual_cost(x - model.equilibrium))
                pairs.append((by_mass, by_output))
    return np.array(pairs)


@pytest.mark.parametrize("spec_name, undamped", [
    ("oscillator", {"kd": 0.0}),
    ("crane", {"kd": 0.0, "a": 0.0}),
])
def test_without_damping_the_two_routes_are_the_same_quantity(spec_name, undamped):
    pairs = _costs_both_ways(spec_name, undamped)
    assert np.all(pairs[:, 0] > 0)
    np.testing.assert_allclose(pairs[:, 1], pairs[:, 0], rtol=1e-8)
