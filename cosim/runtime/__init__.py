"""The worker runtime: the local process pool and the Dask executor that run tasks,
what each worker reports while it works (the sample and the activity a failure message names, the
clock of its time limit, the bound on its memory), the FMU's output kept apart from cosim's,
workers that die with their parent, and numerical libraries held to one thread so that the
numbers do not depend on the machine.
"""

from cosim.common.lazy import lazy_exports

__all__ = [
    "DEFAULT_TIME_LIMIT",
    "DaskExecutor",
    "WORKER_STATUS",
    "WorkerPool",
    "WorkerStatus",
    "at_sample",
    "capture_output",
    "default_worker_memory",
    "describe_sample",
    "end_all_workers",
    "make_executor",
    "one_thread",
    "owned_folder",
    "pin_to_one_thread",
    "remove_orphaned",
    "reporting",
    "tie_to_parent",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "executors": ("DaskExecutor", "WorkerPool", "end_all_workers", "make_executor"),
        "status": (
            "DEFAULT_TIME_LIMIT",
            "WORKER_STATUS",
            "WorkerStatus",
            "at_sample",
            "default_worker_memory",
            "describe_sample",
            "reporting",
        ),
        "output": ("capture_output",),
        "lifetime": ("owned_folder", "remove_orphaned", "tie_to_parent"),
        "threads": ("one_thread", "pin_to_one_thread"),
    },
)
