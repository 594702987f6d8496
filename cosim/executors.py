"""Where the work runs, behind one interface: a concurrent.futures Executor whose tasks run in
other processes. Local worker processes by default; an existing Dask distributed cluster when
one machine is not enough."""

from __future__ import annotations

import multiprocessing
from concurrent.futures import Executor, ProcessPoolExecutor

from cosim.errors import BadInput


def local_executor(workers: int) -> Executor:
    """``workers`` fresh processes. Spawned, not forked: a worker must not inherit this process's
    threads or loaded libraries, and an FMU that crashes takes down only its worker."""
    return ProcessPoolExecutor(max(1, int(workers)), mp_context=multiprocessing.get_context("spawn"))


class DaskExecutor(Executor):
    """A Dask distributed cluster as an Executor; closing it disconnects, the cluster stays."""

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
        # pure=False: a task with the same arguments may run again (random starts are seeded,
        # but a run should never be skipped because Dask thinks it knows the answer)
        return self.client.submit(fn, *args, pure=False, **kwargs)

    def shutdown(self, wait=True, *, cancel_futures=False):
        self.client.close()


def make_executor(workers: int, scheduler: str | None = None) -> tuple[Executor, int]:
    """The executor and how many tasks it can run at once."""
    if scheduler:
        executor = DaskExecutor(scheduler)
        return executor, executor.workers
    return local_executor(workers), max(1, int(workers))
