"""Many runs of one plant: every candidate shaper at every uncertainty sample, each ending in the
final states and outputs, spread over worker processes or a Dask cluster.

The FMU's native code runs only in workers, never in the process that directs the work. Each
worker opens the FMU once and keeps it (one instance reused from run to run through the FMI
reset, cosim.plant), so nothing per sample is extracted or parsed twice. The FMU travels to the
workers as bytes with its SHA-256, so they need no shared file system; a worker keeps one copy
per hash. Work goes out in few, large tasks so that scheduling costs little next to the runs.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import threading
from concurrent.futures import Executor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.shaper import Shaper


@dataclass(frozen=True)
class RunSetup:
    """What a worker needs to run the plant: the FMU (its bytes and their hash) and everything
    fixed across runs."""

    fmu_name: str
    fmu_hash: str
    fmu_data: bytes = field(repr=False)
    interface: str | None = None
    tolerance: float | None = None
    parameters: dict[str, float] = field(default_factory=dict)
    initial: float = 0.0
    final: float = 1.0

    @classmethod
    def from_file(cls, path, **options) -> RunSetup:
        data = Path(path).read_bytes()
        return cls(Path(path).name, hashlib.sha256(data).hexdigest(), data, **options)

    @property
    def key(self) -> tuple:
        return (self.fmu_hash, self.interface, self.tolerance,
                tuple(sorted(self.parameters.items())), self.initial, self.final)


@dataclass(frozen=True)
class Job:
    """One run: the sample's parameters and the shaper, read at ``stop_time``."""

    parameters: dict[str, float]
    amplitudes: tuple[float, ...]
    times: tuple[float, ...]
    stop_time: float


class Runner:
    """Runs the plant in this process: the worker's side of the evaluation."""

    def __init__(self, setup: RunSetup, fmu_path: str | Path):
        from cosim.plant import Plant

        self.setup = setup
        self.plant = Plant(fmu_path, interface=setup.interface, tolerance=setup.tolerance)
        self.plant.set_parameters(setup.parameters)
        self.states = list(self.plant.states)
        self.outputs = [v.name for v in self.plant.outputs]
        self.names = self.states + self.outputs
        self.runs = 0

    def run(self, jobs: list[Job]) -> np.ndarray:
        """``values[job, quantity]``: the states and outputs at the end of each job's run."""
        plant, setup = self.plant, self.setup
        values = np.empty((len(jobs), len(self.names)))
        for row, job in enumerate(jobs):
            plant.set_parameters(job.parameters)
            result = plant.run(Shaper(job.amplitudes, job.times), stop_time=job.stop_time,
                               initial=setup.initial, final=setup.final)
            values[row, : len(self.states)] = [result.states[n] for n in self.states]
            values[row, len(self.states):] = [result.outputs[n] for n in self.outputs]
        self.runs += len(jobs)
        return values

    def family_values(self, base: Shaper, variants: list[Shaper], samples: list[dict[str, float]],
                      stop_time: float) -> np.ndarray:
        """``values[c, j, q]`` for shaper c of [base, *variants] at sample j, the variants
        restarted from the base run's saved states (cosim.plant.Plant.run_family)."""
        plant, setup = self.plant, self.setup
        values = np.empty((1 + len(variants), len(samples), len(self.names)))
        for j, sample in enumerate(samples):
            plant.set_parameters(sample)
            results = plant.run_family(base, variants, stop_time, setup.initial, setup.final)
            for c, result in enumerate(results):
                values[c, j, : len(self.states)] = [result.states[n] for n in self.states]
                values[c, j, len(self.states):] = [result.outputs[n] for n in self.outputs]
        self.runs += values.shape[0] * len(samples)
        return values

    def final_values(self, shapers: list[Shaper], samples: list[dict[str, float]],
                     stop_times: list[float]) -> np.ndarray:
        """``values[c, j, q]`` for shaper c at sample j, as ``Evaluator.final_values``."""
        jobs = _jobs(shapers, samples, stop_times)
        return self.run(jobs).reshape(len(shapers), len(samples), len(self.names))

    def close(self) -> None:
        self.plant.close()


def _jobs(shapers, samples, stop_times) -> list[Job]:
    return [Job(sample, shaper.amplitudes, shaper.times, stop)
            for shaper, stop in zip(shapers, stop_times) for sample in samples]


# -- the worker's side: one runner per setup, kept for the life of the process ----------------

_RUNNERS: dict[tuple, Runner] = {}


def _fmu_cache() -> Path:
    folder = Path(tempfile.gettempdir()) / f"cosim-fmus-{os.getuid() if hasattr(os, 'getuid') else 0}"
    folder.mkdir(mode=0o700, exist_ok=True)
    return folder


def worker_runner(setup: RunSetup) -> Runner:
    """This process's runner for ``setup``, made on first use from the FMU's bytes (written
    once per hash into a private cache folder)."""
    # one runner per thread: a Dask worker may run several tasks at once, an FMU instance not
    key = (setup.key, threading.get_ident())
    runner = _RUNNERS.get(key)
    if runner is None:
        path = _fmu_cache() / f"{setup.fmu_hash}.fmu"
        if not path.is_file():
            temporary = path.with_suffix(f".{os.getpid()}.tmp")
            temporary.write_bytes(setup.fmu_data)
            os.replace(temporary, path)
        runner = Runner(setup, path)
        _RUNNERS[key] = runner
    return runner


def run_jobs_task(setup: RunSetup, jobs: list[Job]) -> np.ndarray:
    """A task for an executor: run ``jobs`` in this worker."""
    return worker_runner(setup).run(jobs)


def names_task(setup: RunSetup) -> list[str]:
    return worker_runner(setup).names


def trajectory_task(setup: RunSetup, shaper: Shaper, parameters: dict[str, float],
                    stop_time: float, points: int = 601) -> np.ndarray:
    """A task for an executor: one run recording its trajectory."""
    plant = worker_runner(setup).plant
    plant.set_parameters({**setup.parameters, **parameters})
    return plant.run(shaper, stop_time=stop_time, initial=setup.initial, final=setup.final,
                     trajectory=points).trajectory


# -- the directing side ----------------------------------------------------------------------


class Evaluator:
    """Runs shapers over samples on an executor (a concurrent.futures Executor whose tasks run
    in other processes: cosim.executors), in ``chunks`` tasks per call."""

    def __init__(self, setup: RunSetup, executor: Executor, chunks: int = 2):
        self.setup = setup
        self.executor = executor
        self.chunks = max(1, int(chunks))
        self.names = executor.submit(names_task, setup).result()
        self.runs = 0

    def index(self, name: str) -> int:
        return self.names.index(name)

    def final_values(self, shapers: list[Shaper], samples: list[dict[str, float]],
                     stop_times: list[float] | None = None) -> np.ndarray:
        """``values[c, j, q]``: quantity ``names[q]`` at the end of shaper c's run at sample j;
        shaper c's run ends at ``stop_times[c]`` (default: its final time)."""
        if stop_times is None:
            stop_times = [s.final_time for s in shapers]
        jobs = _jobs(shapers, samples, stop_times)
        self.runs += len(jobs)
        chunks = [c for c in np.array_split(np.arange(len(jobs)), self.chunks) if len(c)]
        futures = [self.executor.submit(run_jobs_task, self.setup, [jobs[i] for i in chunk])
                   for chunk in chunks]
        flat = np.concatenate([f.result() for f in futures])
        return flat.reshape(len(shapers), len(samples), len(self.names))
