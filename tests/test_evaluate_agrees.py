"""``cosim.evaluate`` and ``cosim evaluate`` are one pipeline (cosim.study.evaluate): for the same
spec, shapers, samples, costs and cycle time they give the same numbers at every sample, compute
the same costs, and refuse the same inputs with the same message (the option named as each
caller names it: ``samples`` in Python, ``--samples`` on the command line)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from small_spec import small_spec

import cosim
from cosim.errors import BadInput

ROOT = Path(__file__).resolve().parents[1]
OSCILLATOR = ROOT / "fmus" / "ThreeMassOscillator.fmu"
STEP = ROOT / "specs" / "paper" / "table1-modal.toml"


def cli(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cosim.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=600)


def spec_file(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def without_energy(methods=("energy", "modal")) -> str:
    """The small oscillator spec with no energy output: M is unknown, so the energy and
    observability costs cannot be had, while modal (from the output's modes) and direct can."""
    return small_spec(OSCILLATOR.as_posix(), methods=methods).replace('energy = "E"\n', "")


def test_without_an_energy_output_both_give_the_costs_the_plant_can_give(tmp_path):
    """The spec names the energy method but no energy output. The command line always judged
    the costs the plant can give (modal and direct) and dropped the others; the API checked the
    spec's own methods against the plant and refused, and without that refusal it would have
    failed on the energy cost. Now both evaluate, with the same numbers."""
    spec = spec_file(tmp_path, without_energy())
    [api] = cosim.evaluate(spec, [STEP], samples=3, costs=True, cycle_time=0.01, workers=1)
    printed = cli("evaluate", spec, STEP, "--samples", "3", "--costs", "--cycle-time", "0.01",
                  "--json", "--workers", "1")
    assert printed.returncode == 0, printed.stderr
    [entry] = json.loads(printed.stdout)["shapers"]
    rows = entry["samples"]
    assert api.label == entry["file"] == str(STEP)
    assert api.samples == [row["parameters"] for row in rows]
    assert [row["parameters"]["k"] for row in rows] == [0.7, 1.0, 1.3]
    assert api.performance.tolist() == [row["performance"] for row in rows]
    assert api.residual.tolist() == [row["residual"] for row in rows]
    assert api.settling_time.tolist() == [row["settling_time"] for row in rows]
    assert set(api.costs) == {"modal", "direct"}
    assert all(set(row["costs"]) == {"modal", "direct"} for row in rows)
    for method, values in api.costs.items():
        assert values.tolist() == [row["costs"][method] for row in rows]
    assert api.costs["direct"].tolist() == api.residual.tolist()  # direct: the residual after T
    assert list(api.shaper.times) == entry["times"]  # the shaper rounded to 0.01 s cycles
    assert entry["cycle_time"] == 0.01
    assert api.performance.max() == entry["performance_max"]
    assert api.residual.mean() == entry["residual_mean"]


def refusals():
    spec = small_spec(OSCILLATOR.as_posix())
    return [
        # (spec text, API keywords, command-line options, what the command line says)
        (spec, {"samples": 1}, ["--samples", "1"], "--samples must be at least 2"),
        (spec, {"samples": 2_000_000_000}, ["--samples", "2000000000"],
         "--samples 2000000000: 2,000,000,000 samples exceed [execution] max_samples"),
        (spec, {"cycle_time": 0.0}, ["--cycle-time", "0"],
         "--cycle-time must be a positive number of seconds, not 0.0"),
        (spec, {"cycle_time": 1e-6}, ["--cycle-time", "1e-6"],
         "--cycle-time 1e-06 s: the shaper's 12 s are 12000000 cycles"),
        (spec.replace('energy = "E"', 'energy = "EE"'), {}, [],
         "plant.energy (line 6): ThreeMassOscillator.fmu has no output 'EE'; did you mean 'E'?"),
        # the memory of the samples asked for, not of the spec's design
        (spec.replace("[execution]", "[execution]\nmax_memory = 1"), {"samples": 20_000},
         ["--samples", "20000"], "[execution] max_memory: 20,000 samples x 1 shapers"),
    ]


@pytest.mark.parametrize("text, keywords, options, said", refusals())
def test_both_refuse_the_same_inputs_with_the_same_message(tmp_path, text, keywords, options,
                                                           said):
    spec = spec_file(tmp_path, text)
    printed = cli("evaluate", spec, STEP, "--workers", "1", *options)
    assert printed.returncode == 2, printed.stderr
    [line] = printed.stderr.strip().splitlines()
    assert line.startswith("cosim: error: ") and said in line, line
    message = line.removeprefix("cosim: error: ")
    with pytest.raises(BadInput) as raised:
        cosim.evaluate(spec, [STEP], workers=1, **keywords)
    assert str(raised.value) == message.replace("--samples", "samples")
