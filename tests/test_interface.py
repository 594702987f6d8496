"""Which FMI interface runs, and runs that no shaper can break.

- Nearly coincident impulses: merged on reading a shaper file; the compiled loop's smallest step
  is relative to its segment, so a shaper with an impulse a few ulps after another (what an
  optimizer may write) runs to the same end as the merged one.
- A bare Model Exchange plant runs through the same compiled loop, to the end the Python path
  (fmpy's CVode) reaches, within the integrator's tolerance.
- The Euler test FMUs (tests/euler.py): a Co-Simulation of fixed-step forward Euler at 1 ms
  that advances in whole steps, and an exact Model Exchange interface.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import ROOT, cosim
from euler import STEP, euler_fmu
from exact_oscillator import worst_residual
from small_spec import small_spec

from cosim.control.interface import AGREEMENT, choose_interface, fixed_step
from cosim.control.loop import ClosedLoop, open_plant
from cosim.control.plain import CompiledPlant
from cosim.fmi.plant import Plant
from cosim.modes.model import settle_model
from cosim.run.settle import window_for
from cosim.shapers.filter import Shaper, read_shaper
from cosim.spec.reader import load_spec

SPECS, FMUS = ROOT / "specs", ROOT / "fmus"
#: an impulse a few ulps after the first: what an optimizer's iterate may put there
TINY = Shaper([0.3, 0.3, 0.4], [0.0, 1.5e-323, 1.0])
MERGED = Shaper([0.6, 0.4], [0.0, 1.0])
T = 5.0


@pytest.fixture(scope="session")
def euler(tmp_path_factory):
    folder = tmp_path_factory.mktemp("euler")
    return lambda name: euler_fmu(name, folder)


def test_reading_a_shaper_merges_impulses_closer_than_a_billionth_of_T(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text("[shaper]\namplitudes = [0.3, 0.3, 0.2, 0.2]\n"
                    "times = [0.0, 1.5e-323, 0.5, 2.0]\n")
    shaper = read_shaper(path)
    assert shaper.times == (0.0, 0.5, 2.0)
    assert shaper.amplitudes == pytest.approx((0.6, 0.2, 0.2), abs=1e-15)
    # 1e-9 of T apart is kept: a plant could tell
    kept = Shaper([0.5, 0.5], [1.0, 1.0 + 3e-9]).merged()
    assert kept.times == (1.0, 1.0 + 3e-9)


def test_compiled_loop_runs_a_shaper_with_nearly_coincident_impulses():
    spec = load_spec(SPECS / "oscillator-plant.toml")
    with ClosedLoop(Plant(spec.fmu, interface="ModelExchange"), spec.controller, spec.energy,
                    owns=True) as loop:
        tiny, merged = loop.run(TINY, T), loop.run(MERGED, T)
    for name in merged.states:  # the same ODE: equal far inside the integrator's tolerance
        assert tiny[name] == pytest.approx(merged[name], abs=1e-9)


@pytest.mark.parametrize("interface", ["ModelExchange", "CoSimulation"])
def test_bare_plant_runs_a_shaper_with_nearly_coincident_impulses(interface):
    with Plant(FMUS / "ThreeMassOscillator.fmu", interface=interface) as plant:
        tiny, merged = plant.run(TINY, T), plant.run(MERGED, T)
    for name in merged.states:
        assert tiny[name] == pytest.approx(merged[name], abs=1e-9)


def test_bare_model_exchange_plant_runs_in_the_compiled_loop():
    shaper = read_shaper(SPECS / "paper" / "table1-modal.toml")
    T = shaper.final_time
    fmu = FMUS / "ThreeMassOscillator.fmu"
    with open_plant(fmu, interface="ModelExchange") as compiled, \
            Plant(fmu, interface="ModelExchange") as python, Plant(fmu) as cs:
        assert isinstance(compiled, CompiledPlant) and compiled.compiled()
        for plant in (compiled, python, cs):
            plant.set_parameters({"k": 0.7})
        window = window_for(settle_model(python, {"k": 0.7}, "y", 1.0), "y", 0.02)
        ends = [p.run(shaper, T, window=window) for p in (compiled, python, cs)]
    # the tolerance is 1e-8: over a manoeuvre the global error stays within ~1e-7 of the move
    for name in ends[1].states:
        assert ends[0][name] == pytest.approx(ends[1][name], abs=1e-7)
        # the Co-Simulation integrates with the same pair and step control: the same steps
        assert ends[0][name] == pytest.approx(ends[2][name], abs=1e-12)
    assert ends[0].residual.peak == pytest.approx(ends[1].residual.peak, abs=1e-7)
    assert ends[0].residual.peak > 1e-3  # a residual there is, and the two see the same one
    assert ends[0].outputs["F"] == pytest.approx(ends[1].outputs["F"], abs=1e-7)


def test_bare_compiled_plant_runs_a_shaper_with_nearly_coincident_impulses():
    with open_plant(FMUS / "ThreeMassOscillator.fmu", interface="ModelExchange") as plant:
        assert plant.compiled()
        tiny, merged = plant.run(TINY, T), plant.run(MERGED, T)
    for name in merged.states:
        assert tiny[name] == pytest.approx(merged[name], abs=1e-9)


# -- the interface chosen by evidence -------------------------------------------------------

def test_a_fixed_step_co_simulation_is_caught_and_model_exchange_used(euler):
    fmu = euler("EulerOscillator")
    choice = choose_interface(fmu, None, {"k": 1.0}, 12.0)
    assert choice.interface == "ModelExchange"
    # forward Euler at 1 ms over 18 s of a mode near 2 rad/s: amplitudes off by about
    # (w h)^2 / 2 per step, 18000 steps: ~1e-2 of the move, far beyond a residual's accuracy
    assert 1e-3 < choice.difference < 0.2
    assert choice.reason.startswith("the FMU's Co-Simulation differs from its Model Exchange by")
    assert choice.reason.endswith(": using Model Exchange")
    forced = choose_interface(fmu, "CoSimulation", {"k": 1.0}, 12.0)
    assert forced.interface == "CoSimulation" and "[plant] interface" in forced.reason


def test_an_accurate_co_simulation_is_kept():
    # the bundled FMU's Co-Simulation is the same Dormand-Prince pair as the compiled loop
    choice = choose_interface(FMUS / "ThreeMassOscillator.fmu", None, {"k": 1.0}, 12.0)
    assert choice.interface == "CoSimulation" and choice.difference < AGREEMENT


def test_the_fixed_step_is_found_by_probing(euler):
    assert fixed_step(euler("EulerOscillatorCS"), {"k": 1.0}, 12.0) == pytest.approx(STEP,
                                                                                     rel=1e-6)
    assert fixed_step(FMUS / "ThreeMassOscillator.fmu", {"k": 1.0}, 12.0) is None


def test_info_shows_the_co_simulation_capabilities(euler):
    from click.testing import CliRunner

    from cosim.cli import main

    done = CliRunner().invoke(main, ["info", str(euler("EulerOscillatorCS"))])
    assert done.exit_code == 0, done.output
    section = done.output.split("Co-Simulation:\n")[1]
    assert "fixed internal step: not declared" in section  # FMI 2 cannot declare it
    assert "variable step sizes: yes" in section and "can get/set state: yes" in section
    # what a closed loop's interpolated coupling needs: the Euler FMU has neither, the bare
    # plant both
    assert "interpolates inputs: no" in section
    assert "output derivatives up to order: 0" in section
    done = CliRunner().invoke(main, ["info", str(FMUS / "ThreeMassOscillatorPlant.fmu")])
    section = done.output.split("Co-Simulation:\n")[1]
    assert "interpolates inputs: yes" in section
    assert "output derivatives up to order: 1" in section


# -- designs on the fixed-step FMUs, judged by the exact reference ---------------------------

def _design(tmp_path, fmu, name, extra="", interface=None):
    spec = tmp_path / f"{name}.toml"
    text = small_spec(fmu, methods=("modal",), starts=2, iterations=10)
    if interface:
        text = text.replace('energy = "E"\n', f'energy = "E"\ninterface = "{interface}"\n')
    spec.write_text(text.replace("final_time = 12.0\n", f"final_time = 12.0\n{extra}")
                    .replace("[execution]\n", "[execution]\nworkers = 1\n"))
    out = tmp_path / name
    done = cosim("design", spec, "--out", out)
    assert done.returncode == 0, done.stderr
    return json.loads((out / "results.json").read_text()), done.stdout


@pytest.mark.slow
def test_designs_on_the_fixed_step_fmus_match_the_model_exchange_route(euler, tmp_path):
    ks = np.linspace(0.7, 1.3, 13)
    default, shown = _design(tmp_path, euler("EulerOscillator"), "default")
    assert default["interface"] == "ModelExchange"
    assert default["interface_reason"].startswith("the FMU's Co-Simulation differs")
    assert "interface: the FMU's Co-Simulation differs" in shown
    forced, _ = _design(tmp_path, euler("EulerOscillator"), "forced",
                        interface="ModelExchange")
    assert forced["interface_reason"] == "Model Exchange, as [plant] interface says"
    stepped, _ = _design(tmp_path, euler("EulerOscillatorCS"), "stepped", "settle_window = 20.0\n")
    assert stepped["interface"] == "CoSimulation"
    assert any("whole fixed steps of 0.001 s" in n for n in stepped["notes"])

    def designed(results):
        [entry] = [s for s in results["shapers"] if s["role"] == "designed"]
        return entry

    reference = {name: worst_residual(designed(r)["amplitudes"], designed(r)["times"], ks)
                 for name, r in (("default", default), ("forced", forced),
                                 ("stepped", stepped))}
    assert reference["default"] == pytest.approx(reference["forced"], rel=0.01)
    assert reference["stepped"] == pytest.approx(reference["forced"], rel=0.01)
    # the stepped design's times are on the FMU's grid
    times = np.array(designed(stepped)["times"][:-1])
    assert np.allclose(times / STEP, np.round(times / STEP), atol=1e-6)


def test_a_declared_fixed_internal_step_is_read_and_shown(tmp_path):
    """FMI 3 declares the step (fixedInternalStepSize): read, not probed, and shown by info."""
    import shutil

    from click.testing import CliRunner
    from faulty import BUNDLED_COMMON, OSCILLATOR_C, TEST_SRC

    from cosim.cli import main
    from cosim.fmi.build import build_fmu

    source = tmp_path / "ThreeMassOscillator3"
    shutil.copytree(TEST_SRC / "ThreeMassOscillator3", source)
    description = source / "modelDescription.xml"
    text = description.read_text()
    description.write_text(text.replace('<CoSimulation modelIdentifier="ThreeMassOscillator3"',
                                        '<CoSimulation modelIdentifier="ThreeMassOscillator3" '
                                        'fixedInternalStepSize="0.002"', 1))
    fmu = build_fmu(source, tmp_path / "Declared.fmu", common=(BUNDLED_COMMON, OSCILLATOR_C,
                                                                TEST_SRC / "common" / "fmi3common.c"))
    assert fixed_step(fmu, {"k": 1.0}, 12.0) == 0.002
    done = CliRunner().invoke(main, ["info", str(fmu)])
    assert done.exit_code == 0, done.output
    assert "fixed internal step: 0.002 s" in done.output.split("Co-Simulation:\n")[1]


# -- the optimizer on a plant that steps in whole fixed steps --------------------------------

def _start_on_stepped_plant(euler, grid):
    from cosim.evaluation.runner import Runner, RunSetup
    from cosim.modes.model import sample_model
    from cosim.robust.minimax import Filter, Problem, solve_start

    fmu = euler("EulerOscillator")
    setup = RunSetup.from_file(fmu, interface="CoSimulation", parameters={"kp": 5.0, "kd": 0.1})
    runner = Runner(setup, fmu)
    samples = ({"k": 0.8}, {"k": 1.2})
    models = tuple(sample_model(runner.plant, s, "y", 1.0, "E") for s in samples)
    problem = Problem("modal", Filter(4, 12.0), samples, np.ones(2), models, max_iterations=4,
                      time_grid=grid)
    start = Shaper([0.25, 0.25, 0.25, 0.25], [0.0, 4.0004, 8.0004, 12.0])
    return solve_start(runner, problem, "start", start)


def test_a_start_frozen_by_the_fixed_step_is_not_reported_converged(euler):
    # differences of 1e-5 s inside one 1 ms step: the costs do not move with any impulse time
    result = _start_on_stepped_plant(euler, None)
    assert not result.success
    assert "piecewise constant" in result.message


def test_impulse_times_on_the_fixed_step_grid_move_in_whole_steps(euler):
    result = _start_on_stepped_plant(euler, STEP)
    assert "piecewise constant" not in result.message
    times = np.array(result.shaper.times)
    assert np.allclose(times / STEP, np.round(times / STEP), atol=1e-9)
    # the times left the start's (whole steps of the gradient see the modes)
    assert np.max(np.abs(times[1:3] - [4.0, 8.0])) > STEP
