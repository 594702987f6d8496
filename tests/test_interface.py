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

import numpy as np
import pytest

from cosim.control.loop import ClosedLoop, open_plant
from cosim.control.plain import CompiledPlant
from cosim.fmi.plant import Plant
from cosim.modes.model import settle_model
from cosim.run.settle import window_for
from cosim.shapers.filter import Shaper, read_shaper
from cosim.spec.reader import load_spec
from conftest import ROOT
from euler import STEP, euler_fmu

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
