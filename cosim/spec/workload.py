"""How much a design asks for, estimated from the spec before any work starts, against limits a
user can raise in ``[execution]``: the points of each sample set, the optimizer's work, the
memory of the directing process; and how many worker processes are of use.

A spec that asks for more than its limits is refused at once, naming the key that sets the
size and the limit to raise, rather than discovered hours later or as memory running out.
"""

from __future__ import annotations

import math
import os

# Defaults of the [execution] limits: about a thousand times what the paper's designs need
# (9 design and 33 validation samples, 6 starts, 3 methods, 6 impulses: work 972).
MAX_SAMPLES = 100_000  # points in one sample set (design, validation, evaluate --samples)
MAX_WORK = 10_000_000  # design samples x starts x methods x impulses, over all designs
MAX_MEMORY = 4096  # MiB the directing process may hold for sample sets and their results

# Each sample holds every shaper's final values and, where the methods need modes, its model:
# the state matrix, its eigenvectors, M and K (four n x n arrays of float64).
MODEL_ARRAYS = 4
FLOAT_BYTES = 8


def grid_points(count: int, dimensions: int) -> int:
    """Points of a grid of ``count`` values per uncertain parameter."""
    return count**dimensions


def points(sampling: str, count: int, dimensions: int) -> int:
    """Points of a sample set of ``count``: count**d on a grid, count otherwise."""
    return grid_points(count, dimensions) if sampling == "grid" else count


def validation_count(sampling: str, samples: int, factor: int) -> int:
    """The validation set's ``count``: a grid ``factor`` times finer (its spacing divided by
    the factor), or ``factor`` times more quasi-random points."""
    return factor * (samples - 1) + 1 if sampling == "grid" else factor * samples


def design_work(design_points: int, starts: int, methods: int, impulses: int) -> int:
    """The optimizer's work: each start of each method judges candidates of ``impulses``
    amplitudes and times at every design sample (a gradient perturbs each of them)."""
    return design_points * starts * methods * impulses


def memory_bytes(sample_points: int, shapers: int, quantities: int, states: int,
                 modes: bool) -> int:
    """What the directing process holds for one sample set: every shaper's final values of
    ``quantities`` outputs and states at each point, and each point's model where modes are
    needed."""
    per_point = shapers * quantities + (MODEL_ARRAYS * states * states if modes else 0)
    return sample_points * per_point * FLOAT_BYTES


def mebibytes(count: int) -> str:
    return f"{count / 2**20:,.0f} MiB"


def largest(value: int) -> str:
    """A count as a message shows it: exact while short, in powers of ten beyond."""
    return f"{value:,}" if value < 10**12 else f"about 1e{int(math.log10(value))}"


def useful_workers(requested: int, tasks: int) -> int:
    """Worker processes worth starting: no more than the largest batch of tasks a phase sends
    at once, nor than the CPUs this process may use (the FMUs' runs are CPU-bound, and each
    idle worker still holds its own interpreter and FMU)."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    return max(1, min(requested, tasks, max(cpus, 2)))
