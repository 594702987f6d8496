"""Designs over FMUs nobody wrote for cosim (tests/foreign.py): each spec differs from
specs/oscillator.toml only in its [plant] table and the parameter names, and the modal design
(Kumar & Singh 2010, Eq. 28) reaches the bundled oscillator's worst modal cost within 2%.

The FMUs are the bundled oscillator's physics, so the costs differ only by how each route gets
the modes: SpringChain3 (FMI 3.0, energy output `stored_energy`) through the paper's M and K, as
the bundled FMU; LoadLine (no energy output) through the linearization's A and C alone (each
mode's residual amplitude in the output), which at the spec's damping kd = 0.1 is not quite
Eq. 28's energy weighting; CartChain (pythonfmu, Co-Simulation only, no FMU state) through modes
identified from its co-simulated responses, the cost fitted to each run's output after T. To keep
the suite quick, all of them, the bundled oscillator too, run the same reduced spec: the modal
method alone, three samples, two starts, no baselines, no finer validation set.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from conftest import OSCILLATOR, SPECS, cosim
from foreign import NAMES

OSCILLATOR_SPEC = SPECS / "oscillator.toml"

#: the [plant] table of each FMU's spec (the bundled one as in specs/oscillator.toml)
PLANTS = {
    "SpringChain3": ('input = "target"\noutput = "last_pos"\nperformance = "last_index"\n'
                     'energy = "stored_energy"'),
    "LoadLine": ('input = "command"\noutput = "load_position"\n'
                 'performance = "0.5*sqrt(load_velocity**2 + (load_position - r)**2)"'),
    "CartChain": ('input = "setpoint"\noutput = "tip"\n'
                  'performance = "0.5*sqrt(tip_speed**2 + (tip - r)**2)"'),
}


def reduced(text: str) -> str:
    """The same reductions for every spec (the comparison stays like for like)."""
    for key, value in (("methods", '["modal"]'), ("starts", "2"), ("samples", "3"),
                       ("validation_factor", "1"), ("workers", "1")):
        text, n = re.subn(rf"^{key} = .*$", f"{key} = {value}", text, flags=re.M)
        assert n == 1, key
    text, n = re.subn(r"^baselines = .*\n", "", text, flags=re.M)
    assert n == 1
    return text


def with_plant(text: str, fmu: Path, plant: str, names: dict[str, str]) -> str:
    """specs/oscillator.toml with another [plant] table and the parameters renamed."""
    text, n = re.subn(r"^\[plant\]\n.*?\n\n", f'[plant]\nfmu = "{fmu.as_posix()}"\n{plant}\n\n', text,
                      flags=re.M | re.S)
    assert n == 1
    for old in ("kp", "kd"):
        text, n = re.subn(rf"^{old} = ", f"{names[old]} = ", text, flags=re.M)
        assert n == 1, old
    text, n = re.subn(r"^\[uncertainty\.parameters\.k\]$", f"[uncertainty.parameters.{names['k']}]", text,
                      flags=re.M)
    assert n == 1
    return text


def design(spec: Path, out: Path) -> dict:
    result = cosim("design", spec, "--out", out)
    assert result.returncode == 0, result.stderr[-2000:]
    return json.loads((out / "results.json").read_text())


@pytest.fixture(scope="module")
def bundled(tmp_path_factory):
    d = tmp_path_factory.mktemp("bundled-design")
    text = OSCILLATOR_SPEC.read_text()
    text = text.replace('fmu = "../fmus/ThreeMassOscillator.fmu"',
                        f'fmu = "{OSCILLATOR.as_posix()}"')
    spec = d / "oscillator.toml"
    spec.write_text(reduced(text))
    return design(spec, d / "out")


# the bundled design is shared by the module's tests: on one xdist worker
@pytest.mark.xdist_group("foreign-designs")
@pytest.mark.parametrize("name", [
    # CartChain: a Co-Simulation-only FMU in Python, its modes identified by co-simulation at
    # every sample, each run through the interpreter: minutes
    pytest.param(name, marks=pytest.mark.slow) if name == "CartChain" else name
    for name in PLANTS
])
def test_design_under_other_names_reaches_the_bundled_worst_modal_cost(foreign_fmus, bundled, name, tmp_path):
    text = with_plant(OSCILLATOR_SPEC.read_text(), foreign_fmus[name], PLANTS[name], NAMES[name])
    spec = tmp_path / f"{name}.toml"
    spec.write_text(reduced(text))
    got = design(spec, tmp_path / "out")
    want = bundled["designs"]["modal"]["worst_cost"]
    worst = got["designs"]["modal"]["worst_cost"]
    assert want > 0 and worst == pytest.approx(want, rel=0.02), (worst, want)
    # over the FMU's own names, and the designed shaper moves the load alike (the performance
    # index, Eq. 38, at the worst sample)
    assert [u["name"] for u in got["uncertain"]] == [NAMES[name]["k"]]
    assert got["performance"] == PLANTS[name].split('performance = "')[1].split('"')[0]

    def worst_performance(results):
        (modal,) = [s for s in results["shapers"] if s["label"] == "modal"]
        return modal["design"]["performance"]["max"]

    assert worst_performance(got) == pytest.approx(worst_performance(bundled), rel=0.02)
