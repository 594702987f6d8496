"""Where the work runs, behind one interface: ``run_tasks(calls, on_done)`` over worker processes
of this machine (default) or an existing Dask distributed cluster. Both are concurrent.futures
Executors as well.

FMUs are native code from other tools, so the local pool expects them to fail: a worker that
crashes is replaced and its task is run once more in a fresh worker; if that one crashes too,
its status file names the sample that kills the FMU. A run that does not return within the
time limit, or a worker whose memory passes its bound, is ended by the worker's own watchdog,
which first writes what it was running. Each worker leads a process group of its own, ended
as a group (SIGTERM, then SIGKILL after a short grace), so that neither an FMU that ignores
SIGTERM nor the helper processes an FMU forks outlive the command; and what the FMU prints
never reaches cosim's own output (cosim.runtime.output). The directing process never runs FMU
code, so it neither dies nor hangs with an FMU.
"""

from __future__ import annotations

import atexit
import collections
import concurrent.futures
import contextlib
import functools
import multiprocessing.context
import multiprocessing.spawn
import multiprocessing.util  # its exit handler first, so that cosim's runs before it
import os
import shutil
import signal
import threading
import time
import traceback
from collections.abc import Callable
from concurrent.futures import Executor
from pathlib import Path

from cosim.errors import BadInput, CosimError, SimulationFailed
from cosim.runtime.lifetime import owned_folder, remove_orphaned

