"""Where the work runs, behind one interface: ``run_tasks(calls, on_done)`` over worker processes
of this machine (default) or an existing Dask distributed cluster. Both are concurrent.futures
Executors as well.

FMUs are native code from other tools, so the local pool expects them to fail: a worker that
crashes is replaced and its tasks are run once more; if they crash again, they are run one at a
time in a single fresh worker, whose status file then names the sample that kills the FMU. A
run that does not return within the time limit is ended by the worker's own watchdog, which
first writes what it was running. The directing process never runs FMU code, so it neither
dies nor hangs with an FMU.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import multiprocessing.context
import multiprocessing.spawn
import os
import shutil
import threading
import time
from collections.abc import Callable
from concurrent.futures import Executor, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

from cosim.errors import BadInput, SimulationFailed
from cosim.runtime.lifetime import owned_folder, remove_orphaned

STATUS_PREFIX = "cosim-workers-"
DASK_POLL = 1.0  # seconds between looks at a Dask run's reports while its tasks run
DASK_REPORT_TIMEOUT = 10.0  # seconds a Dask worker waits for its report to be delivered
WORKER_NAME = "cosim-worker"


class _WorkerProcess(multiprocessing.context.SpawnProcess):
    """A spawned worker that does not run the caller's ``__main__`` again.

    Spawn's rule is that a child first re-imports the parent's main script, so a script that
    starts a design at top level (a notebook exported to a file, with no ``if __name__ ==
    "__main__":`` guard) would start the design again in every worker. cosim's workers run only
    cosim's own functions, so they need nothing from ``__main__``: their preparation data
    leaves it out (see ``_preparation_data``)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.name = f"{WORKER_NAME}-{self.name}"


class _WorkerContext(multiprocessing.context.SpawnContext):
    Process = _WorkerProcess


_stdlib_preparation_data = multiprocessing.spawn.get_preparation_data


def _preparation_data(name):
    """The standard spawn preparation data, without the main module for cosim's workers only
    (every other process anyone spawns keeps the standard behaviour)."""
    data = _stdlib_preparation_data(name)
    if str(name).startswith(WORKER_NAME):
        data.pop("init_main_from_path", None)
        data.pop("init_main_from_name", None)
    return data


multiprocessing.spawn.get_preparation_data = _preparation_data


class WorkerPool(Executor):
    """``workers`` spawned processes (not forked: a worker must not inherit this process's threads
    or loaded libraries), each reporting what it runs in a status file of its own."""

    def __init__(self, workers: int):
        self.workers = max(1, int(workers))
        remove_orphaned(STATUS_PREFIX)  # the folders of pools whose process was killed
        self._status = owned_folder(STATUS_PREFIX)
        self._pool = self._new_pool(self.workers)

    def _new_pool(self, workers: int) -> ProcessPoolExecutor:
        from cosim.runtime.status import initialize_worker

        # the workers die with this process (cosim.runtime.lifetime); the kernel's parent-death signal
        # follows the thread that starts them, so it is asked for only from the main thread
        main = threading.current_thread() is threading.main_thread()
        return ProcessPoolExecutor(workers, mp_context=_WorkerContext(),
                                   initializer=initialize_worker,
                                   initargs=(str(self._status), os.getpid(), main))

    def submit(self, fn, /, *args, **kwargs):
        return self._pool.submit(fn, *args, **kwargs)

    def run_tasks(self, calls: list[tuple[Callable, tuple]],
                  on_done: Callable[[int, object], None] | None = None) -> list:
        """Run every ``(function, args)`` and return their results in order; ``on_done(i, r)``
        as each finishes. Crashes are retried once, then diagnosed (see the module's doc)."""
        results: dict[int, object] = {}
        pending = self._attempt(calls, range(len(calls)), results, on_done)
        if pending:
            self._fail_if_hung()
            self._replace(self.workers)
            pending = self._attempt(calls, pending, results, on_done)
        if pending:
            self._fail_if_hung()
            self._diagnose(calls, pending, results, on_done)
        return [results[i] for i in range(len(calls))]

    def _attempt(self, calls, indices, results, on_done) -> list[int]:
        """Run ``indices``; return those lost to a broken pool."""
        futures = {self._pool.submit(calls[i][0], *calls[i][1]): i for i in indices}
        try:
            return _collect(concurrent.futures.as_completed(futures), futures.__getitem__,
                            BrokenProcessPool, results, on_done)
        except BaseException:
            for future in futures:
                future.cancel()
            raise

    def _diagnose(self, calls, indices, results, on_done) -> None:
        """The tasks that crashed twice, one at a time in one fresh worker: the first crash
        names its run from the worker's status file."""
        _each_alone(indices, lambda i: self._alone(calls[i]), results, on_done)
        self._replace(self.workers)

    def _alone(self, call):
        """``call``'s result, run alone in one fresh worker; SimulationFailed naming the run
        from the worker's status file where it crashes the worker."""
        self._replace(1)
        future = self._pool.submit(call[0], *call[1])
        try:
            return future.result()
        except BrokenProcessPool:
            self._fail_if_hung()
            statuses = _statuses(self._status)
            if not statuses:
                raise SimulationFailed(_NEVER_STARTED) from None
            running = [s for s in statuses if s.get("state") == "running"]
            what = running[0]["what"] if running else "in a run it did not report"
            raise SimulationFailed(
                f"the FMU crashed its worker process {what} (twice; the worker was "
                "replaced and the run retried, and it crashed again)"
            ) from None

    def _fail_if_hung(self) -> None:
        for status in _statuses(self._status):
            _fail_if_hung(status)

    def _replace(self, workers: int) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
        for path in self._status.glob("worker-*"):
            path.unlink(missing_ok=True)
        self._pool = self._new_pool(workers)

    def terminate(self) -> None:
        """End the workers now, mid-task (after an interruption or a failure elsewhere)."""
        processes = getattr(self._pool, "_processes", None) or {}
        for process in list(processes.values()):
            process.terminate()

    def shutdown(self, wait=True, *, cancel_futures=False):
        self._pool.shutdown(wait=wait, cancel_futures=cancel_futures)
        shutil.rmtree(self._status, ignore_errors=True)


