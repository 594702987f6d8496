"""FMUs nobody wrote for cosim (tests/foreign.py) load through cosim's plant layer and move like the
bundled oscillator: they are its physics (Kumar & Singh 2010, Eq. 8 with the PD of Eq. 35) under
other names, other generators and other integrators."""

from __future__ import annotations

import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from foreign import NAMES

from cosim.fmi.plant import Plant
from cosim.shapers.filter import Shaper

OSCILLATOR = Path(__file__).resolve().parents[1] / "fmus" / "ThreeMassOscillator.fmu"
SHAPER = Shaper((0.2, 0.12, 0.33, 0.12, 0.04, 0.19), (0.0, 3.24, 5.87, 8.08, 9.91, 12.0))
#: (FMU, interface) pairs: every interface each one has
CASES = [("CartChain", "CoSimulation"), ("LoadLine", "CoSimulation"), ("LoadLine", "ModelExchange"),
         ("SpringChain3", "CoSimulation"), ("SpringChain3", "ModelExchange")]
#: what each one offers, as its model description says
INTERFACES = {"CartChain": {"CoSimulation"}, "LoadLine": {"CoSimulation", "ModelExchange"},
              "SpringChain3": {"CoSimulation", "ModelExchange"}}


def renamed(name, values):
    return {NAMES[name][k]: v for k, v in values.items()}


@pytest.mark.parametrize("name", list(INTERFACES))
def test_loads_with_its_own_names(foreign_fmus, name):
    path = foreign_fmus[name]
    md = fmpy.read_model_description(str(path), validate=True)
    assert md.fmiVersion == ("3.0" if name.endswith("3") else "2.0")
    if name == "LoadLine":  # its own FMI layer, not the bundled one
        with zipfile.ZipFile(path) as zf:
            assert [n for n in zf.namelist() if n.startswith("sources/")] == ["sources/LoadLine.c"]
    with Plant(path) as plant, Plant(OSCILLATOR) as bundled:
        assert set(plant.kinds) == INTERFACES[name]
        assert plant.input.name == NAMES[name]["r"]
        names = {v.name for v in plant.parameters}
        assert names == {NAMES[name][v.name] for v in bundled.parameters}
        outputs = {v.name for v in plant.outputs}
        assert NAMES[name]["y"] in outputs
        assert ("E" in outputs) is False and (NAMES[name]["E"] in outputs) == (NAMES[name]["E"] is not None)
    if name == "CartChain":
        assert not md.modelExchange and not md.coSimulation.canGetAndSetFMUstate
    if name == "LoadLine":
        assert not md.modelExchange.providesDirectionalDerivative
        assert sorted(v.valueReference for v in md.modelVariables)[0] == 10  # not indices


@pytest.mark.parametrize("name,interface", CASES)
def test_shaped_trajectory_matches_the_bundled_oscillator(foreign_fmus, name, interface):
    """The same shaped move at both ends of the spec's stiffness range: the output trajectory and
    the states at T agree with the bundled FMU run at tolerance 1e-10. CartChain steps exactly
    (the held input's solution through the eigendecomposition, rounding ~1e-14); LoadLine
    integrates by RK4 on 2 ms sub-steps: h*w <= 0.006 for the fastest mode (2.7 rad/s), a
    global error ~1e-11 over 12 s; Model Exchange runs under cosim's integrator at 1e-10; so 1e-7
    leaves a margin above all of them (measured: at most 2.2e-10)."""
    with (Plant(foreign_fmus[name], interface=interface, tolerance=1e-10) as plant,
          Plant(OSCILLATOR, interface="CoSimulation", tolerance=1e-10) as bundled):
        for k in (0.6, 1.4):
            plant.set_parameters(renamed(name, {"k": k}))
            bundled.set_parameters({"k": k})
            got = plant.run(SHAPER, stop_time=12.0, trajectory=49)
            want = bundled.run(SHAPER, stop_time=12.0, trajectory=49)
            assert got.time == want.time == 12.0 and got.reference == pytest.approx(1.0)
            y, tip = NAMES[name]["y"], NAMES[name]["v3"]
            np.testing.assert_allclose(got.trajectory["time"], want.trajectory["time"], rtol=0, atol=1e-12)
            assert np.abs(want.trajectory["y"]).max() > 0.5  # a real move
            np.testing.assert_allclose(got.trajectory[y], want.trajectory["y"], rtol=0, atol=1e-7)
            np.testing.assert_allclose(got.trajectory[tip], want.trajectory["v3"], rtol=0, atol=1e-7)
            assert got.outputs[y] == pytest.approx(want.outputs["y"], abs=1e-7)
            if NAMES[name]["E"]:
                assert got.outputs[NAMES[name]["E"]] == pytest.approx(want.outputs["E"], abs=1e-7)
                assert got.outputs[NAMES[name]["F"]] == pytest.approx(want.outputs["F"], abs=1e-7)
            # the second run reuses the instance (fmi2Reset / fmi3Reset, or a new instance)
            again = plant.run(SHAPER, stop_time=12.0, trajectory=49)
            np.testing.assert_array_equal(again.trajectory[y], got.trajectory[y])


@pytest.mark.parametrize("name", ["LoadLine", "SpringChain3"])
def test_model_exchange_equations_match_the_bundled_oscillator(foreign_fmus, name):
    """The right-hand sides through cosim's Model Exchange functions: the same equations, to
    rounding, at random states and inputs (LoadLine's are written apart, so its floating-point
    operations differ)."""
    rng = np.random.default_rng(9)
    with Plant(foreign_fmus[name]) as plant, Plant(OSCILLATOR) as bundled:
        plant.set_parameters(renamed(name, {"k": 1.3, "kp": 4.0}))
        bundled.set_parameters({"k": 1.3, "kp": 4.0})
        f, g = plant.model_functions(energy_output=None), bundled.model_functions()
        assert len(f.states) == 6 and f.inputs == [NAMES[name]["r"]]
        for _ in range(5):
            x, u = rng.normal(size=6), rng.normal(size=1)
            np.testing.assert_allclose(f.derivatives(x, u), g.derivatives(x, u), rtol=1e-14, atol=1e-14)
        f.close()
        g.close()
