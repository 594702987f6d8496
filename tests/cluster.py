"""A Dask cluster started the ordinary way, as separate processes on loopback: ``dask scheduler``
on an ephemeral port, then ``dask worker ADDRESS --nworkers N --nthreads 1`` (which gives its
workers one BLAS thread, unlike this process). Everything started is stopped on exit."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

DASK = Path(sys.executable).with_name("dask")
STARTUP = 120.0  # seconds a loaded machine may take to bring the cluster up
# a task is given up after its second worker dies (Dask's default: the fourth), so that the
# tests of crashing FMUs restart fewer workers
SCHEDULER_ENVIRONMENT = {"DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "1"}


def _start(arguments: list[str], log: Path, env: dict | None = None) -> subprocess.Popen:
    # a session of its own, so that stopping it stops the nanny's worker processes too
    with open(log, "wb") as stderr:  # the child keeps its own copy of the descriptor
        return subprocess.Popen([str(DASK), *arguments], stdout=subprocess.DEVNULL,
                                stderr=stderr, start_new_session=True,
                                env={**os.environ, **(env or {})})


def _stop(process: subprocess.Popen) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGTERM)
    try:
        process.wait(timeout=20)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
        process.wait()


@contextlib.contextmanager
def dask_cluster(folder: Path, workers: int = 2):
    """Yield the scheduler's address once ``workers`` worker processes have joined."""
    from distributed import Client

    folder = Path(folder)
    info = folder / "scheduler.json"
    started = []
    try:
        started.append(_start(["scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(info)],
                              folder / "scheduler.log", SCHEDULER_ENVIRONMENT))
        deadline = time.monotonic() + STARTUP
        while not info.is_file():
            if started[0].poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("dask scheduler did not start: "
                                   + (folder / "scheduler.log").read_text()[-2000:])
            time.sleep(0.1)
        address = json.loads(info.read_text())["address"]
        started.append(_start(["worker", address, "--nworkers", str(workers), "--nthreads", "1",
                               "--host", "127.0.0.1", "--no-dashboard",
                               "--local-directory", str(folder / "workers")],
                              folder / "workers.log"))
        with Client(address, timeout=STARTUP) as client:
            client.wait_for_workers(workers, timeout=STARTUP)
        yield address
    finally:
        for process in reversed(started):
            _stop(process)
