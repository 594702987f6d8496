"""``cosim evaluate ... --no-residual``: the runs end at T, F at T (and the costs) as with the
residual, which is not computed: null in the JSON, said so on the terminal."""

from __future__ import annotations

import json

from conftest import SPECS, cosim

SPEC = SPECS / "oscillator.toml"
SHAPER = SPECS / "paper/table1-modal.toml"


def evaluate_json(*options):
    result = cosim("evaluate", SPEC, SHAPER, "--samples", "3", "--workers", "1", "--json",
                   *options)
    assert result.returncode == 0, result.stderr
    [entry] = json.loads(result.stdout)["shapers"]
    return entry


def test_no_residual_reads_F_at_T_alone():
    full, short = evaluate_json(), evaluate_json("--no-residual")
    assert short["residual_max"] is None and short["residual_mean"] is None
    assert all(row["residual"] is None and row["settling_time"] is None
               for row in short["samples"])
    # the run to T is the same run: F at T to the last bits, at every sample
    assert [r["performance"] for r in short["samples"]] == [
        r["performance"] for r in full["samples"]]
    assert short["performance_max"] == full["performance_max"]
    # the paper's modal shaper rings after T (bench/RESULTS.md: 0.142 over the validation set)
    assert 0.05 < full["residual_max"] < 0.2


def test_no_residual_says_so_on_the_terminal():
    result = cosim("evaluate", SPEC, SHAPER, "--samples", "2", "--workers", "1", "--no-residual")
    assert result.returncode == 0, result.stderr
    line = next(t for t in result.stdout.splitlines() if "residual after T" in t)
    assert "not computed" in line and "--no-residual" in line