STATUS_PREFIX = "cosim-workers-"
DASK_POLL = 1.0  # seconds between looks at a Dask run's reports while its tasks run
DASK_REPORT_TIMEOUT = 10.0  # seconds a Dask worker waits for its report to be delivered
DASK_CLOSE_TIMEOUT = 2.0  # seconds to disconnect from the scheduler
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
    or loaded libraries), each in a process group of its own, with its output kept apart
    (cosim.runtime.output), its memory bounded, and reporting what it runs in a status file of
    its own. Workers start when work needs them (or at ``start()``, so that they start while
    the caller prepares that work) and are kept for the next tasks."""

    def __init__(self, workers: int, max_memory: int | None = None, fmu: str | None = None,
                 warm: tuple[str, ...] | None = None):
        """``max_memory``: each worker's bound in MiB (default: cosim.runtime.status's
        default_worker_memory for ``workers``); ``fmu``: the FMU's name, for the messages;
        ``warm``: the modules each worker imports as it starts, before any task's time limit
        runs (default: cosim.runtime.status.WARM_MODULES, all a task may import)."""
        from cosim.runtime.status import default_worker_memory

        self.workers = max(1, int(workers))
        self.max_memory = int(max_memory or default_worker_memory(self.workers))
        self.fmu = fmu
        self.warm = None if warm is None else tuple(warm)
        remove_orphaned(STATUS_PREFIX)  # the folders of pools whose process was killed
        self._status = owned_folder(STATUS_PREFIX)
        self._context = _WorkerContext()
        self._condition = threading.Condition(threading.RLock())
        self._idle: list[_Worker] = []
        self._live: set[_Worker] = set()
        self._closed = False

    # -- the workers -----------------------------------------------------------------------

    def _spawn(self) -> _Worker:
        # the workers die with this process (cosim.runtime.lifetime); the kernel's parent-death
        # signal follows the thread that starts them, so it is asked for only from the main thread
        main = threading.current_thread() is threading.main_thread()
        worker = _Worker(self._context, self._status, main, self.max_memory << 20, self.warm)
        self._live.add(worker)
        return worker

    def start(self) -> WorkerPool:
        """Start every worker now, without waiting for them: each imports its libraries
        (cosim.runtime.status.warm_up) while the caller goes on preparing the work (reading
        the FMU, the samples). The first lease does it otherwise."""
        with self._condition:
            try:  # started under the lock, so that two callers never start too many
                while len(self._live) < self.workers:
                    self._idle.append(self._spawn())
            except BaseException:
                if not self._live:
                    raise
        return self

    def _lease(self, most: int) -> list[_Worker]:
        """Up to ``most`` workers for one caller (at least one), idle ones first; waits while
        other callers hold them all. The pool's first lease starts all its workers at once
        (``start``), so that they warm up side by side (cosim.runtime.status.warm_up)."""
        with self._condition:
            self.start()
            while True:
                if self._closed:
                    raise RuntimeError("the worker pool is shut down")
                taken = self._idle[:most]
                del self._idle[:most]
                if taken:
                    return taken
                self._condition.wait()

    def _give_back(self, workers) -> None:
        with self._condition:
            closed = self._closed
            if not closed:
                self._idle.extend(workers)
            self._condition.notify_all()
        if closed:
            self._end(workers)

    def _end(self, workers, grace: float | None = None) -> None:
        """End ``workers`` with their process groups (what their FMU started with them):
        SIGTERM, then SIGKILL for what is left after ``grace`` seconds (GRACE)."""
        workers = list(workers)
        _end_workers(workers, GRACE if grace is None else grace)
        with self._condition:
            for worker in workers:
                self._live.discard(worker)
                if worker in self._idle:
                    self._idle.remove(worker)
            self._condition.notify_all()

    def _renew(self, worker: _Worker) -> _Worker:
        self._end([worker])
        return self._spawn()

    # -- the work --------------------------------------------------------------------------

    def submit(self, fn, /, *args, **kwargs):
        """One call as a Future (its own thread leases a worker for it)."""
        future: concurrent.futures.Future = concurrent.futures.Future()
        call = functools.partial(fn, **kwargs) if kwargs else fn

        def run() -> None:
            if not future.set_running_or_notify_cancel():
                return
            try:
                [result] = self.run_tasks([(call, args)])
            except BaseException as error:
                future.set_exception(error)
            else:
                future.set_result(result)

        threading.Thread(target=run, name="cosim-submit", daemon=True).start()
        return future

    def run_tasks(self, calls: list[tuple[Callable, tuple]],
                  on_done: Callable[[int, object], None] | None = None) -> list:
        """Run every ``(function, args)`` and return their results in order; ``on_done(i, r)``
        as each finishes. A task whose worker dies is run once more in a fresh worker; if that
        one dies too, SimulationFailed names the run from its status file. A run past the time
        limit or the memory bound fails at once. On any failure or interruption the tasks under
        way are abandoned and their workers ended."""
        if not calls:
            return []
        results: dict[int, object] = {}
        queue = collections.deque(range(len(calls)))
        crashed: set[int] = set()
        idle = self._lease(len(calls))
        busy: dict[_Worker, int] = {}
        try:
            while queue or busy:
                while queue and idle:
                    worker, i = idle.pop(), queue.popleft()
                    busy[worker] = i
                    worker.send(calls[i])
                for worker, outcome in _finished(busy):
                    i = busy.pop(worker)
                    if outcome is None:  # the worker died under the task
                        self._end([worker], 0.0)
                        self._fail_for(worker, i in crashed)
                        crashed.add(i)
                        queue.appendleft(i)
                        idle.append(self._spawn())
                        continue
                    kind, value, trace, recycle = outcome
                    idle.append(self._renew(worker) if recycle else worker)
                    if kind == "failed":
                        if trace:  # where it failed in the worker, for COSIM_DEBUG=1
                            value.__cause__ = WorkerTraceback(trace)
                        raise value
                    results[i] = value
                    if on_done:
                        on_done(i, value)
        except BaseException:
            stale = list(busy)
            busy.clear()
            self._end(stale)
            raise
        finally:
            self._give_back(idle)
        return [results[i] for i in range(len(calls))]

    def _fail_for(self, worker: _Worker, again: bool) -> None:
        """After ``worker`` died under a task: SimulationFailed naming the run where its
        watchdog ended it (the time limit, the memory bound) or where it died a second time."""
        from cosim.runtime.output import read_tail

        status = _status_of(self._status, worker.pid)
        said = read_tail(self._status / f"output-{worker.pid}")
        said = f"; the FMU's last output: {said}" if said else ""
        _fail_if_hung(status, said=said)
        if status and status.get("state") == "memory":
            what = status.get("what") or "between runs"
            fmu = self.fmu or "the FMU"
            raise SimulationFailed(
                f"{fmu} used {status['used']:,} MiB in its worker process {what}, more than "
                f"[execution] max_worker_memory = {status['limit']:,} MiB; the worker was "
                "stopped (raise max_worker_memory if the FMU needs this much, or look for a "
                f"leak in the FMU){said}")
        if not again:
            return
        if status is None:
            raise SimulationFailed(_NEVER_STARTED)
        what = status["what"] if status.get("state") == "running" else "in a run it did not report"
        raise SimulationFailed(
            f"the FMU crashed its worker process {what} (twice; the worker was replaced and "
            f"the run retried, and it crashed again){said}")

    def terminate(self) -> None:
        """End the workers now, mid-task (after an interruption or a failure elsewhere)."""
        with self._condition:
            workers = list(self._live)
        self._end(workers)

    def shutdown(self, wait=True, *, cancel_futures=False):
        with self._condition:
            self._closed = True
            idle, self._idle = self._idle, []
            self._condition.notify_all()
        for worker in idle:
            worker.send(None)  # done: a worker at rest leaves by itself
        self._end(idle)
        shutil.rmtree(self._status, ignore_errors=True)


GRACE = 0.5  # seconds a worker is given to end on SIGTERM before SIGKILL
POLL = 0.5  # seconds between looks at whether a busy worker still lives


class _Worker:
    """One worker process, the leader of its own process group, and the pipe it takes its
    tasks from and gives their outcomes on."""

    def __init__(self, context, status: Path, main: bool, memory: int,
                 warm: tuple[str, ...] | None = None):
        here, there = context.Pipe()
        self.process = context.Process(target=_serve, args=(there, str(status), os.getpid(),
                                                            main, memory, warm), daemon=True)
        self.process.start()
        there.close()
        self.connection = here
        self.pid = self.process.pid
        _LIVE.add(self)

    def send(self, message) -> None:
        try:
            self.connection.send(message)
        except (OSError, EOFError):  # it has died; its death is seen where it is awaited
            pass

    def signal(self, signum: int) -> None:
        """``signum`` to the worker's process group (the FMU's helpers too) and to itself."""
        with contextlib.suppress(OSError):
            os.killpg(self.pid, signum)
        with contextlib.suppress(OSError):
            os.kill(self.pid, signum)

    def exited(self) -> bool:
        """Whether the process has ended (without reaping it, so that its group id stays its
        own until it is killed)."""
        if hasattr(os, "waitid"):
            try:
                return os.waitid(os.P_PID, self.pid,
                                 os.WEXITED | os.WNOHANG | os.WNOWAIT) is not None
            except ChildProcessError:
                return True
            except OSError:
                pass
        return self.process.exitcode is not None

    def close(self) -> None:
        self.process.join(timeout=5.0)
        with contextlib.suppress(OSError):
            self.connection.close()
        with contextlib.suppress(ValueError):
            self.process.close()
        _LIVE.discard(self)


_LIVE: set[_Worker] = set()  # every local worker of this process


def _end_workers(workers: list[_Worker], grace: float) -> None:
    if not workers:
        return
    if grace > 0:
        for worker in workers:
            if not worker.exited():
                worker.signal(signal.SIGTERM)
        deadline = time.monotonic() + grace
        while time.monotonic() < deadline and not all(w.exited() for w in workers):
            time.sleep(0.02)
    for worker in workers:  # what is left, and whatever the FMU started in the group
        worker.signal(signal.SIGKILL)
    for worker in workers:
        worker.close()


def end_all_workers() -> None:
    """SIGKILL every local worker of this process with its process group, at once (at exit,
    and for a caller that must end now)."""
    _end_workers(list(_LIVE), 0.0)


atexit.register(end_all_workers)  # before multiprocessing's own exit handler, which would wait


def _finished(busy: dict[_Worker, int]) -> list[tuple[_Worker, tuple | None]]:
    """The busy workers that have an outcome, waiting up to POLL seconds for one: (worker,
    (kind, value, traceback, recycle)) for a task's outcome, (worker, None) for a worker that died."""
    from multiprocessing.connection import wait

    owners = {}
    for worker in busy:
        owners[worker.connection] = worker
        owners[worker.process.sentinel] = worker
    ready = {owners[r] for r in wait(list(owners), timeout=POLL)}
    # a helper process the FMU forked holds the worker's pipes open: look at the process too
    ready |= {w for w in busy if w not in ready and w.exited()}
    found = []
    for worker in ready:
        try:
            if worker.connection.poll():
                found.append((worker, worker.connection.recv()))
                continue
        except (EOFError, OSError):
            found.append((worker, None))
            continue
        except Exception as error:  # an outcome that cannot be unpickled here
            found.append((worker, ("failed", error, None, True)))
            continue
        if worker.exited():
            found.append((worker, None))
    return found


