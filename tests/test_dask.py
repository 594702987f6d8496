"""Designs and evaluations on a real Dask distributed cluster (``dask scheduler`` and ``dask
worker`` processes on loopback) give exactly what local worker processes give."""

import json
import os
import re

import pytest
from cluster import dask_cluster
from conftest import OSCILLATOR, SPECS
from conftest import cosim_process as cosim
from faulty import faulty_fmu
from small_spec import small_spec

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A Dask cluster of its own processes (tests/cluster.py): the slow tier's, like every test
    that runs on it (a scheduler and two workers to start, and designs through them)."""
    with dask_cluster(tmp_path_factory.mktemp("dask")) as address:
        yield address


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_design_on_dask_equals_local(tmp_path, cluster):
    # two starts a method of eight iterations: enough tasks (starts, seeded start, exchange
    # rounds, validation) to go through every kind of task the cluster runs, and a result that
    # differs between the executors shows from the first iteration on
    spec = tmp_path / "small.toml"
    spec.write_text(small_spec(OSCILLATOR, starts=2, iterations=8))
    local = cosim("design", spec, "--out", tmp_path / "local")
    assert local.returncode == 0, local.stderr[-2000:]
    remote = cosim("design", spec, "--out", tmp_path / "dask", "--scheduler", cluster)
    assert remote.returncode == 0, remote.stderr[-2000:]
    for method in ("modal", "direct"):
        assert ((tmp_path / "local" / f"shaper-{method}.toml").read_text()
                == (tmp_path / "dask" / f"shaper-{method}.toml").read_text())
    local_results = json.loads((tmp_path / "local" / "results.json").read_text())
    remote_results = json.loads((tmp_path / "dask" / "results.json").read_text())
    assert local_results["shapers"] == remote_results["shapers"]


@pytest.mark.slow
def test_evaluate_on_dask_equals_local(cluster):
    shapers = [SPECS / "paper" / f"table3-{m}.toml" for m in ("energy", "modal")]
    local = cosim("evaluate", SPECS / "crane.toml", *shapers, "--costs", "--json")
    remote = cosim("evaluate", SPECS / "crane.toml", *shapers, "--costs", "--json",
                   "--scheduler", cluster)
    assert local.returncode == 0 and remote.returncode == 0, remote.stderr
    assert json.loads(local.stdout) == json.loads(remote.stdout)


def test_an_unreachable_scheduler_is_bad_input(tmp_path):
    result = cosim("evaluate", SPECS / "oscillator.toml", SPECS / "paper" / "table1-modal.toml",
                   "--scheduler", "tcp://127.0.0.1:1")
    assert result.returncode == 2
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:1" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


@pytest.mark.slow
@pytest.mark.parametrize("name, message", [
    ("FaultyCrash", r"the FMU crashed its Dask worker while identifying its modes at k = 1.4 "
                    r"\(Dask ran the task on other "
                    r"workers, then cosim once more alone, and every worker that ran it died\)"),
    ("FaultyHang", r"the FMU did not return within the time limit of 2 s while identifying its modes "
                   r"at k = 1.4; its Dask "
                   r"worker was stopped \(raise \[execution\] time_limit"),
])
def test_a_crash_or_hang_on_dask_is_diagnosed_naming_the_sample(tmp_path, cluster, name, message):
    """As on the local pool (tests/test_reliability.py): the FMUs misbehave for k > 1.2."""
    spec = tmp_path / f"{name}.toml"
    spec.write_text(small_spec(faulty_fmu(name, tmp_path), low=0.8, high=1.4, methods=("direct",),
                               starts=2, iterations=10, spacing=0.0, time_limit=2,
                               settle_window=6.0))
    result = cosim("design", spec, "--out", tmp_path / "out", "--scheduler", cluster)
    assert result.returncode == 1, result.stderr[-2000:]
    lines = [line for line in result.stderr.strip().splitlines() if line.startswith("cosim:")]
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert re.search(message, lines[0]), lines[0]
    assert not (tmp_path / "out" / "results.json").exists()


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_a_scheduler_lost_mid_design_is_one_line_and_the_checkpoint_stays(tmp_path):
    """A cluster of its own, whose scheduler is killed once the first start is saved."""
    import signal
    import subprocess
    import sys
    import time

    spec = tmp_path / "small.toml"
    spec.write_text(small_spec(OSCILLATOR, starts=6, iterations=40))
    out = tmp_path / "out"
    folder = tmp_path / "dask"
    folder.mkdir()
    with dask_cluster(folder, workers=1) as address:
        design = subprocess.Popen([sys.executable, "-m", "cosim.cli", "design", str(spec),
                                   "--out", str(out), "--scheduler", address],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            deadline = time.monotonic() + 600
            while not (out / "checkpoint.json").exists():
                assert design.poll() is None and time.monotonic() < deadline
                time.sleep(0.2)
            for scheduler in _processes_naming(f"{folder}/scheduler.json"):
                os.kill(scheduler, signal.SIGKILL)
            _, stderr = design.communicate(timeout=120)
        finally:
            if design.poll() is None:
                design.kill()
                design.wait()
    assert design.returncode == 1, stderr[-3000:]
    # off a terminal each finished phase is one plain line ("small: designing: 1/19 ..."); a
    # bar on a terminal holds "|"
    progress = re.compile(r"^\S+: [a-z ]+: \d+/\d+ ")
    lines = [line for line in stderr.splitlines() if line.strip()
             and "|" not in line and not progress.match(line)]
    assert lines == [f"cosim: error: lost the Dask scheduler at {address} (it stopped, or the "
                     "connection to it broke); start it again and run the command once more: "
                     "a design continues from its checkpoint with --resume"], stderr[-3000:]
    assert "Traceback" not in stderr and "distributed" not in stderr
    assert json.loads((out / "checkpoint.json").read_text())["starts"]


def _processes_naming(text: str) -> list[int]:
    """The pids of the processes whose command line holds ``text``."""
    from pathlib import Path

    found = []
    for entry in Path("/proc").iterdir():
        try:
            if entry.name.isdigit() and text in (entry / "cmdline").read_bytes().decode(
                    errors="replace").replace("\0", " "):
                found.append(int(entry.name))
        except OSError:
            continue
    assert found, f"no process names {text}"
    return found
