"""The plant layer's FMI 3.0 path against an FMI 3.0 build of the oscillator (tests/fmus/src/
ThreeMassOscillator3: the bundled equations and FMI 2 core under an FMI 3 adapter)."""

import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from faulty import oscillator3_fmu

from cosim.fmi.plant import Plant
from cosim.shapers.filter import Shaper

ROOT = Path(__file__).resolve().parents[1]
OSCILLATOR = ROOT / "fmus" / "ThreeMassOscillator.fmu"
SHAPER = Shaper((0.2, 0.12, 0.33, 0.12, 0.04, 0.19), (0.0, 3.24, 5.87, 8.08, 9.91, 12.0))
INTERFACES = ("CoSimulation", "ModelExchange")


@pytest.fixture(scope="session")
def fmu3(tmp_path_factory):
    return oscillator3_fmu(tmp_path_factory.mktemp("fmi3"))


def test_is_an_fmi3_fmu_with_both_interfaces(fmu3):
    with zipfile.ZipFile(fmu3) as zf:
        names = zf.namelist()
    assert f"binaries/{fmpy.platform_tuple}/ThreeMassOscillator3{fmpy.sharedLibraryExtension}" in names
    assert "sources/buildDescription.xml" in names
    md = fmpy.read_model_description(str(fmu3), validate=True)  # schema-valid FMI 3.0
    assert md.fmiVersion == "3.0"
    with Plant(fmu3) as plant, Plant(OSCILLATOR) as plant2:
        assert plant.fmi_version.startswith("3.")
        assert set(plant.kinds) == set(INTERFACES)
        assert plant.states == plant2.states
        assert plant.input.name == "r"
        assert [v.name for v in plant.outputs] == [v.name for v in plant2.outputs]
        assert [(v.name, v.start) for v in plant.parameters] == [(v.name, v.start) for v in plant2.parameters]
        assert plant.default_experiment == plant2.default_experiment


@pytest.mark.parametrize("interface", INTERFACES)
@pytest.mark.parametrize("k", [0.6, 1.4])
def test_shaped_run_matches_the_fmi2_oscillator(fmu3, interface, k):
    with Plant(fmu3, interface=interface) as plant3, Plant(OSCILLATOR, interface=interface) as plant2:
        plant3.set_parameters({"k": k})
        plant2.set_parameters({"k": k})
        want = plant2.run(SHAPER, stop_time=12.0)
        for _ in range(2):  # the second run reuses the instance through fmi3Reset
            got = plant3.run(SHAPER, stop_time=12.0)
            assert got.time == want.time == 12.0 and got.reference == pytest.approx(1.0)
            for name in want.states:
                assert got.states[name] == pytest.approx(want.states[name], abs=1e-7), name
            for name in want.outputs:
                assert got.outputs[name] == pytest.approx(want.outputs[name], abs=1e-7), name
        assert not plant3._warned_reset


def test_trajectory_matches_the_fmi2_oscillator(fmu3):
    with Plant(fmu3) as plant3, Plant(OSCILLATOR) as plant2:
        a = plant3.run(SHAPER, stop_time=12.0, trajectory=25).trajectory
        b = plant2.run(SHAPER, stop_time=12.0, trajectory=25).trajectory
    assert a.dtype.names == b.dtype.names
    for name in a.dtype.names:
        np.testing.assert_allclose(a[name], b[name], rtol=0, atol=1e-7)


def test_model_functions_match_the_fmi2_oscillator(fmu3):
    rng = np.random.default_rng(20240607)
    with Plant(fmu3) as plant3, Plant(OSCILLATOR) as plant2:
        for plant in (plant3, plant2):
            plant.set_parameters({"k": 1.4, "kp": 4.0})
        f3, f2 = plant3.model_functions(), plant2.model_functions()
        assert (f3.states, f3.inputs, f3.outputs) == (f2.states, f2.inputs, f2.outputs)
        assert (f3.positions, f3.rates) == (f2.positions, f2.rates) == (["x1", "x2", "x3"], ["v1", "v2", "v3"])
        np.testing.assert_array_equal(f3.nominals, f2.nominals)
        for _ in range(3):
            x, u = rng.normal(size=6), rng.normal(size=1)
            np.testing.assert_allclose(f3.derivatives(x, u), f2.derivatives(x, u), rtol=1e-15, atol=1e-15)
            np.testing.assert_allclose(f3.output_values(x, u), f2.output_values(x, u), rtol=1e-15, atol=1e-15)
            j3, j2 = f3.directional_jacobians(x, u), f2.directional_jacobians(x, u)
            assert j3 is not None, "FMI 3 providesDirectionalDerivatives not seen"
            for a, b in zip(j3, j2):
                np.testing.assert_allclose(a, b, rtol=1e-15, atol=1e-15)
        f3.close()
        f2.close()


def test_fmi3_fmu_without_binary_is_built_from_its_sources(fmu3, tmp_path):
    stripped = tmp_path / "NoBinary3.fmu"
    with zipfile.ZipFile(fmu3) as src, zipfile.ZipFile(stripped, "w") as dst:
        for info in src.infolist():
            if not info.filename.startswith("binaries/"):
                dst.writestr(info, src.read(info))
    with Plant(stripped) as plant, Plant(fmu3) as plant3:
        assert plant.run(SHAPER, stop_time=12.0).states == plant3.run(SHAPER, stop_time=12.0).states
        built = plant._directory / "binaries" / fmpy.platform_tuple
        assert (built / f"ThreeMassOscillator3{fmpy.sharedLibraryExtension}").is_file()