def _serve(connection, status: str, parent: int, main: bool, memory: int,
           warm: tuple[str, ...] | None = None) -> None:
    """A worker's life: its own process group, then tasks from ``connection`` until told to
    stop (None) or its memory passes the recycling mark (cosim.runtime.status)."""
    with contextlib.suppress(OSError):
        os.setpgid(0, 0)
    from cosim.runtime import output
    from cosim.runtime import status as worker

    worker.initialize_worker(status, parent, main, memory, warm)
    while True:
        try:
            message = connection.recv()
        except (EOFError, OSError):
            return
        except Exception as error:  # a task that cannot be unpickled here
            connection.send(("failed", error, None, False))
            continue
        if message is None:
            return
        fn, args = message
        try:
            outcome = ("done", fn(*args), None)
        except BaseException as error:
            said = output.CAPTURED.lines() if output.CAPTURED else ""
            trace = "".join(traceback.format_exception(error))
            outcome = ("failed", _with_output(error, said), trace)
        recycle = worker.WORKER_STATUS.past_recycle_mark()
        try:
            connection.send((*outcome, recycle))
        except Exception as error:  # an outcome that cannot be pickled
            connection.send(("failed", RuntimeError(f"{type(error).__name__}: {error}"), None,
                             recycle))
        del outcome
        if recycle:
            return


