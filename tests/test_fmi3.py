"""The plant layer's FMI 3.0 path against an FMI 3.0 build of the oscillator (tests/fmus/src/
ThreeMassOscillator3: the bundled equations and FMI 2 core under an FMI 3 adapter), and FMI 3
arrays and structural parameters against StateSpace3 (tests/fmus/src/StateSpace3: the
oscillator's closed loop as der(x) = A x + B u, y = C x + D u with array variables)."""

import re
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from conftest import cosim
from faulty import oscillator3_fmu

from cosim.errors import BadInput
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


# -- FMI 3 arrays and structural parameters: tests/fmus/src/StateSpace3 ----------------------
# der(x) = A x + B u, y = C x + D u whose start values are the bundled oscillator's closed loop
# (m1 = m2 = m3 = 1, k = 1, kp = 5, kd = 0.1): x = [x1 x2 x3 v1 v2 v3], u = [r], y = [x3 v3].

STATES = ["x1", "x2", "x3", "v1", "v2", "v3"]


def oscillator_a(k=1.0, kp=5.0, kd=0.1):
    """The oscillator's closed-loop A (Kumar & Singh 2010, Eq. 8 with the PD of Eq. 35), unit
    masses, states [x1 x2 x3 v1 v2 v3]."""
    a = np.zeros((6, 6))
    a[0:3, 3:6] = np.eye(3)
    a[3, :] = [-(k + kp), k, 0, -kd, 0, 0]
    a[4, :] = [k, -2 * k, k, 0, 0, 0]
    a[5, :] = [0, k, -k, 0, 0, 0]
    return a


@pytest.fixture(scope="session")
def state_space(foreign_fmus):
    return foreign_fmus["StateSpace3"]


def test_arrays_are_read_with_their_dimensions_and_start_values(state_space):
    md = fmpy.read_model_description(str(state_space), validate=True)  # schema-valid FMI 3.0
    assert md.fmiVersion == "3.0"
    with Plant(state_space) as plant:
        shapes = {v.name: (v.shape, v.dimensions) for v in plant.arrays}
        assert shapes == {"A": ((6, 6), ("n", "n")), "B": ((6, 1), ("n", "m")),
                          "C": ((2, 6), ("r", "n")), "D": ((2, 1), ("r", "m")),
                          "x0": ((6,), ("n",)), "u": ((1,), ("m",)), "y": ((2,), ("r",)),
                          "x": ((6,), ("n",)), "der(x)": ((6,), ("n",))}
        np.testing.assert_array_equal(np.reshape(plant.variables["A"].starts, (6, 6)), oscillator_a())
        assert plant.variables["A[4,1]"].start == -6.0 and plant.variables["B[4,1]"].start == 5.0
        assert [(v.name, v.start, v.min, v.max) for v in plant.structural_parameters] == [
            ("n", 6, 1, 16), ("m", 1, 1, 16), ("r", 2, 1, 16)]
        assert plant.states == [f"x[{i}]" for i in range(1, 7)]
        assert plant.input.name == "u[1]"
        assert [v.name for v in plant.outputs] == ["y[1]", "y[2]"]
        assert plant.variables["der(x)[3]"].derivative_of == "x[3]"


@pytest.mark.parametrize("interface", INTERFACES)
def test_array_plant_runs_as_the_bundled_oscillator(state_space, interface):
    """The same ODE: Model Exchange integrates both with the same CVode (agreement to rounding),
    Co-Simulation the oscillator with its Dormand-Prince at 1e-8, StateSpace3 with RK4 at 1 ms
    (local error ~(w h)^5 ~ 1e-13): 1e-7 as for the FMI 3 build of the oscillator above."""
    tol = 1e-9 if interface == "ModelExchange" else 1e-7
    with Plant(state_space, interface=interface) as plant, Plant(OSCILLATOR, interface=interface) as bundled:
        cases = [({"k": 0.6}, {"k": 0.6}),  # the scalar k filling A
                 ({"A": oscillator_a(k=1.4).tolist()}, {"k": 1.4}),  # A set whole
                 ({"A[4,4]": -0.3}, {"kd": 0.3})]  # one element
        for mine, theirs in cases:
            plant.set_parameters({"k": 1.0, "A": oscillator_a().tolist(), **mine})
            bundled.set_parameters({"k": 1.0, "kd": 0.1, **theirs})
            got, want = plant.run(SHAPER, stop_time=12.0), bundled.run(SHAPER, stop_time=12.0)
            assert got.outputs["y[1]"] == pytest.approx(want.outputs["y"], abs=tol), mine
            assert got.outputs["y[2]"] == pytest.approx(want.states["v3"], abs=tol), mine
            for i, name in enumerate(STATES, start=1):
                assert got.states[f"x[{i}]"] == pytest.approx(want.states[name], abs=tol), (mine, name)
        assert not plant._warned_reset


