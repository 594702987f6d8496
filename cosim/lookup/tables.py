"""Lookup tables over manoeuvres (paper, Sect. 2: "the minimax optimization problem results in
different solutions for different maneuvers. A lookup table of the solutions of the minimax
problem as a function of the maneuver can be used for real-time implementation").

A manoeuvre is a final time T and a move distance d = final - initial (the spec's initial
reference stays). ``design_table`` solves one minimax design (Eq. 18) per manoeuvre of a grid and
per method; ``lookup`` gives the shaper for a manoeuvre inside the grid; ``write_table`` and
``read_table`` keep a table in one TOML file. Only these two touch files.

The table file (TOML)::

    [table]
    spec = "/abs/path/oscillator.toml"   # the spec the table was designed from
    fmu = "/abs/path/ThreeMassOscillator.fmu"
    methods = ["modal"]                   # the design methods, each with a full grid
    final_times = [10.0, 11.0, 12.0]      # the T axis [s], strictly ascending
    distances = [0.5, 1.0]                # the d axis (final - initial), strictly ascending
    initial = 0.0                         # the initial reference of every manoeuvre
    impulses = 6                          # the filter every entry has (cosim.robust.minimax.Filter)
    amplitude_bounds = [0.0, 1.0]
    min_spacing = 0.0

    [[entry]]                             # one per (final_time, distance, method)
    final_time = 10.0
    distance = 0.5
    method = "modal"
    amplitudes = [...]                    # at most `impulses` numbers summing to 1 (those of
                                          # zero amplitude left out, as in shaper files)
    times = [...]                         # from 0 to final_time, strictly ascending
    worst_cost = 1.2e-5                   # max_j w_j cost_j over the design samples (and any
                                          # samples the exchange round added)
    converged = true                      # the best start's optimizer status
    residual = 0.004                      # worst peak |y - y_f| after T over the validation
                                          # samples (optional on reading)

Interpolation rule (``lookup``). A manoeuvre on grid values of both axes (to a relative 1e-9)
gets that entry, exactly ("exact"). Otherwise its enclosing cell's corner entries (2 along one
axis, or 4) are interpolated, linearly along each axis (bilinear in (T, d)), in *normalised*
times tau_i = t_i / T_k and in amplitudes; the result's times are tau * T, so the last impulse
sits at the requested T, and the amplitudes are divided by their sum (a convex combination of
sums equal to 1 already is 1, up to rounding); cosim.robust.minimax.Filter.repair then restores the
minimum spacing. That is done only when the corners share one impulse structure: between any
two corners every amplitude differs by at most ``AMPLITUDE_TOLERANCE`` (0.05) and every
impulse's tau_i by at most ``TAU_TOLERANCE`` (0.05, i.e. 5 % of T) -- except impulses below
``NEGLIGIBLE_AMPLITUDE`` in every corner, which do nothing and whose times the optimizer leaves
anywhere. Why: within one branch of local minima the minimax solution moves continuously with
the manoeuvre, and a blend of neighbours lies inside their hull, so it is off each corner by no
more than the tolerances. Impulse times off by 5 % of T act on the residual vibration roughly
as natural frequencies off by 5 % do, well inside what a minimax design is made robust over
(the oscillator's k in [0.6, 1.4] moves its spring modes by up to about 20 %). When the
winning branch changes between neighbours (an impulse going to zero, impulses merging or
trading places, another start winning) the solution jumps, by 0.1 to 0.3 in amplitude or tau on
the bundled oscillator at full settings between T = 8, 9, ... 12 s, and a blend of two
structures cancels the residual vibration of neither. An interpolated shaper
has not itself been evaluated; ``how`` says so (``cosim evaluate`` can).

Otherwise the nearest entry is returned unchanged ("nearest"): along T the latest grid time not
after the requested T (always one inside the range), along d the nearest grid distance (the
lower one on a tie). Its times are NOT scaled to the requested T: scaling times by T'/T_k is
exact only for a plant whose dynamics scale with time, which no plant with fixed natural
frequencies does. An entry designed for T_k <= T ends its last impulse before T, so the move is
done in time (the later entry T_k+1 > T would end late); from the last impulse on the reference
is constant, and the residual energy (Eq. 17) of a passive plant does not grow, so the entry
leaves no more residual vibration at T than the design cost it was found for at T_k says (for
the modally weighted costs approximately so: the weights can shift as modes exchange energy).
Near the next grid time this may be worse than that entry would be at its own T_k+1: a finer
grid in T is the remedy. ``how`` names the entry and the gap. Outside the table's range:
BadInput naming the range.

What ``design_table`` does, per distance d, in one Session (the spec with final = initial + d)
sharing ONE executor: the samples' linear models and settle windows (taken about the equilibrium
of the final reference, so per distance), the nominal model for the classic starts; then for
each T that session at final time T (Session.for_final_time: its evaluations read at T) runs
the pipeline ``cosim design`` runs (cosim.study.run.method_problems and design_methods): the
linearity check and superposition, the starts of ``cosim.study.run.design_starts`` from
``numpy.random.default_rng(spec.seed)`` renewed per manoeuvre, ``direct`` seeded from the other
methods' designs, ``rounds`` exchange rounds (default the design's, 0 to skip) adding the worst
validation samples and the worst found between them, negligible impulses dropped. So the entry
at the spec's own manoeuvre is the design ``cosim design`` makes. The filter's minimum spacing
is raised to at least SPACING_FLOOR * T (1e-9 T), see there. Nothing else of run_study (no
baselines, responses, report, validation summary).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tomli_w

from cosim.common.files import shown, write_atomically
from cosim.common.progress import Phases, Quiet
from cosim.common.toml import read_toml
from cosim.errors import BadInput
from cosim.shapers.filter import Shaper
from cosim.spec import workload
from cosim.spec.model import METHODS, Spec

# Interpolation is sound only between entries of one impulse structure (module docstring).
TAU_TOLERANCE = 0.05
AMPLITUDE_TOLERANCE = 0.05
# An impulse this small in every corner does nothing; its time is not compared.
NEGLIGIBLE_AMPLITUDE = 1e-3
# Impulses kept at least this fraction of T apart in the designs. cosim.robust.minimax.solve_start
# repairs its end point with Filter.repair, which with a minimum spacing of 0 can leave two
# merged impulses at one time, which Shaper refuses ("times must be strictly ascending"); seen
# on the oscillator at T = 8 s. A spacing of 1e-9 T changes no design measurably.
SPACING_FLOOR = 1e-9
# A requested value this close (relative) to a grid value is on the grid.
GRID_TOLERANCE = 1e-9
# Checks on a table file's entries.
SUM_TOLERANCE = 1e-6
END_TOLERANCE = 1e-9


@dataclass(frozen=True)
class TableEntry:
    """One manoeuvre's design."""

    final_time: float
    distance: float
    method: str
    shaper: Shaper
    worst_cost: float
    converged: bool = True
    residual: float | None = None  # worst peak |y - y_f| after T over the validation samples