class WorkerTraceback(Exception):
    """The traceback of an exception raised in a worker, shown as its cause."""

    def __init__(self, trace: str):
        super().__init__(trace)
        self.trace = trace

    def __str__(self) -> str:
        return f"\n\"\"\"\n{self.trace}\"\"\""


def _with_output(error: BaseException, said: str) -> BaseException:
    """A SimulationFailed with the FMU's last output appended to its message."""
    if said and isinstance(error, SimulationFailed) and error.args and isinstance(error.args[0], str):
        error.args = (f"{error.args[0]}; the FMU's last output: {said}", *error.args[1:])
    return error


def _status_of(folder: Path, pid: int) -> dict | None:
    from cosim.runtime.status import read_status

    path = folder / f"worker-{pid}"
    return read_status(path) if path.exists() else None


# A worker that dies before its initializer ran never reached any FMU code: its start failed.
_NEVER_STARTED = (
    "cosim's worker processes exit while starting, before running any FMU code; the usual "
    "cause is Python's spawn rule (each new process imports the main script again): if your "
    "script starts worker processes of its own at import, put its top-level code under "
    "`if __name__ == \"__main__\":`"
)


def _fail_if_hung(status: dict | None, worker: str = "worker", said: str = "") -> None:
    """SimulationFailed naming the run, where a worker's watchdog recorded it as hung."""
    if status and status.get("state") == "hung":
        raise SimulationFailed(
            f"the FMU did not return within the time limit of {status['limit']:g} s "
            f"{status['what']}; its {worker} was stopped (raise [execution] time_limit if "
            f"runs this long are expected){said}"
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
        quiet_dask_logging()
        self.address = address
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
        status, futures, results = None, [], {}
        try:
            # the scheduler may be gone before the first task: its status variable is the
            # first thing to fail then
            status = Variable(channel, client=self.client)
            status.set({"state": "idle"})
            futures = [self._submit(fn, args, channel=channel) for fn, args in calls]
            index = {future.key: i for i, future in enumerate(futures)}
            lost = _collect(_dask_completed(futures, status), lambda f: index[f.key],
                            KilledWorker, results, on_done)
            _each_alone(lost, lambda i: self._diagnose(calls[i], status), results, on_done)
        except BaseException as error:
            lost_scheduler = self._lost(error)
            with contextlib.suppress(Exception):
                self.client.cancel(futures)
            if lost_scheduler:
                raise SimulationFailed(
                    f"lost the Dask scheduler at {self.address} (it stopped, or the connection "
                    "to it broke); start it again and run the command once more: a design "
                    "continues from its checkpoint with --resume") from None
            raise
        finally:
            with contextlib.suppress(Exception):  # a lost connection has dropped it already
                if status is not None:
                    status.delete()
        return [results[i] for i in range(len(calls))]

    def _lost(self, error: BaseException) -> bool:
        """Whether ``error`` comes of a lost scheduler (the connection closed, the futures
        cancelled under us), not of the task."""
        if isinstance(error, (KeyboardInterrupt, CosimError)):
            return False
        import asyncio

        from distributed.client import FutureCancelledError, FuturesCancelledError

        if isinstance(error, (FutureCancelledError, FuturesCancelledError,
                              concurrent.futures.CancelledError, asyncio.CancelledError)):
            return True
        if self.client.status != "running":
            return True
        if isinstance(error, (OSError, TimeoutError)) or type(error).__name__ == "CommClosedError":
            return not _scheduler_answers(self.client)
        return False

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
        with contextlib.suppress(Exception):  # a lost scheduler: nothing to disconnect from
            self.client.close(timeout=DASK_CLOSE_TIMEOUT)


def _scheduler_answers(client) -> bool:
    try:
        client.scheduler_info()
    except Exception:
        return False
    return True


def quiet_dask_logging() -> None:
    """Hold distributed's own logging to critical messages (its tracebacks about a lost
    scheduler or worker would bury cosim's one line), unless COSIM_DEBUG is set."""
    import logging

    if os.environ.get("COSIM_DEBUG"):
        return
    families = ("distributed", "tornado", "asyncio")
    names = [n for n in list(logging.root.manager.loggerDict)
             if n in families or n.startswith(tuple(f"{f}." for f in families))]
    for name in {*families, *names}:  # each: distributed sets some of its own levels
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)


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
            _fail_if_hung(status.get(timeout=DASK_REPORT_TIMEOUT), "Dask worker")
            looked = time.monotonic()


