"""A whole study of one spec: the samples and their linear models, the minimax design of every
method the spec asks for, and the evaluation of every shaper (designed ones and baselines) on
the design samples and on the finer validation set. The command line and the report are shells
over this; it writes nothing.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np

from cosim.common.progress import Phases, Quiet
from cosim.errors import BadInput, SimulationFailed
from cosim.evaluation.runner import (
    LINEARITY_TOLERANCE,
    linearity_task,
)
from cosim.modes.model import SampleModel
from cosim.robust import demand
from cosim.robust.corrected import CORRECTION_LIMIT
from cosim.robust.costs import MODAL_METHODS
from cosim.robust.minimax import DesignResult, Filter, Problem, best_of
from cosim.robust.sampling import (
    Samples,
    design_samples,
    log_densities,
    nominal_samples,
    validation_samples,
)
from cosim.run.settle import Window
from cosim.shapers import classic
from cosim.shapers.filter import Shaper, read_shaper
from cosim.spec.model import Spec
from cosim.study.checkpoint import Checkpoint
from cosim.study.results import SampleSet, ShaperEvaluation, StudyResult
from cosim.study.session import Session
from cosim.study.worst import Worst, refine_worst

# Exchange rounds: at most this many, adding at most this many validation samples each, where
# the validation cost exceeds the design's worst by more than this fraction.
REFINE_ROUNDS = 2
REFINE_SAMPLES = 3
REFINE_TOLERANCE = 1e-6




def baselines(spec: Spec, nominal: SampleModel | None) -> list[tuple[str, str, Shaper]]:
    """The unshaped step, classic shapers for the nominal plant's two lowest flexible modes
    (convolved, Singer & Seering's multi-mode construction), and the spec's baseline files."""
    out = [("step", "baseline", Shaper.step())]
    if nominal is not None:
        pairs = _flexible_modes(nominal)[:2]
        for name in ("zv", "zvd", "ei"):
            shaper = classic.multi_mode(name, pairs)
            out.append((name, "baseline", Shaper(shaper.amplitudes, shaper.times, name)))
    for path in spec.baselines:
        shaper = read_shaper(path)
        out.append((path.stem, "given", shaper))
    return out


def _flexible_modes(nominal: SampleModel) -> list[tuple[float, float]]:
    """(frequency [Hz], damping) of the nominal plant's flexible modes, lowest first."""
    return nominal.flexible_modes()


def classic_starts(filt: Filter, nominal: SampleModel) -> list[tuple[str, Shaper]]:
    """Convolutions of ZV and ZVD shapers over the nominal modes that fit the filter as they are
    (no more impulses, no longer than T): the structure a minimax design often refines, such as
    ZVD on the second mode convolved with ZV on the first. Those covering the lowest modes come
    first, then those with more ZVD factors."""
    modes = _flexible_modes(nominal)[:3]
    found = []
    for mask in range(1, 3 ** len(modes)):
        kinds = [(mask // 3**i) % 3 for i in range(len(modes))]  # 0: skip, 1: zv, 2: zvd
        shaper, names = Shaper.step(), []
        for (frequency, damping), kind in zip(modes, kinds):
            if kind:
                factor = classic.zv(frequency, damping) if kind == 1 else classic.zvd(frequency, damping)
                shaper = classic.convolve(shaper, factor)
                names.append(f"{'zv' if kind == 1 else 'zvd'}{modes.index((frequency, damping)) + 1}")
        if len(shaper.times) <= filt.impulses and shaper.final_time <= filt.final_time:
            coverage = sum(1.0 / (i + 1) for i, k in enumerate(kinds) if k)  # low modes first
            rank = (-coverage, -kinds.count(2), shaper.final_time)
            found.append((rank, "*".join(names), shaper))
    found.sort(key=lambda item: item[0])
    return [(name, filt.admissible(shaper)) for _, name, shaper in found]


def design_starts(spec: Spec, filt: Filter, nominal: SampleModel | None,
                  rng: np.random.Generator) -> list[tuple[str, Shaper]]:
    """The optimizer's starts: up to half of ``spec.starts`` classic shapers of the nominal modes
    that fit the filter, the rest seeded random ones."""
    starts = classic_starts(filt, nominal)[: spec.starts // 2] if nominal is not None else []
    while len(starts) < spec.starts:
        starts.append((f"random {len(starts) + 1}", filt.shaper(filt.random_start(rng))))
    return starts


def check_direct(spec: Spec, windows: list[Window]) -> None:
    """Refuse ``direct`` where the residual it minimises cannot be measured: without the final
    equilibrium's output y_f (a plant without Model Exchange, whose equilibrium cosim cannot
    solve for, and no identified modes to give it)."""
    if "direct" in spec.methods and any(w.target is None for w in windows):
        raise BadInput(f"{spec.path}: [design] methods: direct minimises the residual after T, "
                       "which needs the output's value at the final equilibrium; this FMU has "
                       "no Model Exchange interface to find it by")


def design_windows(method: str, windows: list[Window] | None,
                   route: str = "linearized") -> tuple[Window, ...] | None:
    """The settle windows a method's design runs over: direct minimises the residual in them,
    and the modal method on identified modes fits its cost to the output there; the other
    costs are read at T, so their candidates' runs end there."""
    fitted = method == "modal" and route == "identified"
    return tuple(windows) if (method == "direct" or fitted) and windows is not None else None


def run_study(spec: Spec, workers: int | None = None, progress: Phases | None = None,
              scheduler: str | None = None, checkpoint: Checkpoint | None = None,
              skip_failed_samples: bool = False) -> StudyResult:
    """Design every method of ``spec`` and evaluate all shapers. ``progress`` (a
    cosim.common.progress.Phases) is given each phase with its total once the spec has passed its
    checks: linearizing samples, designing (every start and exchange round), validating."""
    started = time.perf_counter()
    need_modes = any(m in MODAL_METHODS for m in spec.methods)
    progress = progress or Quiet()
    with Session(spec, workers, need_modes, scheduler) as session:
        notes = list(session.notes)
        session.progress = progress
        sets, nominal_points = _sample_sets(session, progress, skip_failed_samples, notes)
        nominal = session.models(nominal_points)[0] if need_modes else None
        if nominal is not None:
            notes.append(modes_note(session.route, nominal, spec.energy))
        problems, starts = _problems(session, sets["design"], nominal, progress, notes)
        designs = _designs(session, problems, starts, sets["validation"], progress, checkpoint)
        study = _validated(session, designs, baselines(spec, nominal), sets, nominal,
                           nominal_points, progress, notes)
    study.elapsed = time.perf_counter() - started
    return study


def _sample_sets(session: Session, progress: Phases, skip_failed_samples: bool,
                 notes: list[str]) -> tuple[dict[str, SampleSet], Samples]:
    """The design and validation sample sets (by name) with their models and settle windows
    (without the samples where the FMU fails, noted, with ``skip_failed_samples``), and the
    nominal sample; the phase "linearizing samples" begun with its total."""
    spec = session.spec
    design_points, validation_points = design_samples(spec), validation_samples(spec)
    nominal_points = nominal_samples(spec)
    progress.phase("linearizing samples", 2 * skip_failed_samples + session.linearizations(
        design_points, validation_points, nominal_points,
        windows=(design_points, validation_points)) + 1)
    if skip_failed_samples:
        design_points, dropped = _drop_failed(session, design_points, "design")
        progress.step("probing design samples")
        validation_points, more = _drop_failed(session, validation_points, "validation")
        progress.step("probing validation samples")
        notes += dropped + more
    design = session.sample_set("design", design_points)
    validation = session.sample_set("validation", validation_points)
    check_direct(spec, design.windows)
    return {"design": design, "validation": validation}, nominal_points


def _problems(session: Session, design: SampleSet, nominal: SampleModel | None,
              progress: Phases, notes: list[str]) -> tuple[dict[str, Problem],
                                                           dict[str, list[tuple[str, Shaper]]]]:
    """method_problems, the linearity check ending the linearizing phase, its note kept."""
    problems, starts, note = method_problems(session, design, nominal)
    progress.finish("linearity check")
    notes.append(note)
    return problems, starts


def method_problems(session: Session, design: SampleSet, nominal: SampleModel | None
                    ) -> tuple[dict[str, Problem], dict[str, list[tuple[str, Shaper]]], str]:
    """Each method's minimax problem over the design samples (Eq. 18) at the session's spec
    (its T, move and filter), judged by superposition where the linearity check allows, its
    starts (drawn method after method from a generator seeded with the spec's seed), and the
    note saying what the linearity check found."""
    spec = session.spec
    filt = Filter(spec.impulses, spec.final_time, spec.amplitude_bounds, spec.min_spacing)
    superpose, correct, note = linearity(session, design.samples, filt, nominal)
    rng = np.random.default_rng(spec.seed)
    problems, starts = {}, {}
    for method in spec.methods:
        problems[method] = Problem(method, filt, tuple(design.samples),
                                   design.samples.weights, _tuple(design.models),
                                   stop_time=spec.final_time,
                                   max_iterations=spec.max_iterations,
                                   tolerance=spec.optimizer_tolerance,
                                   superposition=superpose,
                                   corrected=correct and (method == "direct" or (
                                       method in MODAL_METHODS
                                       and design.models is not None)),
                                   windows=design_windows(method, design.windows,
                                                          session.route),
                                   time_grid=session.time_grid)
        starts[method] = design_starts(spec, filt, nominal, rng)
    return problems, starts, note


def _designs(session: Session, problems: dict[str, Problem],
             starts: dict[str, list[tuple[str, Shaper]]], validation: SampleSet,
             progress: Phases, checkpoint: Checkpoint | None) -> dict[str, DesignResult]:
    """The phase "designing": design_methods with its total known up front."""
    progress.phase("designing", design_steps(problems, starts), unit="start")
    designs = design_methods(session, problems, starts, validation, progress, checkpoint)
    progress.finish("no more exchange rounds needed")
    return designs


def design_steps(problems: dict[str, Problem], starts: dict[str, list[tuple[str, Shaper]]]) -> int:
    """The most starts design_methods may run for ``problems``: every start, direct's seeded
    ones, and one per design and exchange round (with the rounds' validation costs)."""
    return (sum(len(s) for s in starts.values()) + len(seed_starts(list(problems)))
            + REFINE_ROUNDS * (1 + len(problems)))


def design_methods(session: Session, problems: dict[str, Problem],
                   starts: dict[str, list[tuple[str, Shaper]]], validation: SampleSet,
                   progress: Phases | None = None, checkpoint: Checkpoint | None = None,
                   rounds: int = REFINE_ROUNDS) -> dict[str, DesignResult]:
    """Every start of every method, direct seeded from the others' designs, up to ``rounds``
    exchange rounds on the validation set; each design without its negligible impulses. What ``cosim design``
    makes of a manoeuvre, and ``cosim table`` of each of its entries."""
    designs = session.design(problems, starts, progress, checkpoint)
    designs = seed_direct(session, problems, designs, progress, checkpoint)
    designs = refine(session, problems, designs, validation, progress, checkpoint, rounds)
    return {m: dataclasses.replace(d, shaper=d.shaper.without_negligible())
            for m, d in designs.items()}


def _validated(session: Session, designs: dict[str, DesignResult],
               others: list[tuple[str, str, Shaper]], sets: dict[str, SampleSet],
               nominal: SampleModel | None, nominal_points: Samples, progress: Phases,
               notes: list[str]) -> StudyResult:
    """The phase "validating": the designs and the ``others`` (baselines) on both sample sets,
    their nominal responses and settle windows, the designs at the spec's cycle time and, for a
    loop cosim closes, the actuator's demand; the study's result."""
    spec = session.spec
    labelled = [(m, "designed", d.shaper) for m, d in designs.items()] + others
    progress.phase("validating", 5 + (spec.cycle_time is not None)
                   + (spec.controller is not None), unit="set")
    evaluations = {}
    for sample_set in sets.values():
        evaluations[sample_set.name] = session.evaluate(labelled, sample_set, spec.methods)
        progress.step(f"{len(labelled)} shapers on the {sample_set.name} samples")
    validation = sets["validation"]
    notes += worst_cases(session, labelled, evaluations["validation"], validation)
    progress.step("worst cases between the validation samples")
    [nominal_window] = session.windows(nominal_points)
    responses = session.responses(labelled, spec.nominal, nominal_window)
    progress.step("nominal responses")
    after = session.after_T(labelled, spec.nominal, nominal_window,
                            evaluations["validation"], validation,
                            {label: e.worst["residual"].parameters
                             for label, e in evaluations["validation"].items()
                             if "residual" in e.worst})
    progress.step("settle windows at the nominal and worst samples")
    at_cycle = at_cycle_time(session, designs, validation)
    actuator, coupling = {}, None
    if spec.controller is not None:
        actuator, coupling = demand.measure_demands(session, labelled, evaluations["validation"],
                                                    validation.samples)
        notes += [demand.short_note(label, d) for label, d in actuator.items()
                  if d.short_of_reference]
        progress.step("actuator demand")
    progress.finish(f"at the cycle time {spec.cycle_time:g} s" if at_cycle else None)
    progress.close()
    study = StudyResult(spec, sets, designs, evaluations, responses, nominal,
                        output_names=[v.name for v in session.plant.outputs],
                        input_name=session.plant.input.name, notes=notes, at_cycle=at_cycle,
                        actuator=actuator, coupling=coupling, after=after,
                        interface=session.interface, interface_reason=session.interface_reason)
    study.runs = session.evaluator.runs + sum(d.runs for d in designs.values())
    return study


def worst_cases(session: Session, labelled: list[tuple[str, str, Shaper]],
                evaluations: dict[str, ShaperEvaluation], sample_set: SampleSet) -> list[str]:
    """Each shaper's worst residual after T and worst index F at T searched for between the
    samples of ``sample_set`` (cosim.study.worst), kept in its evaluation's ``worst``: the
    worst a report states is then the box's, not the grid's. Returns notes on points the
    search left out because the FMU fails there."""
    values = {}
    for label, _, _ in labelled:
        e = evaluations[label]
        values[(label, "performance")] = np.asarray(e.performance, dtype=float)
        if e.residual is not None and np.any(np.isfinite(e.residual)):
            values[(label, "residual")] = np.asarray(e.residual, dtype=float)
    notes: list[str] = []
    found = _search(session, labelled, values, sample_set.samples, (), notes)
    for (label, quantity), worst in found.items():
        evaluations[label].worst[quantity] = worst
    return notes


def _search(session: Session, labelled: list[tuple[str, str, Shaper]],
            values: dict[tuple[str, str], np.ndarray], samples: Samples,
            methods: tuple[str, ...], notes: list[str] | None = None
            ) -> dict[tuple[str, str], Worst]:
    """refine_worst over ``values`` keyed (label, quantity): "performance", "residual" or a
    design method's weighted cost; each round runs each shaper at its keys' points, the
    residual's and the costs' with their settle windows and modes, the index's to T alone. A
    point where the FMU fails counts as no value (the search goes on without it), noted in
    ``notes`` once per point."""
    spec = session.spec
    low = np.array([p.low for p in spec.uncertain], dtype=float)
    high = np.array([p.high for p in spec.uncertain], dtype=float)
    shapers = {label: (label, role, shaper) for label, role, shaper in labelled}
    reference = log_densities(spec.uncertain, samples.values).max()
    failed: dict[tuple, str] = {}

    def at(label: str, points: np.ndarray, plain: bool) -> ShaperEvaluation:
        weights = np.exp(log_densities(spec.uncertain, points) - reference)
        where = Samples(samples.names, points, weights)
        if plain:
            refined = SampleSet("refined", where, None, None)
        else:
            refined = SampleSet("refined", where, session.models(where) if methods else None,
                                session.windows(where))
        return session.evaluate([shapers[label]], refined, methods)[label]

    def evaluate(asked: dict[tuple[str, str], np.ndarray]) -> dict[tuple[str, str], np.ndarray]:
        out = {}
        for label in dict.fromkeys(label for label, _ in asked):
            keys = [key for key in asked if key[0] == label]
            for plain in (True, False):  # F at T alone, then with windows (and modes)
                group = [key for key in keys if (key[1] == "performance") == plain]
                if not group:
                    continue
                points = np.concatenate([asked[key] for key in group])
                rows = _rows_of(lambda p, label=label, plain=plain: at(label, p, plain), points, failed)
                start = 0
                for key in group:
                    n = len(asked[key])
                    quantity = key[1]
                    block = rows[start:start + n]
                    if quantity == "performance":
                        v = [np.nan if r is None else r.performance[0] for r in block]
                    elif quantity == "residual":
                        v = [np.nan if r is None else r.residual[0] for r in block]
                    else:
                        weights = np.exp(log_densities(spec.uncertain, asked[key]) - reference)
                        v = [np.nan if r is None else w * r.costs[quantity][0]
                             for r, w in zip(block, weights)]
                    out[key] = np.asarray(v, dtype=float)
                    start += n
        return out

    progress, session.progress = getattr(session, "progress", None), None  # ticks of no phase
    try:
        found = refine_worst(evaluate, values, samples, low, high)
    finally:
        session.progress = progress
    if notes is not None:
        notes += [f"the search for the worst case between the samples left out "
                  f"{_assignments(dict(zip(samples.names, point)))}: {why}"
                  for point, why in failed.items()]
    return found


def _rows_of(run: Callable, points: np.ndarray, failed: dict[tuple, str]) -> list:
    """``run(points)`` split into one evaluation per point (None where the FMU fails there,
    the failure kept in ``failed``): all the points in one batch, or, when that fails, each
    alone."""
    try:
        e = run(points)
        return [_one(e, j) for j in range(len(points))]
    except SimulationFailed:
        pass
    rows = []
    for point in points:
        try:
            rows.append(_one(run(point[None, :]), 0))
        except SimulationFailed as failure:
            failed.setdefault(tuple(float(x) for x in point), str(failure))
            rows.append(None)
    return rows


def _one(e: ShaperEvaluation, j: int) -> ShaperEvaluation:
    """Sample j of an evaluation, as an evaluation of one sample."""
    pick = slice(j, j + 1)
    return dataclasses.replace(
        e, performance=np.asarray(e.performance)[pick],
        residual=None if e.residual is None else np.asarray(e.residual)[pick],
        settling_time=None if e.settling_time is None else np.asarray(e.settling_time)[pick],
        costs={m: np.asarray(c)[pick] for m, c in e.costs.items()}, worst={})


def at_cycle_time(session: Session, designs: dict[str, DesignResult],
                  validation: SampleSet) -> dict[str, tuple]:
    """Each design rounded to the spec's controller cycle (cosim.shapers.export.round_to_cycles) and
    evaluated on the validation samples: what the machine gets when it runs the filter."""
    cycle_time = session.spec.cycle_time
    if cycle_time is None:
        return {}
    from cosim.shapers.export import round_to_cycles

    rounded = {m: round_to_cycles(d.shaper, cycle_time) for m, d in designs.items()}
    labelled = [(m, "rounded", r.shaper) for m, r in rounded.items()]
    evaluations = session.evaluate(labelled, validation, ())
    return {m: (rounded[m], evaluations[m]) for m in rounded}


def seed_starts(methods) -> list[str]:
    """The methods whose designs ``direct`` starts from once more (seed_direct)."""
    return [m for m in methods if m != "direct"] if "direct" in methods else []


def seed_direct(session: Session, problems: dict[str, Problem], designs: dict[str, DesignResult],
                progress=None, checkpoint: Checkpoint | None = None) -> dict[str, DesignResult]:
    """``direct`` solved once more from each of the other methods' designs, the best start
    kept. Its minimax of the residual after T has many local minima (the lobes of several
    modes at several samples trade against each other), and a design that keeps every mode's
    residual energy low at T, such as the modal one, is often in a better basin than the
    classic and random starts."""
    others = [(f"from {m}", designs[m].shaper) for m in seed_starts(list(designs))]
    if not others:
        return designs
    seeded = session.design({"direct": problems["direct"]}, {"direct": others}, progress,
                            checkpoint, "seeded")["direct"]
    first = designs["direct"]
    best = best_of("direct", first.starts + seeded.starts)
    return {**designs, "direct": best}


def refine(session: Session, problems: dict[str, Problem], designs: dict[str, DesignResult],
           validation: SampleSet, progress=None, checkpoint: Checkpoint | None = None,
           rounds: int = REFINE_ROUNDS) -> dict[str, DesignResult]:
    """Exchange rounds (after Remez): where a design's cost on the finer validation set exceeds
    its worst cost on the design samples, the worst of those validation samples join the design
    samples and the design is solved again from where it ended. The minimax over a few samples
    otherwise tends to leave its worst case between them."""
    weights = validation.samples.weights
    for round_ in range(rounds):
        labelled = [(m, "designed", d.shaper) for m, d in designs.items()]
        costs = session.evaluate(labelled, validation, tuple(designs))
        if progress:
            progress(f"exchange {round_ + 1}: validation costs")
        again, starts, added = {}, {}, {}
        weighted = {m: weights * costs[m].costs[m] for m in designs}
        searched = _search(session, labelled, {(m, m): weighted[m] for m in designs
                                               if weighted[m].max() > designs[m].worst
                                               * (1 + REFINE_TOLERANCE)},
                           validation.samples, tuple(designs))
        for method, design in designs.items():
            over = [j for j in np.argsort(-weighted[method])[:REFINE_SAMPLES]
                    if weighted[method][j] > design.worst * (1 + REFINE_TOLERANCE)]
            if not over:
                if progress:
                    progress(f"exchange {round_ + 1}: {method} holds")
                continue
            worst = searched.get((method, method))
            between = worst is not None and worst.value > worst.sampled * (1 + REFINE_TOLERANCE)
            again[method] = _with_samples(session, problems[method], validation, over,
                                          worst.parameters if between else None)
            starts[method] = [("refined", design.shaper)]
            added[method] = [validation.samples.parameters(j) for j in over] + (
                [worst.parameters] if between else [])
        if not again:
            break
        problems = {**problems, **again}
        redone = session.design(again, starts, progress, checkpoint, f"exchange {round_ + 1}")
        for method, result in redone.items():
            designs[method] = result.after(designs[method], added[method])
    return designs


def _with_samples(session: Session, problem: Problem, validation: SampleSet, over: list[int],
                  between: dict[str, float] | None) -> Problem:
    """``problem`` with validation samples ``over`` added, and the worst point ``between`` them
    that the search found (its model and window already made by the search, so cached)."""
    samples = [validation.samples.parameters(j) for j in over]
    weights = [validation.samples.weights[j] for j in over]
    models = [validation.models[j] for j in over] if problem.models is not None else None
    windows = [validation.windows[j] for j in over] if problem.windows is not None else None
    if between is not None:
        found = Samples(validation.samples.names, np.array([list(between.values())]), np.ones(1))
        reference = log_densities(session.spec.uncertain, validation.samples.values).max()
        samples.append(between)
        weights.append(float(np.exp(log_densities(session.spec.uncertain, found.values)[0]
                                    - reference)))
        if models is not None:
            models += session.models(found)
        if windows is not None:
            windows += session.windows(found)
    return dataclasses.replace(
        problem, samples=problem.samples + tuple(samples),
        weights=np.concatenate([problem.weights, weights]),
        models=None if models is None else problem.models + tuple(models),
        windows=None if windows is None else problem.windows + tuple(windows))


def linearity(session: Session, samples: Samples, filt: Filter,
              nominal: SampleModel | None) -> tuple[bool, bool, str]:
    """Whether the design may judge candidates by superposition, or else guide its search by
    superposition corrected to the co-simulation (cosim.robust.corrected: a nearly linear
    plant), and a note saying what the linearity check found: co-simulated and superposed final
    states of a few seeded random shapers (and the classic starts) at the first, middle and
    last design sample."""
    spec = session.spec
    if spec.superposition == "off":
        return False, False, "candidates co-simulated (superposition is off in the spec)"
    if session.route == "identified":
        return False, False, ("candidates co-simulated: with identified modes the modal cost is "
                              "fitted to each run's output after T")
    if "ModelExchange" not in session.plant.kinds:
        return False, False, ("candidates co-simulated (superposition needs Model Exchange to "
                              "read the outputs at a superposed state)")
    rng = np.random.default_rng(12345)
    shapers = [filt.shaper(filt.random_start(rng)) for _ in range(4)]
    if nominal is not None:
        shapers += [s for _, s in classic_starts(filt, nominal)[:2]]
    points = tuple(samples.parameters(j) for j in sorted({0, len(samples) // 2, len(samples) - 1}))
    [discrepancy] = session.executor.run_tasks(
        [(linearity_task, (session.setup, points, shapers, spec.final_time))])
    if discrepancy <= LINEARITY_TOLERANCE:
        return True, False, (f"candidates judged by superposition of each sample's "
                             f"co-simulated step response: the linearity check passed "
                             f"(co-simulated and superposed final states agree to "
                             f"{discrepancy:.1e} of the step's largest change over "
                             f"{len(shapers)} shapers at {len(points)} samples); every design "
                             "and evaluation shown here was co-simulated in full")
    found = (f"co-simulated and superposed final states differ by {discrepancy:.2g} of the "
             f"step's largest change, more than {LINEARITY_TOLERANCE:g}")
    if discrepancy <= CORRECTION_LIMIT and session.time_grid is None:
        return False, True, (f"candidates co-simulated: the plant is not linear enough for "
                             f"superposition ({found}); the designs search on superposition "
                             "corrected to first order by co-simulation at each of their "
                             "points, every cost co-simulated")
    return False, False, (f"candidates co-simulated: the plant is not linear enough for "
                          f"superposition ({found})")


def modes_note(route: str, nominal: SampleModel, energy: str | None) -> str:
    """Which route gave the samples' modes, and at the nominal sample the identified frequencies
    against the linearized ones where both exist."""
    if route == "identified":
        modes = nominal.output_modes
        text = ("modes identified at each sample from co-simulated steps about the final "
                "reference's equilibrium (python-control's eigensys_realization); the modal "
                "cost is fitted to each run's output after T (Eq. 28 from each mode's residual "
                "amplitude)")
        shown = ", ".join(f"{w:.6g}" for w in modes.frequencies)
        text += f"; nominal frequencies identified [rad/s]: {shown}"
        if nominal.linearized is not None:
            linear = nominal.linearized.frequencies
            text += f"; linearized: {', '.join(f'{w:.6g}' for w in linear)}"
            if len(linear) == len(modes.frequencies):
                gap = float(np.max(np.abs(modes.frequencies - linear) / linear))
                text += f" (largest relative difference {gap:.1e})"
        return text
    if nominal.modes is not None:
        return (f"modes from each sample's linearization, mass-normalised with M and K from the "
                f"energy output {energy} (Eqs. 19-22)")
    return ("modes from each sample's linearization's A and C (no energy output): the modal "
            "cost from each mode's residual amplitude in the output (Eq. 28 without M)")


def _drop_failed(session: Session, samples: Samples, name: str) -> tuple[Samples, list[str]]:
    """``samples`` without those where the FMU fails, and a note for each dropped one."""
    failed = session.probe(samples)
    if session.route == "identified":
        failed.update(session.identification_failures(samples, skip=set(failed)))
    if len(failed) == len(samples):
        raise SimulationFailed(f"the FMU fails at every {name} sample, e.g. "
                               f"{next(iter(failed.values()))}")
    keep = [j for j in range(len(samples)) if j not in failed]
    kept = Samples(samples.names, samples.values[keep], samples.weights[keep])
    notes = [f"dropped {name} sample {_assignments(samples.parameters(j))}: {failed[j]}"
             for j in sorted(failed)]
    return kept, notes


def _assignments(parameters: dict[str, float]) -> str:
    return ", ".join(f"{k} = {v:g}" for k, v in parameters.items())


def _tuple(models):
    return None if models is None else tuple(models)