@pytest.mark.parametrize("interface", INTERFACES)
def test_structural_parameters_resize_the_model_in_configuration_mode(state_space, interface):
    """n = m = r = 1: a first-order lag der(x) = -a x + b u, y = c x; a unit step gives
    y(t) = c b / a (1 - exp(-a t)). Then back to the start shape on the same plant."""
    a, b, c = 2.0, 3.0, 0.5
    with Plant(state_space, interface=interface) as plant:
        plant.set_parameters({"A": [[-a]], "n": 1, "m": 1, "r": 1, "B": [[b]], "C": [[c]],
                              "D": [[0.0]], "x0": [0.0]})
        assert plant.states == ["x[1]"] and [v.name for v in plant.outputs] == ["y[1]"]
        assert plant.variables["A"].shape == (1, 1) and "A[2,1]" not in plant.variables
        for t in (0.5, 1.0):
            result = plant.run(Shaper.step(), stop_time=t)
            assert result.outputs["y[1]"] == pytest.approx(c * b / a * (1 - np.exp(-a * t)), rel=1e-8)
        plant.set_parameters({"n": 2, "A": [[-a, 0.0], [0.0, -1.0]], "B": [[b], [0.0]],
                              "C": [[c, 1.0]], "x0": [0.0, 0.25]})
        result = plant.run(Shaper.step(), stop_time=1.0)  # the instance is reset and reconfigured
        want = c * b / a * (1 - np.exp(-a)) + 0.25 * np.exp(-1.0)
        assert result.outputs["y[1]"] == pytest.approx(want, rel=1e-8)
        assert plant.states == ["x[1]", "x[2]"]


def test_wrong_array_values_are_cosim_messages_never_fmu_calls(state_space):
    with Plant(state_space) as plant:
        cases = [
            ({"A": 1.0}, "is a 6 x 6 array (n x n): give all 36 values"),
            ({"A": [[1.0, 2.0]]}, "is 6 x 6 (n x n) with n = 6, m = 1, r = 2; the value given is 1 x 2"),
            ({"x0": [[0.0] * 6]}, "the value given is 1 x 6"),
            ({"A": [[1.0, 2.0], [3.0]]}, "rectangular array"),
            ({"k": [1.0, 2.0]}, "is a scalar: give it one number"),
            ({"n": 1.5}, "give it a whole number, not 1.5"),
            ({"n": 17}, "n = 17 is outside its declared range: n in [1, 16]"),
            ({"A[7,1]": 0.0}, "no variable 'A[7,1]': A is a 6 x 6 array with n = 6, its elements "
                               "A[1,1] to A[6,6]"),
            ({"y[1]": 0.0}, "is a output variable and cannot be set"),
        ]
        for values, message in cases:
            with pytest.raises(BadInput, match=re.escape(message)):
                plant.set_parameters(values)
        plant.set_parameters({"n": 1})  # a size the FMU allows, but A's start values are 6 x 6
        with pytest.raises(BadInput, match=re.escape("with n = 1, m = 1, r = 2, A in StateSpace3.fmu "
                                                     "is 1 x 1 and the FMU declares 36 start values")):
            plant.run(Shaper.step(), stop_time=1.0)
        assert not any("nValues" in line for line in plant._log)  # the FMU was never called wrong
    with Plant(state_space, input="u") as plant:
        with pytest.raises(BadInput, match=re.escape("'u' in StateSpace3.fmu is an array of 1 inputs; "
                                                     "cosim drives one: name an element such as 'u[1]'")):
            plant.run(Shaper.step(), stop_time=1.0)


def test_cli_info_lists_dimensions_start_values_and_structural_parameters(state_space):
    result = cosim("info", state_space)
    assert result.returncode == 0, result.stderr
    lines = [line.strip() for line in result.stdout.splitlines()]
    assert ("A [6 x 6] (n x n) = [[0, 0, 0, 1, 0, 0], [0, 0, 0, 0, 1, 0], [0, 0, 0, 0, 0, 1], "
            "[-6, 1, 0, -0.1, 0, 0], [1, -2, 1, 0, 0, 0], [0, 1, -1, 0, 0, 0]]   system matrix") in lines
    assert "B [6 x 1] (n x m) = [[0], [0], [0], [5], [0], [0]]   input matrix" in lines
    assert "x0 [6] (n) = [0, 0, 0, 0, 0, 0]   initial state" in lines
    at = lines.index("structural parameters (sizes, set in configuration mode):")
    assert lines[at + 1:at + 4] == ["n = 6 in [1, 16]   number of states",
                                    "m = 1 in [1, 16]   number of inputs",
                                    "r = 2 in [1, 16]   number of outputs"]
    assert "y [2] (r)   outputs" in lines and "u[1] = 0   inputs" in lines