# A worker that dies before its initializer ran never reached any FMU code: its start failed.
_NEVER_STARTED = (
    "cosim's worker processes exit while starting, before running any FMU code; the usual "
    "cause is Python's spawn rule (each new process imports the main script again): if your "
    "script starts worker processes of its own at import, put its top-level code under "
    "`if __name__ == \"__main__\":`"
)


def _statuses(folder: Path) -> list[dict]:
    from cosim.runtime.status import read_status

    return [s for s in (read_status(p) for p in sorted(folder.glob("worker-*"))) if s]


def _fail_if_hung(status: dict | None, worker: str = "worker") -> None:
    """SimulationFailed naming the run, where a worker's watchdog recorded it as hung."""
    if status and status.get("state") == "hung":
        raise SimulationFailed(
            f"the FMU did not return within the time limit of {status['limit']:g} s "
            f"{status['what']}; its {worker} was stopped (raise [execution] time_limit if "
            "runs this long are expected)"
        )


class DaskExecutor(Executor):
    """A Dask distributed cluster as an Executor; closing it disconnects, the cluster stays.

    Dask reschedules the tasks of a worker that dies and gives up after a few deaths. The
    workers' status files are out of reach on other machines, so each task's worker reports
    to a Dask Variable instead: its watchdog's record of a hung run (seen while the tasks run,
    which then stop), and, for a task whose workers kept dying, what each of its runs is about
    to run while the task runs once more alone: its last record names the run that kills the
    worker, as the local pool's status files do."""

    def __init__(self, address: str, timeout: float = 10.0):
        try:
            from distributed import Client
        except ImportError:
            raise BadInput("--scheduler needs Dask: pip install 'dask[distributed]'") from None
        try:
            self.client = Client(address, timeout=timeout)
        except (OSError, TimeoutError, ValueError) as error:
            raise BadInput(f"cannot reach the Dask scheduler at {address}: {error}") from None
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))

    def submit(self, fn, /, *args, **kwargs):
        return self._submit(fn, args, kwargs)

    def _submit(self, fn, args, kwargs=None, channel: str | None = None, every_run=False):
        # pure=False: a task is never skipped because Dask believes it knows the answer
        return self.client.submit(_on_dask_worker, fn, args, kwargs or {}, channel, every_run,
                                  pure=False)

    def run_tasks(self, calls, on_done=None) -> list:
        """As ``WorkerPool.run_tasks``: results in order, a crash or a hang named by its run."""
        import uuid

        from distributed import Variable
        from distributed.scheduler import KilledWorker

        channel = f"cosim-status-{uuid.uuid4().hex}"
        status = Variable(channel, client=self.client)
        status.set({"state": "idle"})
        futures = [self._submit(fn, args, channel=channel) for fn, args in calls]
        index = {future.key: i for i, future in enumerate(futures)}
        results = {}
        try:
            lost = _collect(_dask_completed(futures, status), lambda f: index[f.key],
                            KilledWorker, results, on_done)
            _each_alone(lost, lambda i: self._diagnose(calls[i], status), results, on_done)
        except BaseException:
            self.client.cancel(futures)
            raise
        finally:
            with contextlib.suppress(Exception):  # a lost connection has dropped it already
                status.delete()
        return [results[i] for i in range(len(calls))]

    def _diagnose(self, call, status):
        """A task whose workers kept dying, once more alone, reporting each run as it starts."""
        from distributed.scheduler import KilledWorker

        status.set({"state": "idle"})
        future = self._submit(call[0], call[1], channel=status.name, every_run=True)
        try:
            return future.result()
        except KilledWorker:
            record = status.get()
            _fail_if_hung(record, "Dask worker")
            what = record.get("what") if record.get("state") == "running" else None
            raise SimulationFailed(
                f"the FMU crashed its Dask worker {what or 'in a run it did not report'} (Dask "
                "ran the task on other workers, then cosim once more alone, and every worker "
                "that ran it died)"
            ) from None

    def shutdown(self, wait=True, *, cancel_futures=False):
        self.client.close()


