"""Start-up: the command line's directing process imports the heavy libraries (python-control,
matplotlib, Dask, scipy.optimize) only where a command uses them, so that ``cosim --help`` and
``cosim info`` start at once (bench/startup.py times them). Measured here by the modules a real
subprocess has loaded when the command ends, not by timing."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import OSCILLATOR, ROOT, SPECS

HEAVY = ("control", "matplotlib", "dask", "distributed", "scipy.optimize")

# Runs the command line in this interpreter and prints, as JSON on the last line of stderr,
# which of the named modules it had loaded when the command returned.
PROBE = """
import json, sys
names = json.loads(sys.argv[1])
from cosim.cli import main
try:
    main(sys.argv[2:])
except SystemExit:
    pass
sys.stderr.write("\\n" + json.dumps([n for n in names if n in sys.modules]) + "\\n")
"""


def loaded_after(*args: str, watch=HEAVY) -> list[str]:
    result = subprocess.run([sys.executable, "-c", PROBE, json.dumps(list(watch)), *args],
                            capture_output=True, text=True, cwd=ROOT, timeout=300)
    return json.loads(result.stderr.strip().splitlines()[-1])


def test_help_loads_no_numerical_library():
    assert loaded_after("--help", watch=(*HEAVY, "scipy", "numpy", "fmpy")) == []


@pytest.mark.parametrize("command", ["design", "evaluate", "linearize", "table"])
def test_a_commands_help_loads_no_heavy_library(command):
    assert loaded_after(command, "--help") == []


def test_info_loads_no_heavy_library():
    assert loaded_after("info", str(OSCILLATOR), watch=(*HEAVY, "scipy.linalg")) == []


def test_evaluate_directs_without_heavy_libraries():
    # the workers run the plant; the directing process reads, checks and gathers
    assert loaded_after("evaluate", str(SPECS / "oscillator.toml"),
                        str(SPECS / "paper/table1-modal.toml"), "--samples", "2",
                        "--workers", "1", "--no-residual") == []