def test_cli_set_takes_arrays_and_sizes(state_space, tmp_path):
    csv = tmp_path / "lag.csv"
    result = cosim("simulate", state_space, "--set", "n=1", "--set", "r=1", "--set", "A=[[-2]]",
                   "--set", "B=[[2]]", "--set", "C=[[1]]", "--set", "D=[[0]]", "--set", "x0=[0]",
                   "--stop-time", "1", "--csv", csv)
    assert result.returncode == 0, result.stderr
    last = csv.read_text().strip().splitlines()[-1].split(",")
    assert float(last[0]) == 1.0 and float(last[2]) == pytest.approx(1 - np.exp(-2.0), rel=1e-8)
    for args, message in [
        (["--set", "n=1"], "set A as well"),
        (["--set", "A=1"], "give all 36 values"),
        (["--set", "A=[[1,2],[3]]"], "--set A: the rows of an array must be equally long"),
        (["--set", "A=[[1,x]]"], "--set A: '[[1,x]]' is not an array of numbers"),
    ]:
        result = cosim("simulate", state_space, *args, "--stop-time", "1")
        assert result.returncode == 2, (args, result.stdout)
        assert len(result.stderr.strip().splitlines()) == 1 and message in result.stderr, result.stderr


def test_spec_reads_whole_arrays_and_elements(state_space, tmp_path):
    from cosim.api import load_spec

    spec = tmp_path / "s.toml"
    body = (f'[plant]\nfmu = "{state_space.as_posix()}"\ninput = "u[1]"\noutput = "y[1]"\n'
            'performance = "0.5*sqrt(y[2]**2 + (y[1] - r)**2)"\n[parameters]\n{parameters}\n'
            '[uncertainty.parameters."A[4,4]"]\nrange = [-0.15, -0.05]\nnominal = -0.1\n'
            '[manoeuvre]\nfinal_time = 12.0\n[filter]\nimpulses = 4\n[design]\nmethods = ["modal"]\n')
    spec.write_text(body.replace("{parameters}", 'x0 = [0, 0, 0, 0, 0, 0.0]\n"A[4,1]" = -6.0\nk = 1.0'))
    loaded = load_spec(spec)
    assert loaded.parameters == {"x0": (0.0,) * 6, "A[4,1]": -6.0, "k": 1.0}
    assert f"{loaded.parameters['x0']}" == "[0, 0, 0, 0, 0, 0]"
    assert [u.name for u in loaded.uncertain] == ["A[4,4]"] and loaded.input == "u[1]"
    spec.write_text(body.replace("{parameters}", "k = 1.0").replace('"u[1]"', '"u[2]"'))
    result = cosim("design", spec, "--out", tmp_path / "out")
    assert result.returncode == 2 and ("no variable 'u[2]': u is a 1-element array with m = 1, its elements u[1] to u[1]"
                                       in result.stderr), result.stderr
    for parameters, message in [('x0 = [0, [1]]', "parameters.x0 (line 7): the rows of an array"),
                                ('x0 = [0, "a"]', "an array holds numbers only"),
                                ('x0 = [1, 2]', "the value given is 2")]:
        spec.write_text(body.replace("{parameters}", parameters))
        result = cosim("design", spec, "--out", tmp_path / "out")
        assert result.returncode == 2 and message in result.stderr, result.stderr
        assert len(result.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("mine,theirs", [({"k": 0.6}, {"k": 0.6}), ({"A[4,4]": -0.15}, {"kd": 0.15})])
def test_array_fmu_linearizes_as_the_bundled_oscillator(state_space, mine, theirs):
    """What the modal designs below rest on: the same A, B, C, D at a sample of the uncertain
    parameter, k or A[4,4] = -kd, both from the FMUs' directional derivatives (StateSpace3's
    over whole arrays, FMI 3's convention, which cosim maps to elements): equal to rounding."""
    from cosim.modes.linearize import linear_model

    with Plant(state_space) as plant, Plant(OSCILLATOR) as bundled:
        plant.set_parameters(mine)
        bundled.set_parameters({"kp": 5.0, "kd": 0.1, **theirs})
        f, g = plant.model_functions(), bundled.model_functions()
        try:
            got, want = linear_model(f, energy=False), linear_model(g, energy=False)
        finally:
            f.close()
            g.close()
    assert got.states == [f"x[{i}]" for i in range(1, 7)] and want.states == STATES
    assert got.jacobian_source == want.jacobian_source == "directional derivatives"
    assert max(got.jacobian_discrepancy.values()) < 1e-9  # against finite differences
    a, b = got.system, want.system
    np.testing.assert_allclose(a.A, b.A, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.B, b.B, rtol=0, atol=1e-12)
    (y,) = [i for i, name in enumerate(want.outputs) if name == "y"]
    assert got.outputs == ["y[1]", "y[2]"]
    np.testing.assert_allclose(a.C[0], b.C[y], rtol=0, atol=1e-12)


DESIGN_SPEC = """
[plant]
fmu = "{fmu}"
output = "{output}"
performance = "{performance}"
[parameters]
{parameters}
[uncertainty]
samples = 3
validation_factor = 1
[uncertainty.parameters.{uncertain}]
range = {range}
nominal = {nominal}
[manoeuvre]
final_time = 12.0
[filter]
impulses = 6
[design]
methods = ["modal"]
starts = 2
seed = 1
tolerance = 1e-10
max_iterations = 200
[execution]
workers = 1
"""


def _modal(tmp_path, name, **fields):
    from cosim.api import design

    spec = tmp_path / f"{name}.toml"
    spec.write_text(DESIGN_SPEC.format(**fields))
    study = design(spec, workers=1)
    return study.shapers["modal"], study.designs["modal"]


# two designs each (about 100 s on the shared machine): the fast tier checks the linearizations
# they rest on (test_array_fmu_linearizes_as_the_bundled_oscillator)
@pytest.mark.slow
@pytest.mark.parametrize("uncertain", ["k", "element"])
def test_array_fmu_designs_the_bundled_oscillators_shapers(state_space, tmp_path, uncertain):
    """The modal design (Eq. 28) over three samples of the stiffness k (the FMU's scalar k
    filling A), or of the damping gain kd as the element A[4,4] = -kd: both FMUs give the same
    A and C at every sample, to rounding (test_array_fmu_linearizes_as_the_bundled_oscillator),
    so the modes and costs are the same.

    Over k the samples come in the same order and the optimizer takes the same path: the
    shapers agree to 1e-6 relative (measured below 1e-9: the linearization's rounding). Over
    A[4,4] = -kd the grid runs the other way (kd 0.15, 0.1, 0.05): the per-sample costs are the
    bundled ones reversed, and the optimizer, which stops once the worst cost improves by less
    than 1e-6 over 30 iterations on a flat minimax (worst cost 5e-8), ends a little elsewhere:
    measured 6e-4 relative in the amplitudes and 5e-4 in the worst cost, so 2e-3 and 1e-3."""
    performance = "0.5*sqrt(y[2]**2 + (y[1] - r)**2)"
    if uncertain == "k":
        mine = dict(uncertain="k", range="[0.6, 1.4]", nominal="1.0", parameters="")
        theirs = dict(uncertain="k", range="[0.6, 1.4]", nominal="1.0", parameters="kp = 5.0\nkd = 0.1")
        rtol, order = 1e-6, slice(None)
    else:
        mine = dict(uncertain='"A[4,4]"', range="[-0.15, -0.05]", nominal="-0.1", parameters="k = 1.0")
        theirs = dict(uncertain="kd", range="[0.05, 0.15]", nominal="0.1", parameters="kp = 5.0\nk = 1.0")
        rtol, order = 2e-3, slice(None, None, -1)
    got, got_design = _modal(tmp_path, "mine", fmu=state_space.as_posix(), output="y[1]",
                             performance=performance, **mine)
    want, want_design = _modal(tmp_path, "bundled", fmu=OSCILLATOR.as_posix(), output="y",
                               performance="F", **theirs)
    np.testing.assert_allclose(got.amplitudes, want.amplitudes, rtol=rtol)
    np.testing.assert_allclose(got.times, want.times, rtol=rtol, atol=1e-9)
    assert got_design.worst == pytest.approx(want_design.worst, rel=rtol / 2)
    np.testing.assert_allclose(got_design.costs, want_design.costs[order], rtol=rtol / 2)