@dataclass(frozen=True)
class LookupTable:
    """Minimax designs over a grid of manoeuvres: every (final time, distance, method)."""

    spec: str
    fmu: str
    methods: tuple[str, ...]
    final_times: tuple[float, ...]
    distances: tuple[float, ...]
    initial: float
    impulses: int
    amplitude_bounds: tuple[float, float]
    min_spacing: float
    entries: tuple[TableEntry, ...]

    def entry(self, final_time: float, distance: float, method: str) -> TableEntry:
        """The entry at grid values ``final_time`` and ``distance`` (KeyError if none)."""
        for e in self.entries:
            if e.method == method and e.final_time == final_time and e.distance == distance:
                return e
        raise KeyError((final_time, distance, method))


# -- designing ---------------------------------------------------------------------------------


def check_axis(name: str, values: Sequence[float], positive: bool) -> tuple[float, ...]:
    """``values`` as a strictly ascending tuple; BadInput for an empty, repeated, non-finite,
    non-positive (final times) or zero (distances) value."""
    values = [float(v) for v in values]
    if not values:
        raise BadInput(f"{name}: give at least one value")
    for v in values:
        if not math.isfinite(v):
            raise BadInput(f"{name}: {v:g} is not a finite number")
        if positive and not v > 0:
            raise BadInput(f"{name}: must be positive, not {v:g}")
        if not positive and v == 0:
            raise BadInput(f"{name}: a distance of 0 is no move to shape")
    ordered = sorted(values)
    for a, b in itertools.pairwise(ordered):
        if a == b:
            raise BadInput(f"{name}: {a:g} is given twice")
    if not positive and ordered[0] < 0 < ordered[-1]:
        raise BadInput(f"{name}: distances must all have one sign (a table cannot interpolate "
                       "across a move of 0)")
    return tuple(ordered)


