"""Workers that die with their parent, and temporary folders of a killed run removed by the next
run (cosim.runtime.lifetime): SIGKILL of ``cosim design`` leaves no process and, after the next run,
no folder behind."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import OSCILLATOR, SPECS, cosim_process
from faulty import faulty_fmu
from small_spec import small_spec

from cosim.runtime.lifetime import owned_folder, remove_orphaned

# the processes are looked up in /proc
pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").is_file(), reason="needs /proc")

PATIENCE = 60.0  # seconds a loaded machine may take to start workers, or to end them


def children(pid: int) -> dict[int, str]:
    """The processes whose parent is ``pid``, with their command lines."""
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
            found[int(entry.name)] = cmdline
    return found


def running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"  # a zombie has ended; whoever adopted it has yet to reap it


def wait_until(condition, what: str) -> None:
    deadline = time.monotonic() + PATIENCE
    while not condition():
        assert time.monotonic() < deadline, what
        time.sleep(0.05)


def test_sigkill_of_a_design_leaves_no_process_and_the_next_run_cleans_up(tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = {**os.environ, "TMPDIR": str(tmp)}
    # workers that would never end by themselves: one hangs in the FMU at k = 1.4 (for up to
    # the time limit of 10 minutes), the other waits for work
    hang = tmp_path / "hang.toml"
    hang.write_text(small_spec(faulty_fmu("FaultyHang", tmp_path), low=0.8, high=1.4,
                               methods=("direct",), time_limit=600, settle_window=6.0))
    design = subprocess.Popen([sys.executable, "-m", "cosim.cli", "design", str(hang), "--out",
                               str(tmp_path / "out")], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    try:
        def started():
            kinds = children(design.pid).values()
            return sum("multiprocessing.spawn" in c for c in kinds) >= 2

        wait_until(started, "the design's two workers did not start")
        time.sleep(1.0)  # the samples under way
        spawned = children(design.pid)
    finally:
        design.kill()  # SIGKILL: the design cannot clean up after itself
        design.wait()
    assert design.returncode == -signal.SIGKILL
    wait_until(lambda: not any(running(p) for p in spawned),
               f"left running after SIGKILL: {[c for p, c in spawned.items() if running(p)]}")
    left = [p.name for p in tmp.iterdir() if p.name.startswith("cosim-workers-")]
    assert left and all(name.startswith(f"cosim-workers-{design.pid}-") for name in left)
    assert not list(tmp.glob("cosim-fmu-*"))  # the FMU is unpacked in the shared cache only

    # the next run removes the killed run's folders, not those of a live process
    live = owned_folder("cosim-workers-", tmp)
    spec = tmp_path / "small.toml"
    spec.write_text(small_spec(OSCILLATOR))
    shaper = SPECS / "paper" / "table1-modal.toml"
    result = cosim_process("evaluate", spec, shaper, "--workers", "1", env=env, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    left = {p.name for p in tmp.iterdir() if p.name.startswith("cosim-")}
    assert left == {live.name, *(p.name for p in tmp.glob("cosim-fmus-*"))}


def test_a_worker_whose_parent_dies_ends_at_once(tmp_path):
    """A process tied to its parent (Linux's parent-death signal, and a thread watching the
    parent's pid) ends when the parent is killed."""
    code = (
        "import os, subprocess, sys, time\n"
        "child = subprocess.Popen([sys.executable, '-c', 'import os, sys, time\\n"
        "from cosim.runtime.lifetime import tie_to_parent\\n"
        "tie_to_parent(int(sys.argv[1]))\\n"
        "print(os.getpid(), flush=True)\\n"
        "time.sleep(600)', str(os.getpid())], stdout=subprocess.PIPE, text=True)\n"
        "print(child.stdout.readline().strip(), flush=True)\n"
        "time.sleep(600)\n"
    )
    with subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                          text=True) as parent:
        worker = int(parent.stdout.readline())
        assert running(worker)
        parent.kill()
    wait_until(lambda: not running(worker), "the worker outlived its parent")


def test_only_folders_of_dead_owners_are_removed(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / f"cosim-workers-{dead.pid}-x1"
    stale.mkdir()
    (stale / "worker-1").write_text("{}")
    mine = owned_folder("cosim-workers-", tmp_path)
    parents = tmp_path / f"cosim-workers-{os.getppid()}-x2"
    parents.mkdir()
    unnamed = tmp_path / "cosim-workers-abc"
    unnamed.mkdir()
    assert remove_orphaned("cosim-workers-", tmp_path) == [stale]
    assert mine.is_dir() and parents.is_dir() and unnamed.is_dir()
