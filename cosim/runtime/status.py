"""What a worker reports while it works, and the clock of its time limit.

Each worker writes what it is running (the sample and the activity: "while linearizing at
k = 1.4") into a small memory-mapped file that outlives a crash, so the directing process can
name the sample when a worker dies or hangs; a watchdog thread ends a worker whose run passes
the time limit. On Dask the same records travel through a ``distributed.Variable``.
"""

from __future__ import annotations

import contextlib
import json
import mmap
import os
import signal
import threading
import time
from pathlib import Path

DEFAULT_TIME_LIMIT = 60.0  # seconds one run may take before its worker is stopped

STATUS_SIZE = 4096


class WorkerStatus:
    """What this worker is running, in a small memory-mapped file that outlives a crash, and a
    watchdog thread that ends the process when one run takes longer than the time limit."""

    def __init__(self, folder: str | None):
        self.map = None
        if folder is not None:
            path = Path(folder) / f"worker-{os.getpid()}"
            with open(path, "wb") as stream:
                stream.write(b" " * STATUS_SIZE)
            self.file = open(path, "r+b")
            self.map = mmap.mmap(self.file.fileno(), STATUS_SIZE)
        self.what = None
        self.since = 0.0
        self.limit = DEFAULT_TIME_LIMIT
        self._watchdog = None
        self.sink = None  # where a Dask worker sends its records (report_remotely)
        self.sink_every_run = False

    def _write(self, record: dict) -> None:
        if self.map is not None:
            data = json.dumps(record).encode()[: STATUS_SIZE - 1]
            self.map[:] = data + b" " * (STATUS_SIZE - len(data))
        state = record["state"]
        if self.sink is not None and (state == "hung" or state == "running" and self.sink_every_run):
            try:
                self.sink(record)
            except Exception:  # the report is a diagnosis, never a reason to fail a run
                pass

    def running(self, what: str, limit: float) -> None:
        self.what, self.since, self.limit = what, time.monotonic(), limit
        self._write({"state": "running", "what": what})
        if self._watchdog is None:
            self._watchdog = threading.Thread(target=self._watch, daemon=True)
            self._watchdog.start()

    def restart_clock(self) -> None:
        """Another run of the same ``what``: the time limit counts from now."""
        self.since = time.monotonic()

    def idle(self) -> None:
        self.what = None
        self._write({"state": "idle"})

    def _watch(self) -> None:
        while True:
            time.sleep(0.05)
            what = self.what
            if what is not None and time.monotonic() - self.since > self.limit:
                self._write({"state": "hung", "what": what, "limit": self.limit})
                if self.map is not None:
                    self.map.flush()
                os._exit(70)  # the FMU holds this thread's call; only ending the process frees it


WORKER_STATUS = WorkerStatus(None)


def initialize_worker(status_folder: str, parent: int, signal_on_death: bool = True) -> None:
    """A local pool's worker initializer: report into ``status_folder``; die with the process
    ``parent`` (cosim.runtime.lifetime); numerical libraries on one thread (cosim.runtime.threads); leave
    SIGINT to the directing process, which ends the workers itself."""
    global WORKER_STATUS
    from cosim.runtime.lifetime import tie_to_parent
    from cosim.runtime.threads import pin_to_one_thread

    tie_to_parent(parent, signal_on_death)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    pin_to_one_thread()  # the same numbers whatever the machine's BLAS threading
    WORKER_STATUS = WorkerStatus(status_folder)
    WORKER_STATUS.idle()


def report_remotely(sink, every_run: bool = False) -> None:
    """Also send this worker's records to ``sink(record)``, for a worker whose status file the
    directing process cannot read (on a Dask cluster): the watchdog's record of a hung run, and
    with ``every_run`` what each run is about to run (to name the run that kills the process;
    each report waits for its delivery). ``sink`` None: stop."""
    WORKER_STATUS.sink, WORKER_STATUS.sink_every_run = sink, every_run


@contextlib.contextmanager
def reporting(what: str, limit: float):
    """Mark this worker as running ``what`` (under the watchdog's ``limit``) for the block."""
    WORKER_STATUS.running(what, limit)
    yield
    WORKER_STATUS.idle()


def read_status(path: Path) -> dict | None:
    try:
        return json.loads(Path(path).read_bytes().strip() or b"null")
    except (OSError, ValueError):
        return None


def describe_sample(parameters: dict[str, float]) -> str:
    return ", ".join(f"{k} = {v:g}" for k, v in parameters.items()) or "the default parameters"


def at_sample(parameters: dict[str, float], doing: str = "") -> str:
    """Where a worker is, as the failure messages name it after their verb ("crashed its
    worker process ..."): ``at k = 1.4``, or ``while identifying its modes at k = 1.4``."""
    where = f"at {describe_sample(parameters)}"
    return f"while {doing} {where}" if doing else where