def design_table(spec: Spec, final_times: Sequence[float],
                 distances: Sequence[float] | None = None,
                 methods: Sequence[str] | None = None, workers: int | None = None,
                 scheduler: str | None = None,
                 progress: Phases | None = None, rounds: int | None = None) -> LookupTable:
    """One design per manoeuvre (T in ``final_times``, d in ``distances``, default the spec's
    own move) of every method (default the spec's): each entry what ``cosim design`` makes of
    the spec at that T and d (cosim.study.run.design_methods: the same starts, the seeded
    ``direct``, ``rounds`` exchange rounds (default the design's) with the worst cases between
    the validation samples,
    superposition where the linearity check allows), over one executor. ``progress`` (a
    cosim.common.progress.Phases) is given each phase with its total known as it begins:
    designing (every start, and every start an entry's seeding and exchange rounds may need),
    then the residuals after T (one step per distance)."""
    from cosim.robust.costs import MODAL_METHODS
    from cosim.robust.sampling import validation_samples
    from cosim.runtime.executors import make_executor
    from cosim.study.run import REFINE_ROUNDS
    from cosim.study.session import Session

    final_times, distances, methods = _grid(spec, final_times, distances, methods)
    rounds = REFINE_ROUNDS if rounds is None else rounds
    if rounds < 0:
        raise BadInput("rounds must not be negative")
    _check_work(spec, final_times, distances, methods)
    base = dataclasses.replace(spec, methods=methods)
    need_modes = any(m in MODAL_METHODS for m in methods)
    requested = workers or spec.workers
    if not scheduler:  # no more processes than the starts that go out at once, or the CPUs
        requested = workload.useful_workers(requested, len(methods) * spec.starts)
    executor, capacity = make_executor(requested, scheduler, spec.max_worker_memory, spec.fmu.name)
    progress = progress or Quiet()
    sessions: dict[float, Session] = {}
    try:
        for d in distances:
            moved = dataclasses.replace(base, final=spec.initial + d)
            sessions[d] = Session(moved, need_modes=need_modes, executor=(executor, capacity))
        designs = _design_entries(spec, sessions, final_times, methods, rounds, progress)
        progress.phase("residuals after T", len(distances), unit="distance")
        residual = _residuals(sessions, designs, validation_samples(spec), progress)
        progress.close()
    finally:
        for session in sessions.values():
            session.close()
        executor.shutdown(wait=True, cancel_futures=True)
    # without the impulses the optimizer left at zero amplitude, as designed shaper files are
    entries = tuple(
        TableEntry(T, d, method, designs[(T, d, method)].shaper.without_negligible(),
                   designs[(T, d, method)].worst,
                   designs[(T, d, method)].success, residual[(T, d, method)])
        for method in methods for d in distances for T in final_times)
    return LookupTable(str(Path(spec.path).resolve()), str(spec.fmu), methods, final_times,
                       distances, spec.initial, spec.impulses, tuple(spec.amplitude_bounds),
                       spec.min_spacing, entries)


def _design_entries(spec: Spec, sessions, final_times, methods, rounds: int,
                    progress: Phases) -> dict[tuple, object]:
    """(T, d, method) -> the design of every entry, made as cosim design makes them: the
    session of distance d at final time T (cosim.study.session.Session.for_final_time) runs
    the spec's design pipeline (cosim.study.run.method_problems and design_methods)."""
    from cosim.robust.sampling import design_samples, nominal_samples, validation_samples
    from cosim.study import run

    samples, validation = design_samples(spec), validation_samples(spec)
    nominal = {d: (s.models(nominal_samples(spec))[0] if s.need_modes else None)
               for d, s in sessions.items()}
    sets = {d: (s.sample_set("design", samples), s.sample_set("validation", validation))
            for d, s in sessions.items()}
    steps = len(methods) * spec.starts + len(run.seed_starts(list(methods))) \
        + rounds * (1 + len(methods))
    progress.phase("designing", len(final_times) * len(sessions) * steps, unit="start")
    designs = {}
    for T in final_times:
        for d, session in sessions.items():
            at_T = session.for_final_time(T, max(spec.min_spacing, SPACING_FLOOR * T))
            problems, starts, _ = run.method_problems(at_T, sets[d][0], nominal[d])
            found = run.design_methods(at_T, problems, starts, sets[d][1], progress,
                                       rounds=rounds)
            designs.update(((T, d, method), design) for method, design in found.items())
    progress.finish("no more exchange rounds needed")
    return designs


