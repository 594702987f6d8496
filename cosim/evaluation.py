"""Many runs of one plant: every candidate shaper at every uncertainty sample, each ending in the
final states and outputs, spread over worker processes.

Each worker opens the FMU once and reuses its instance from run to run (cosim.plant). Work goes
out in as many batches as there are workers, so that scheduling costs little next to the runs.
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from cosim.shaper import Shaper


@dataclass(frozen=True)
class RunSetup:
    """What a worker needs to run the plant: the FMU and everything fixed across runs."""

    fmu: str
    interface: str | None = None
    tolerance: float | None = None
    parameters: dict[str, float] = field(default_factory=dict)
    initial: float = 0.0
    final: float = 1.0


@dataclass(frozen=True)
class Job:
    """One run: the sample's parameters and the shaper, read at ``stop_time``."""

    parameters: dict[str, float]
    amplitudes: tuple[float, ...]
    times: tuple[float, ...]
    stop_time: float


# the worker process's plant, opened once by the pool's initializer
_worker_plant = None


def _open_plant(setup: RunSetup):
    from cosim.plant import Plant

    plant = Plant(setup.fmu, interface=setup.interface, tolerance=setup.tolerance)
    plant.set_parameters(setup.parameters)
    return plant


def _initialize_worker(setup: RunSetup) -> None:
    global _worker_plant
    _worker_plant = _open_plant(setup)
    _worker_plant.setup = setup


def _run_jobs(plant, setup: RunSetup, jobs: list[Job]) -> np.ndarray:
    names = plant.states + [v.name for v in plant.outputs]
    values = np.empty((len(jobs), len(names)))
    for row, job in enumerate(jobs):
        plant.set_parameters(job.parameters)
        shaper = Shaper(job.amplitudes, job.times)
        result = plant.run(shaper, stop_time=job.stop_time, initial=setup.initial,
                           final=setup.final)
        values[row, : len(plant.states)] = [result.states[n] for n in plant.states]
        values[row, len(plant.states):] = [result.outputs[v.name] for v in plant.outputs]
    return values


def _run_in_worker(jobs: list[Job]) -> np.ndarray:
    return _run_jobs(_worker_plant, _worker_plant.setup, jobs)


class Evaluator:
    """Runs shapers over samples. ``workers`` processes (1: in this process, no pool)."""

    def __init__(self, setup: RunSetup, workers: int = 2):
        self.setup = setup
        self.workers = max(1, int(workers))
        self._local = _open_plant(setup)
        self.states = list(self._local.states)
        self.outputs = [v.name for v in self._local.outputs]
        self.names = self.states + self.outputs
        self.runs = 0
        self._pool: Executor | None = None

    def index(self, name: str) -> int:
        return self.names.index(name)

    def _executor(self) -> Executor:
        if self._pool is None:
            # spawn: a worker must not inherit the parent's loaded FMU binaries or threads
            context = multiprocessing.get_context("spawn")
            self._pool = ProcessPoolExecutor(self.workers, mp_context=context,
                                             initializer=_initialize_worker,
                                             initargs=(self.setup,))
        return self._pool

    def final_values(self, shapers: list[Shaper], samples: list[dict[str, float]],
                     stop_times: list[float] | None = None) -> np.ndarray:
        """``values[c, j, q]``: quantity ``names[q]`` at the end of shaper c's run at sample j;
        shaper c's run ends at ``stop_times[c]`` (default: its final time)."""
        if stop_times is None:
            stop_times = [s.final_time for s in shapers]
        jobs = [
            Job(sample, shaper.amplitudes, shaper.times, stop)
            for shaper, stop in zip(shapers, stop_times)
            for sample in samples
        ]
        self.runs += len(jobs)
        if self.workers == 1 or len(jobs) < 2:
            flat = _run_jobs(self._local, self.setup, jobs)
        else:
            chunks = [c for c in np.array_split(np.arange(len(jobs)), self.workers) if len(c)]
            futures = [self._executor().submit(_run_in_worker, [jobs[i] for i in chunk])
                       for chunk in chunks]
            flat = np.concatenate([f.result() for f in futures])
        return flat.reshape(len(shapers), len(samples), len(self.names))

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        self._local.close()

    def __enter__(self) -> Evaluator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def default_workers() -> int:
    """Two workers, or one on a single-core machine."""
    return 2 if (os.cpu_count() or 1) >= 2 else 1
