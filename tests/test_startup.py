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


# -- the workers: started first, importing what their tasks need ------------------------------

WORKER_HEAVY = (*HEAVY, "scipy.signal", "scipy.integrate")


def modules_loaded(names) -> list[str]:
    """A task for a worker: which of ``names`` its process has loaded."""
    return [n for n in names if n in sys.modules]


def test_evaluate_workers_import_only_what_running_the_plant_needs(monkeypatch):
    """`cosim evaluate` without --costs only runs the plant (to T and through each sample's
    settle window): its workers, asked when the evaluation is done, have loaded numpy and fmpy
    but none of the optimizers, python-control or scipy.signal (seconds of a worker's start
    that no task of theirs uses)."""
    from conftest import cosim

    from cosim.study import session as module

    seen = []
    real = module.make_executor

    def watched(*args, **kwargs):
        pool, capacity = real(*args, **kwargs)
        shutdown = pool.shutdown

        def asked_first(*a, **k):
            seen.extend(pool.run_tasks([(modules_loaded, (("numpy", "fmpy") + WORKER_HEAVY,))]))
            return shutdown(*a, **k)

        pool.shutdown = asked_first
        return pool, capacity

    monkeypatch.setattr(module, "make_executor", watched)
    result = cosim("evaluate", SPECS / "oscillator.toml", SPECS / "paper/table1-modal.toml",
                   "--samples", "2", "--workers", "1")
    assert result.returncode == 0, result.stderr
    assert seen == [["numpy", "fmpy"]]


def test_a_sessions_workers_start_before_it_opens_the_fmu(monkeypatch):
    """The session spawns its local workers before it opens the FMU and checks the spec, so
    that their start (their imports) and its preparation go on at once."""
    import multiprocessing

    from cosim.spec.reader import load_spec
    from cosim.study import session as module

    started = []
    real = module.open_plant

    def watched(*args, **kwargs):
        started.append(sum(p.name.startswith("cosim-worker")
                           for p in multiprocessing.active_children()))
        return real(*args, **kwargs)

    monkeypatch.setattr(module, "open_plant", watched)
    with module.Session(load_spec(SPECS / "oscillator.toml"), workers=1, need_modes=False):
        pass
    assert started == [1]