def _grid(spec: Spec, final_times, distances, methods) -> tuple[tuple, tuple, tuple[str, ...]]:
    """The table's final times, distances (default the spec's own move) and methods (default the
    spec's): axes as check_axis gives them, methods known and none twice, and the spec's
    filter fitting in every final time."""
    final_times = check_axis("final times", final_times, positive=True)
    distances = check_axis("distances", [spec.final - spec.initial] if distances is None
                           else distances, positive=False)
    methods = tuple(spec.methods if methods is None else methods)
    if not methods:
        raise BadInput("name at least one method")
    for method in methods:
        if method not in METHODS:
            raise BadInput(f"unknown method {method!r} (known: {', '.join(METHODS)})")
    if len(set(methods)) != len(methods):
        raise BadInput("a method is named twice")
    n = spec.impulses
    for T in final_times:
        if spec.min_spacing * (n - 1) > T:
            raise BadInput(f"final time {T:g} s: {n} impulses {spec.min_spacing:g} s apart do "
                           f"not fit (at least {spec.min_spacing * (n - 1):g} s)")
    return final_times, distances, methods


def _check_work(spec: Spec, final_times, distances, methods) -> None:
    """The table's work (cosim.spec.workload.design_work over every manoeuvre and method) within
    the spec's ``[execution] max_work``."""
    n = spec.impulses
    design_points = workload.points(spec.sampling, spec.samples, len(spec.uncertain))
    work = workload.design_work(design_points, spec.starts,
                                len(final_times) * len(distances) * len(methods), n)
    if work > spec.max_work:
        raise BadInput(f"the table's work, {len(final_times)} final times x {len(distances)} "
                       f"distances x {len(methods)} methods x {design_points:,} samples x "
                       f"{spec.starts} starts x {n} impulses = {workload.largest(work)}, exceeds "
                       f"[execution] max_work = {spec.max_work:,} of {shown(spec.path)}; give "
                       "fewer final times or distances, or raise max_work there")


def _residuals(sessions, designs, validation, progress) -> dict[tuple, float]:
    """Each entry's worst residual after its own T over the validation samples, co-simulated
    over each sample's settle window (cosim.run.settle)."""
    from cosim.run.settle import RESIDUAL

    found = {}
    for d, session in sessions.items():
        keys = [k for k in designs if k[1] == d]
        values = session.evaluator.final_values([designs[k].shaper for k in keys],
                                                list(validation), [k[0] for k in keys],
                                                session.windows(validation))
        peaks = np.max(values[..., session.evaluator.index(RESIDUAL)], axis=1)
        found.update((k, float(p)) for k, p in zip(keys, peaks))
        progress.step(f"d={d:g}")
    return found


def _on_grid(value: float, axis: tuple[float, ...]) -> float | None:
    for v in axis:
        if abs(value - v) <= GRID_TOLERANCE * max(1.0, abs(v)):
            return v
    return None


def _bracket(value: float, axis: tuple[float, ...], name: str, unit: str):
    """(grid value,) on the grid, or the (lower, upper) neighbours and the weight of upper."""
    low, high = axis[0], axis[-1]
    exact = _on_grid(value, axis)
    if exact is not None:
        return (exact,), 0.0
    if not low <= value <= high:
        span = f"{low:g}{unit}" if low == high else f"{low:g} to {high:g}{unit}"
        raise BadInput(f"{name} {value:g}{unit} lies outside the table's range ({span})")
    i = int(np.searchsorted(axis, value)) - 1
    a, b = axis[i], axis[i + 1]
    return (a, b), (value - a) / (b - a)


