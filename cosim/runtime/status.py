"""What a worker reports while it works, the clock of its time limit and the bound on its memory.

Each worker writes what it is running (the sample and the activity: "while linearizing at
k = 1.4") into a small memory-mapped file that outlives a crash, so the directing process can
name the sample when a worker dies or hangs; a watchdog thread ends a worker whose run passes
the time limit, and one whose memory passes its bound (``[execution] max_worker_memory``). On
Dask the same records travel through a ``distributed.Variable``.

A worker is warm before its first task: the numerical libraries cosim's tasks import (numpy,
scipy, python-control, fmpy) are imported when it starts, so a run's time limit counts the
FMU's time, never cosim's imports.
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
WATCH_PERIOD = 0.05  # seconds between the watchdog's looks at the clock and the memory
RECYCLE_FRACTION = 0.75  # of the memory bound: past it a worker is replaced after its task
# what a worker imports before its first task (a few seconds on a loaded machine)
WARM_MODULES = ("numpy", "numpy.linalg", "scipy.linalg", "scipy.optimize", "scipy.signal",
                "scipy.integrate", "scipy.interpolate", "control", "fmpy", "fmpy.fmi2",
                "fmpy.fmi3")
# what a worker that only runs the plant imports (an evaluation without costs: runs to T, the
# settle models and windows after it): not the optimizers, python-control or scipy.signal,
# seconds of a worker's start that none of its tasks would use
RUN_MODULES = ("numpy", "numpy.linalg", "scipy.linalg", "fmpy", "fmpy.fmi2", "fmpy.fmi3")

STATUS_SIZE = 4096


class WorkerStatus:
    """What this worker is running, in a small memory-mapped file that outlives a crash, and a
    watchdog thread that ends the process when one run takes longer than the time limit."""

    def __init__(self, folder: str | None, memory: int | None = None):
        """``memory``: the bound in bytes on this process's resident memory (None: none)."""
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
        self.memory = memory
        if memory is not None:
            self._start_watchdog()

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
        self._start_watchdog()

    def _start_watchdog(self) -> None:
        if self._watchdog is None:
            self._watchdog = threading.Thread(target=self._watch, name="cosim-watchdog",
                                              daemon=True)
            self._watchdog.start()

    def restart_clock(self) -> None:
        """Another run of the same ``what``: the time limit counts from now."""
        self.since = time.monotonic()

    def idle(self) -> None:
        self.what = None
        self._write({"state": "idle"})

    def _watch(self) -> None:
        while True:
            time.sleep(WATCH_PERIOD)
            what = self.what
            if what is not None and time.monotonic() - self.since > self.limit:
                self._end({"state": "hung", "what": what, "limit": self.limit}, 70)
            if self.memory is not None:
                used = resident_memory()
                if used is not None and used > self.memory:
                    self._end({"state": "memory", "what": what, "limit": self.memory >> 20,
                               "used": used >> 20}, 71)

    def _end(self, record: dict, status: int) -> None:
        self._write(record)
        if self.map is not None:
            self.map.flush()
        os._exit(status)  # the FMU holds the task's thread; only ending the process frees it

    def past_recycle_mark(self) -> bool:
        """Whether this worker's memory has passed RECYCLE_FRACTION of its bound (it is then
        replaced between tasks, before it reaches the bound)."""
        if self.memory is None:
            return False
        used = resident_memory()
        return used is not None and used > RECYCLE_FRACTION * self.memory


WORKER_STATUS = WorkerStatus(None)


def initialize_worker(status_folder: str, parent: int, signal_on_death: bool = True,
                      memory: int | None = None, warm: tuple[str, ...] | None = None) -> None:
    """A local pool's worker initializer: die with the process ``parent``
    (cosim.runtime.lifetime); leave SIGINT to the directing process, which ends the workers
    itself; the FMU's output into a tail of its own (cosim.runtime.output); numerical
    libraries on one thread (cosim.runtime.threads) and ``warm`` imported (default
    WARM_MODULES); report into ``status_folder``, ended past ``memory`` bytes."""
    global WORKER_STATUS
    from cosim.runtime.lifetime import tie_to_parent
    from cosim.runtime.output import capture_output
    from cosim.runtime.threads import pin_to_one_thread

    tie_to_parent(parent, signal_on_death)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    capture_output(Path(status_folder) / f"output-{os.getpid()}")
    pin_to_one_thread()  # the same numbers whatever the machine's BLAS threading
    warm_up(warm)
    WORKER_STATUS = WorkerStatus(status_folder, memory)
    WORKER_STATUS.idle()


_warm: set[str] = set()  # the modules warm_up has imported in this process


def warm_up(modules: tuple[str, ...] | None = None) -> None:
    """Import ``modules`` (default WARM_MODULES; those installed) once, before any clock of a
    time limit runs."""
    import importlib
    import warnings

    todo = [name for name in (WARM_MODULES if modules is None else modules)
            if name not in _warm]
    if not todo:
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name in todo:
            try:
                importlib.import_module(name)
            except ImportError:
                pass
            _warm.add(name)


def resident_memory() -> int | None:
    """This process's resident memory in bytes (Linux's /proc), or None where unknown."""
    try:
        with open("/proc/self/statm", "rb") as stream:
            pages = int(stream.read().split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return pages * _PAGE


try:
    _PAGE = os.sysconf("SC_PAGE_SIZE")
except (ValueError, OSError, AttributeError):
    _PAGE = 4096


def machine_memory() -> int | None:
    """The memory this process may use in bytes: the machine's, or its control group's limit
    where that is lower (a container); None where unknown."""
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        total = None
    for path in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            text = Path(path).read_text().strip()
        except OSError:
            continue
        if text.isdigit() and (total is None or int(text) < total):
            total = int(text)
    return total


MEMORY_SHARE = 0.8  # of the machine's memory, shared by the workers, by default
MIN_WORKER_MEMORY = 64  # MiB: below it no worker can even import its libraries


def default_worker_memory(workers: int) -> int:
    """The default ``[execution] max_worker_memory`` in MiB: MEMORY_SHARE of the machine's
    memory shared by ``workers`` (4096 MiB where the machine's memory is unknown)."""
    total = machine_memory()
    if total is None:
        return 4096
    return max(MIN_WORKER_MEMORY, int(MEMORY_SHARE * total / max(1, workers)) >> 20)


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