def _on_dask_worker(fn, args, kwargs, channel=None, every_run=False):
    """A task as a Dask worker runs it: numerical libraries on one thread first, as in the
    local pool's workers (cosim.runtime.threads), whatever the worker was started with; the worker's
    records sent to the Variable ``channel`` (see DaskExecutor)."""
    from cosim.runtime.status import report_remotely, warm_up
    from cosim.runtime.threads import pin_to_one_thread

    pin_to_one_thread()
    warm_up()  # once per process: its imports before any time limit's clock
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


def make_executor(workers: int, scheduler: str | None = None, max_memory: int | None = None,
                  fmu: str | None = None, warm: tuple[str, ...] | None = None,
                  start: bool = False) -> tuple[Executor, int]:
    """The executor and how many tasks it can run at once. ``max_memory``: each local
    worker's bound in MiB (``[execution] max_worker_memory``; default from the machine's
    memory); ``fmu``: the FMU's name, for the messages; ``warm``: what each local worker
    imports as it starts (WorkerPool); ``start``: local workers started now (WorkerPool.start),
    not at the first task."""
    if scheduler:
        executor = DaskExecutor(scheduler)
        return executor, executor.workers
    pool = WorkerPool(workers, max_memory, fmu, warm)
    if start:
        pool.start()
    return pool, pool.workers
