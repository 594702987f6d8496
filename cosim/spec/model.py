"""The design spec as a value: the plant and its names, the uncertain parameters, the manoeuvre,
the filter, the design methods and the execution limits, after every check of the reader.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from cosim.common.expression import Expression, parse_expression
from cosim.control.controller import Controller
from cosim.spec import workload

METHODS = ("energy", "modal", "observability", "direct")
MASS_METHODS = ("energy", "observability")  # they need M: an energy output (Eqs. 17, 31)
MODAL_METHODS = ("energy", "modal", "observability")  # they need each sample's modes
MODE_ROUTES = ("identified", "linearized")
SAMPLINGS = ("grid", "lhs", "sobol")
DISTRIBUTIONS = ("uniform", "normal")


@dataclass(frozen=True)
class UncertainParameter:
    """A parameter known only to lie in [low, high]; ``distribution`` weights the samples' costs
    by their probability (the remark after Eq. 18), "uniform" weights them all alike."""

    name: str
    low: float
    high: float
    nominal: float
    distribution: str = "uniform"
    mean: float | None = None
    std: float | None = None


@dataclass(frozen=True)
class Spec:
    """A design spec as ``load_spec`` read and checked it: one field per key of its tables.

    Attributes
    ----------
    path, fmu : Path
        The spec file, and the FMU it names (resolved against the spec's folder).
    input, output, performance, energy : str
        The FMU's names (or expressions, for output and performance) the design uses.
    uncertain : tuple of UncertainParameter
        The uncertain parameters, each with its range and nominal value (Eq. 15's box).
    final_time, cycle_time : float
        The manoeuvre's final time T, and the controller's cycle time (None if not given).
    methods : tuple of str
        The design methods asked for, in order.
    """

    path: Path
    fmu: Path
    input: str
    output: str
    performance: str
    energy: str | None
    modes: str | None  # "identified" or "linearized"; None: by the FMU's interfaces
    interface: str | None
    tolerance: float | None
    parameters: dict[str, float]
    uncertain: tuple[UncertainParameter, ...]
    sampling: str
    samples: int
    sampling_seed: int
    validation_factor: int
    initial: float
    final: float
    final_time: float
    settle_window: float | None  # seconds past T; None: three periods of the slowest mode
    settle_band: float  # fraction of the move
    impulses: int
    amplitude_bounds: tuple[float, float]
    min_spacing: float
    methods: tuple[str, ...]
    baselines: tuple[Path, ...]
    starts: int
    seed: int
    optimizer_tolerance: float
    max_iterations: int
    workers: int
    time_limit: float
    skip_failed_samples: bool
    superposition: str
    controller: Controller | None = None
    max_samples: int = workload.MAX_SAMPLES
    max_work: int = workload.MAX_WORK
    max_memory: int = workload.MAX_MEMORY
    max_worker_memory: int | None = None  # MiB per worker; None: from the machine's memory
    extra: dict = field(default_factory=dict, repr=False, compare=False)
    cycle_time: float | None = None  # the machine controller's cycle [s], where it runs shapers

    @property
    def name(self) -> str:
        return self.path.stem

    @property
    def nominal(self) -> dict[str, float]:
        return {p.name: p.nominal for p in self.uncertain}

    @property
    def performance_expression(self) -> Expression:
        """``performance`` parsed: one variable or an expression over variables and ``r``."""
        return parse_expression(self.performance)

    @property
    def output_expression(self) -> Expression:
        """``output`` parsed: one variable or an expression over variables and ``r``."""
        return parse_expression(self.output)