def lookup(table: LookupTable, final_time: float, distance: float | None = None,
           method: str | None = None) -> tuple[Shaper, str]:
    """The shaper for the manoeuvre (``final_time``, ``distance``) and how it was found:
    "exact: ...", "interpolated: ..." or "nearest: ..." (rule: the module docstring).
    ``distance`` may be left out for a table of one distance, ``method`` for one method."""
    final_time = float(final_time)
    if not math.isfinite(final_time) or not final_time > 0:
        raise BadInput(f"final time must be a positive number, not {final_time:g}")
    method = _method_of(table, method)
    distance = _distance_of(table, distance)
    ts, wt = _bracket(final_time, table.final_times, "final time", " s")
    ds, wd = _bracket(distance, table.distances, "distance", "")
    if len(ts) == 1 and len(ds) == 1:
        e = table.entry(ts[0], ds[0], method)
        residual = "" if e.residual is None else f", worst residual after T {e.residual:.6g}"
        return e.shaper, (f"exact: the entry designed for T = {e.final_time:g} s, "
                          f"d = {e.distance:g} (worst cost {e.worst_cost:.6g}{residual})")
    corners = [(table.entry(t, d, method), a * b)
               for t, a in zip(ts, _linear_weights(ts, wt))
               for d, b in zip(ds, _linear_weights(ds, wd))]
    names = " and ".join(f"(T = {e.final_time:g} s, d = {e.distance:g})" for e, _ in corners)
    counts = sorted({len(e.shaper.times) for e, _ in corners})
    whole = all(_spans(e) for e, _ in corners)  # none lost its first or last impulse
    if len(counts) == 1 and whole:
        taus = np.array([np.asarray(e.shaper.times) / e.final_time for e, _ in corners])
        amps = np.array([np.asarray(e.shaper.amplitudes) for e, _ in corners])
        weighty = np.max(amps, axis=0) > NEGLIGIBLE_AMPLITUDE
        tau_spread = float(np.max(np.ptp(taus[:, weighty], axis=0), initial=0.0))
        amp_spread = float(np.max(np.ptp(amps, axis=0)))
    else:
        tau_spread = amp_spread = math.inf
    if tau_spread <= TAU_TOLERANCE and amp_spread <= AMPLITUDE_TOLERANCE:
        weights = np.array([w for _, w in corners])
        shaper = _blend(table, weights @ taus, weights @ amps, final_time, method)
        return shaper, (f"interpolated: between the entries {names} (same impulse structure: "
                        f"normalised times within {tau_spread:.3g}, amplitudes within "
                        f"{amp_spread:.3g}); not itself evaluated")
    t_near = ts[0]  # the latest grid time not after final_time
    d_near = ds[0] if len(ds) == 1 or wd <= 0.5 else ds[1]
    e = table.entry(t_near, d_near, method)
    why = ("they hold different numbers of impulses (" + " and ".join(map(str, counts)) + ")"
           if len(counts) > 1 else
           "an impulse at 0 or at T has zero amplitude in one of them" if not whole else
           f"normalised times differ by up to {tau_spread:.3g} (> {TAU_TOLERANCE:g})"
           if tau_spread > TAU_TOLERANCE else
           f"amplitudes differ by up to {amp_spread:.3g} (> {AMPLITUDE_TOLERANCE:g})")
    gap = final_time - t_near
    when = (f"it ends {gap:.6g} s before the requested T = {final_time:g} s, times not scaled"
            if gap > 0 else f"designed for this T = {final_time:g} s")
    return e.shaper, (f"nearest: the entry designed for T = {e.final_time:g} s, "
                      f"d = {e.distance:g} ({when}); not interpolated since the neighbours "
                      f"{names} differ in structure: {why}")


def _method_of(table: LookupTable, method: str | None) -> str:
    """``method``, one of the table's; by default its only one."""
    if method is None:
        if len(table.methods) != 1:
            raise BadInput(f"the table holds several methods ({', '.join(table.methods)}): "
                           "name one")
        return table.methods[0]
    if method not in table.methods:
        raise BadInput(f"the table holds no method {method!r} (it has "
                       f"{', '.join(table.methods)})")
    return method


def _distance_of(table: LookupTable, distance: float | None) -> float:
    """``distance`` as a nonzero float; by default the table's only distance."""
    if distance is None:
        if len(table.distances) != 1:
            raise BadInput(f"the table holds several distances ({_axis_text(table.distances)}): "
                           "give one")
        distance = table.distances[0]
    distance = float(distance)
    if not math.isfinite(distance) or distance == 0:
        raise BadInput(f"distance must be a nonzero number, not {distance:g}")
    return distance


def _blend(table: LookupTable, tau, a, final_time: float, method: str) -> Shaper:
    """The shaper of the blended normalised times ``tau`` and amplitudes ``a`` at ``final_time``:
    the amplitudes divided by their sum, the times tau * T, the table's minimum spacing restored
    (cosim.robust.minimax.Filter.repair)."""
    from cosim.robust.minimax import Filter

    a = a / a.sum()
    filt = Filter(len(a), final_time, table.amplitude_bounds,
                  max(table.min_spacing, SPACING_FLOOR * final_time))
    x = filt.repair(np.concatenate([a, tau[1:-1] * final_time]))
    return Shaper(filt.amplitudes(x), filt.times(x), method)


