"""Judging given shapers over a spec's uncertainty: the one pipeline behind ``cosim evaluate``
and ``cosim.evaluate``.

The samples (the spec's design samples, a count spread over the box, or explicit points) and the
shapers (rounded to whole cycles of a controller's cycle time where one is given) are checked
before any work; the session then checks the spec against its plant for what the evaluation
needs, and each shaper is run at every sample to the final time T and on over the sample's
settle window: the performance index F at T, the residual after T and, with costs, each design
method's cost that the plant can give (Eqs. 17, 28, 31 of Kumar & Singh 2010, and the direct
method's residual).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from cosim.errors import BadInput
from cosim.robust.costs import MODAL_METHODS
from cosim.robust.sampling import Samples, check_count, design_samples, validation_samples
from cosim.runtime.status import RUN_MODULES
from cosim.shapers.export import Rounded, round_to_cycles
from cosim.shapers.filter import Shaper
from cosim.spec import workload
from cosim.spec.model import Spec
from cosim.study.results import SampleSet, ShaperEvaluation
from cosim.study.session import Session

#: every cost an evaluation can add, in the order it reports them
COST_METHODS = tuple(dict.fromkeys(MODAL_METHODS + ("direct",)))


@dataclass
class GivenEvaluation:
    """What ``evaluate_shapers`` computed: the samples, and for each shaper (in the order given)
    its label and its evaluation there.

    ``methods`` are the design methods whose costs each evaluation holds (empty without costs;
    with costs, those the plant can give: energy and observability need M, from an energy output
    through a linearization). ``rounded``: with a cycle time, each shaper's rounding to whole
    cycles, in order (the evaluations are of the rounded shapers); else empty."""

    spec: Spec
    sample_set: SampleSet
    labels: list[str]
    evaluations: list[ShaperEvaluation]
    methods: tuple[str, ...]
    rounded: list[Rounded]
    interface: str | None = None  # the FMI interface the runs went through, and why
    interface_reason: str | None = None

    @property
    def samples(self) -> Samples:
        return self.sample_set.samples


def evaluate_shapers(spec: Spec, labelled: list[tuple[str, Shaper]], samples=None, *,
                     costs: bool = False, cycle_time: float | None = None,
                     workers: int | None = None, scheduler: str | None = None,
                     samples_option: str = "samples", residual: bool = True) -> GivenEvaluation:
    """Evaluate each (label, shaper) of ``labelled`` over ``samples`` of ``spec``'s uncertainty.

    ``samples``: None for the spec's design samples, a count N for N samples spread over the box
    (as the validation set is), or a sequence of ``{parameter: value}`` points. ``cycle_time``:
    each shaper's impulse times are first rounded to whole cycles of it. ``samples_option`` is how
    the caller names the samples in a refusal (``--samples`` on the command line).
    ``residual=False``: each run ends at T (F at T and the costs read there), with no settle
    window, no residual after T (nan) and no direct cost, which is that residual."""
    rounded = []
    if cycle_time is not None:
        rounded = [round_to_cycles(shaper, cycle_time) for _, shaper in labelled]
        labelled = [(label, r.shaper) for (label, _), r in zip(labelled, rounded)]
    if samples is not None and not _is_count(samples):
        samples = list(samples)  # read once: it may be an iterator
    points = _checked_samples(spec, samples, samples_option)
    wanted = COST_METHODS if costs else ()
    checked = ("modal",) if costs else ()
    if residual:
        checked += ("direct",)
    else:
        wanted = tuple(m for m in wanted if m != "direct")
    # without costs the workers only run the plant: they import no more than that needs
    warm = None if costs else RUN_MODULES
    with Session(spec, workers, need_modes=costs, scheduler=scheduler, samples=points,
                 shapers=len(labelled), methods=checked, warm=warm) as session:
        methods = session.available(wanted)
        sample_set = session.sample_set("evaluate", _samples(spec, samples), windows=residual)
        # two shapers may carry the same label; evaluate them one by one, in order
        evaluations = [session.evaluate([(label, "given", shaper)], sample_set, methods)[label]
                       for label, shaper in labelled]
    return GivenEvaluation(spec, sample_set, [label for label, _ in labelled], evaluations,
                           methods, rounded, session.interface, session.interface_reason)


def _checked_samples(spec: Spec, samples, option: str) -> int:
    """The number of points ``samples`` (as ``evaluate_shapers`` takes it) makes; BadInput,
    starting with ``option``, for a count too small for the spec's sampling or beyond its
    ``[execution] max_samples``, or for points that are not the spec's uncertain parameters."""
    if samples is None:
        return workload.points(spec.sampling, spec.samples, len(spec.uncertain))
    if _is_count(samples):
        least = 2 if spec.sampling == "grid" else 1
        if samples < least:
            raise BadInput(f"{option} must be at least {least}")
        return check_count(spec, int(samples), option)
    names = tuple(p.name for p in spec.uncertain)
    if not samples or not all(isinstance(p, Mapping) and set(p) == set(names) for p in samples):
        raise BadInput(f"{option}: give a count, or a list of dicts with exactly the uncertain "
                       f"parameters {', '.join(names)}")
    return len(samples)


def _samples(spec: Spec, samples) -> Samples:
    """The samples ``samples`` asks for, once ``_checked_samples`` has passed them."""
    if samples is None:
        return design_samples(spec)
    if _is_count(samples):
        return validation_samples(spec, int(samples))
    names = tuple(p.name for p in spec.uncertain)
    values = np.array([[float(p[n]) for n in names] for p in samples])
    return Samples(names, values, np.ones(len(values)))


def _is_count(samples) -> bool:
    return isinstance(samples, (int, np.integer)) and not isinstance(samples, bool)