def _collect(finished, index, lost_to: type[BaseException], results: dict,
             on_done) -> list[int]:
    """Each of the ``finished`` futures' results (as they finish) into ``results[index(f)]``,
    ``on_done(i, result)`` as each is taken; the indices, in order, of the futures lost to
    ``lost_to`` (their worker died)."""
    lost = []
    for future in finished:
        i = index(future)
        try:
            results[i] = future.result()
        except lost_to:
            lost.append(i)
            continue
        if on_done:
            on_done(i, results[i])
    return sorted(lost)


def _each_alone(indices, run_alone, results: dict, on_done) -> None:
    """The tasks ``indices`` one at a time, ``run_alone(i)`` each, into ``results`` (the first
    that fails raises, naming its run)."""
    for i in indices:
        results[i] = run_alone(i)
        if on_done:
            on_done(i, results[i])


def _dask_completed(futures, status):
    """The Dask ``futures`` as they finish, with a look every DASK_POLL seconds at the run
    reports ``status`` for a hung run (SimulationFailed naming it)."""
    from distributed import wait

    pending = set(futures)
    looked = time.monotonic()
    while pending:
        try:
            done, pending = wait(pending, timeout=DASK_POLL, return_when="FIRST_COMPLETED")
        except TimeoutError:
            done = ()
        yield from done
        if time.monotonic() - looked >= DASK_POLL:
            _fail_if_hung(status.get(), "Dask worker")
            looked = time.monotonic()


def _on_dask_worker(fn, args, kwargs, channel=None, every_run=False):
    """A task as a Dask worker runs it: numerical libraries on one thread first, as in the
    local pool's workers (cosim.runtime.threads), whatever the worker was started with; the worker's
    records sent to the Variable ``channel`` (see DaskExecutor)."""
    from cosim.runtime.status import report_remotely
    from cosim.runtime.threads import pin_to_one_thread

    pin_to_one_thread()
    sink = None
    if channel is not None:
        from distributed import Variable, get_client

        # made here, in the task's thread: the watchdog's thread has no worker client of its own
        variable = Variable(channel, client=get_client())

        def sink(record):
            variable.set(record, timeout=DASK_REPORT_TIMEOUT)

    report_remotely(sink, every_run)
    try:
        return fn(*args, **kwargs)
    finally:
        report_remotely(None)


def make_executor(workers: int, scheduler: str | None = None) -> tuple[Executor, int]:
    """The executor and how many tasks it can run at once."""
    if scheduler:
        executor = DaskExecutor(scheduler)
        return executor, executor.workers
    pool = WorkerPool(workers)
    return pool, pool.workers