def _spans(entry: TableEntry) -> bool:
    """Whether the entry's impulses still run from 0 to its final time (dropping zero-amplitude
    impulses may have taken the first or the last)."""
    times = entry.shaper.times
    return times[0] == 0 and abs(times[-1] - entry.final_time) <= END_TOLERANCE * entry.final_time


def _linear_weights(values: tuple[float, ...], upper: float) -> list[float]:
    return [1.0] if len(values) == 1 else [1.0 - upper, upper]


def _axis_text(axis) -> str:
    return ", ".join(f"{v:g}" for v in axis)


# -- the file ----------------------------------------------------------------------------------


def table_document(table: LookupTable) -> dict:
    return {
        "table": {
            "spec": table.spec,
            "fmu": table.fmu,
            "methods": list(table.methods),
            "final_times": list(table.final_times),
            "distances": list(table.distances),
            "initial": table.initial,
            "impulses": table.impulses,
            "amplitude_bounds": list(table.amplitude_bounds),
            "min_spacing": table.min_spacing,
        },
        "entry": [
            {"final_time": e.final_time, "distance": e.distance, "method": e.method,
             "amplitudes": list(e.shaper.amplitudes), "times": list(e.shaper.times),
             "worst_cost": e.worst_cost, "converged": e.converged,
             **({} if e.residual is None else {"residual": e.residual})}
            for e in table.entries
        ],
    }


def write_table(table: LookupTable, path) -> None:
    """Write ``table`` as one TOML file (format: the module docstring), whole or not at all."""
    write_atomically(path, tomli_w.dumps(table_document(table)))


def _number(value) -> bool:
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and abs(value) <= sys.float_info.max)


def _numbers(value) -> bool:
    return isinstance(value, list) and all(_number(v) for v in value)


def read_table(path) -> LookupTable:
    """Read and check a table file; BadInput naming the file and what is wrong."""
    path = Path(path)
    _, document = read_toml(path, "table")
    try:
        header = _read_header(document.get("table"))
        return dataclasses.replace(header, entries=_read_entries(document.get("entry"), header))
    except BadInput as error:
        raise BadInput(f"{shown(path)}: {error}") from None


def _read_header(header) -> LookupTable:
    """The ``[table]`` header: the table without its entries."""
    if not isinstance(header, dict):
        raise BadInput("no [table] header (is this a lookup table from 'cosim table'?)")
    for key in ("spec", "fmu"):
        if not isinstance(header.get(key), str):
            raise BadInput(f"[table] {key} must be a string")
    methods = header.get("methods")
    if not isinstance(methods, list) or not methods or not all(m in METHODS for m in methods):
        raise BadInput(f"[table] methods must be a list of methods among {', '.join(METHODS)}")
    if len(set(methods)) != len(methods):
        raise BadInput("[table] methods names a method twice")
    final_times = _read_axis(header, "final_times", positive=True)
    distances = _read_axis(header, "distances", positive=False)
    if not _number(header.get("initial")) or not math.isfinite(header["initial"]):
        raise BadInput("[table] initial must be a finite number")
    impulses = header.get("impulses")
    if not isinstance(impulses, int) or isinstance(impulses, bool) or impulses < 2:
        raise BadInput("[table] impulses must be an integer of at least 2")
    bounds = header.get("amplitude_bounds")
    if not _numbers(bounds) or len(bounds) != 2 or not bounds[0] < bounds[1]:
        raise BadInput("[table] amplitude_bounds must be [low, high], low < high")
    spacing = header.get("min_spacing")
    if not _number(spacing) or spacing < 0:
        raise BadInput("[table] min_spacing must be a number of at least 0")
    return LookupTable(header["spec"], header["fmu"], tuple(methods), final_times, distances,
                       float(header["initial"]), impulses, (float(bounds[0]), float(bounds[1])),
                       float(spacing), ())


