"""Rough edges a new user meets on the command line: declared ranges as people write them, a
reader that goes away (``| head``), help in a user's words."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest
from conftest import CRANE, ROOT, cosim

from cosim.cli.group import BROKEN_PIPE, main
from cosim.fmi.plant import Variable


@pytest.mark.parametrize("low, high, text", [
    (0.0, None, "k = 1 [N/m] >= 0"),
    (None, 5.0, "k = 1 [N/m] <= 5"),
    (0.5, 2.0, "k = 1 [N/m] in [0.5, 2]"),
    (None, None, "k = 1 [N/m]"),
])
def test_a_declared_range_reads_as_written(low, high, text):
    variable = Variable("k", 1, "Real", "parameter", "fixed", 1.0, low, high, "N/m")
    assert str(variable) == text


def test_info_shows_ranges_without_a_maximum_as_a_lower_bound():
    result = cosim("info", CRANE)
    assert result.returncode == 0, result.stderr
    assert "m = 8 [kg] >= 0" in result.stdout
    assert "inf" not in result.stdout


def test_a_closed_pipe_ends_the_command_quietly():
    """``cosim linearize FMU | head -0``: the reader is gone before the first line is written
    (linearizing takes a while), so the first write meets a closed pipe."""
    process = subprocess.Popen([sys.executable, "-m", "cosim.cli", "linearize", str(CRANE)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    process.stdout.close()
    stderr = process.stderr.read().decode()
    assert process.wait(timeout=120) == BROKEN_PIPE == 141
    assert stderr == ""  # no "internal error: BrokenPipeError", no "Exception ignored"


def _commands():
    return sorted(main.commands)


@pytest.mark.parametrize("command", [None, *_commands()])
def test_help_speaks_a_users_words(command):
    result = cosim(*([command] if command else []), "--help")
    assert result.returncode == 0, result.stderr
    text = result.stdout.lower()
    assert "contract" not in text and "../shared" not in text
    assert "usage: " in text


def test_the_readme_quotes_the_design_times_bench_measured():
    """The Quick start's times are bench/design.py's latest figures on two cores, rounded."""
    results = (ROOT / "bench" / "RESULTS.md").read_text(encoding="utf-8")
    latest = results[results.index("## Latest figures"):results.index("## Machine")]
    wall = {name: float(seconds) for name, seconds in
            re.findall(r"^\| (oscillator|crane) \(\d methods\) \| \*\*([\d.]+) s", latest, re.M)}
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    quick = readme[readme.index("## Quick start"):readme.index("## Commands")]
    assert f"crane: {wall['crane']:.0f} s\non two idle cores" in quick
    assert f"(the oscillator: {wall['oscillator']:.0f} s;" in quick
    assert "`bench/design.py`" in quick and "about a\nminute" not in quick