def _read_axis(header: dict, key: str, positive: bool) -> tuple[float, ...]:
    """The header's axis ``key`` as check_axis takes it, given in strictly ascending order."""
    values = header.get(key)
    if not _numbers(values) or not values:
        raise BadInput(f"[table] {key} must be a non-empty list of numbers")
    try:
        axis = check_axis(key, values, positive)
    except BadInput as error:
        raise BadInput(f"[table] {error}") from None
    if list(axis) != [float(v) for v in values]:
        raise BadInput(f"[table] {key} must be strictly ascending")
    return axis


def _read_entries(raw, table: LookupTable) -> tuple[TableEntry, ...]:
    """The ``[[entry]]`` tables: one per point of the grid and method of ``table``, no more."""
    if not isinstance(raw, list) or not all(isinstance(e, dict) for e in raw):
        raise BadInput("no [[entry]] tables")
    entries, seen = [], set()
    for number, item in enumerate(raw, start=1):
        where = f"[[entry]] {number}"
        key = _entry_point(where, item, table)
        if key in seen:
            T, d, method = key
            raise BadInput(f"{where}: a second entry for final_time {T:g}, distance {d:g}, {method}")
        seen.add(key)
        entries.append(_read_entry(where, item, key, table.impulses))
    missing = [(T, d, m) for m in table.methods for d in table.distances
               for T in table.final_times if (T, d, m) not in seen]
    if missing:
        T, d, m = missing[0]
        raise BadInput(f"no entry for final_time {T:g}, distance {d:g}, {m} ({len(missing)} missing)")
    return tuple(entries)


def _entry_point(where: str, item: dict, table: LookupTable) -> tuple[float, float, str]:
    """The entry's (final_time, distance, method): a point of the table's grid and one of its
    methods (and a number for its worst_cost)."""
    for key in ("final_time", "distance", "worst_cost"):
        if not _number(item.get(key)):
            raise BadInput(f"{where}: {key} must be a number")
    method = item.get("method")
    if method not in table.methods:
        raise BadInput(f"{where}: method {method!r} is not among [table] methods")
    T, d = float(item["final_time"]), float(item["distance"])
    if T not in table.final_times or d not in table.distances:
        raise BadInput(f"{where}: (final_time {T:g}, distance {d:g}) is not a point of the grid")
    return T, d, method


def _read_entry(where: str, item: dict, key: tuple[float, float, str], impulses: int) -> TableEntry:
    """The entry at ``key``: its shaper and the design's worst cost, status and residual."""
    T, d, method = key
    shaper = _entry_shaper(where, item, T, method, impulses)
    worst = float(item["worst_cost"])
    if math.isnan(worst) or worst < 0:
        raise BadInput(f"{where}: worst_cost must not be negative, not {worst:g}")
    converged = item.get("converged", True)
    if not isinstance(converged, bool):
        raise BadInput(f"{where}: converged must be true or false")
    residual = item.get("residual")
    if residual is not None and (not _number(residual) or not residual >= 0):
        raise BadInput(f"{where}: residual must be a number of at least 0")
    return TableEntry(T, d, method, shaper, worst, converged,
                      None if residual is None else float(residual))


def _entry_shaper(where: str, item: dict, T: float, method: str, impulses: int) -> Shaper:
    """The entry's shaper: the table's number of impulses, from 0 to its final time T (or fewer,
    those of zero amplitude left out, within that span), with amplitudes summing to 1 (Eq. 16,
    rest to rest)."""
    for name in ("amplitudes", "times"):
        if not _numbers(item.get(name)):
            raise BadInput(f"{where}: {name} must be a list of numbers")
    try:
        shaper = Shaper(item["amplitudes"], item["times"], method)
    except BadInput as error:
        raise BadInput(f"{where}: {error}") from None
    if len(shaper.times) > impulses:
        raise BadInput(f"{where}: {len(shaper.times)} impulses, not the table's {impulses}")
    if len(shaper.times) == impulses:
        if shaper.times[0] != 0 or abs(shaper.final_time - T) > END_TOLERANCE * T:
            raise BadInput(f"{where}: times must run from 0 to its final_time {T:g}")
    elif shaper.times[0] < 0 or shaper.final_time > T * (1 + END_TOLERANCE):
        # fewer: the impulses of zero amplitude are left out, which may be the first or last
        raise BadInput(f"{where}: times must lie within 0 to its final_time {T:g}")
    if abs(shaper.gain - 1.0) > SUM_TOLERANCE:
        raise BadInput(f"{where}: amplitudes sum to {shaper.gain:.9g}, not 1")
    return shaper
