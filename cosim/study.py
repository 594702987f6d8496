"""A whole study of one spec: the samples and their linear models, the minimax design of every
method the spec asks for, and the evaluation of every shaper (designed ones and baselines) on
the design samples and on the finer validation set. The command line and the report are shells
over this; it writes nothing.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import sys
import time
from collections.abc import Callable
from concurrent.futures import Executor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim import classic, demand, workload
from cosim.closedloop import ClosedLoop, loop_interface
from cosim.costs import (
    MODAL_METHODS,
    CostModel,
    SampleModel,
    identified_model_task,
    identified_or_failure_task,
    sample_model_task,
)
from cosim.demand import ActuatorDemand, Coupling
from cosim.errors import BadInput, SimulationFailed
from cosim.evaluation import (
    LINEARITY_TOLERANCE,
    Evaluator,
    Job,
    RunSetup,
    linearity_task,
    probe_task,
    trajectory_task,
    window_trajectory_task,
)
from cosim.executors import make_executor
from cosim.files import read_json, shown, write_atomically
from cosim.identify import window_for_modes
from cosim.minimax import DesignResult, Filter, Problem, StartResult, best_of, start_task
from cosim.plant import Plant
from cosim.progress import Phases, Quiet
from cosim.sampling import Samples, design_samples, nominal_samples, validation_samples
from cosim.settle import RESIDUAL, SETTLING_TIME, Window, settle_model_task, window_for
from cosim.shaper import Shaper, read_shaper
from cosim.spec import MASS_METHODS, Spec, check_against, modes_route
from cosim.threads import one_thread

# Exchange rounds: at most this many, adding at most this many validation samples each, where
# the validation cost exceeds the design's worst by more than this fraction.
REFINE_ROUNDS = 2
REFINE_SAMPLES = 3
REFINE_TOLERANCE = 1e-6
# Points of the nominal responses' trajectories (Figs. 7, 14), over the run and its window.
RESPONSE_POINTS = 1201


@dataclass
class Evaluation:
    """One shaper over one set of samples: the performance index at the final time and, where
    the samples have modes, each design method's cost."""

    label: str
    role: str  # "designed", "baseline" or "given"
    shaper: Shaper
    stop_time: float
    performance: np.ndarray
    costs: dict[str, np.ndarray] = field(default_factory=dict)
    residual: np.ndarray | None = None  # peak |y - y_f| over each sample's settle window
    settling_time: np.ndarray | None = None  # seconds after T into the settle band (inf: not)

    def summary(self, values: np.ndarray | None = None) -> dict[str, float]:
        values = self.performance if values is None else values
        q1, median, q3 = np.percentile(values, [25, 50, 75])
        return {"max": float(np.max(values)), "mean": float(np.mean(values)),
                "median": float(median), "q1": float(q1), "q3": float(q3),
                "min": float(np.min(values))}


@dataclass
class SampleSet:
    name: str  # "design" or "validation"
    samples: Samples
    models: list[SampleModel] | None  # None where the methods need no modes
    windows: list[Window] | None = None  # each sample's settle window after T


@dataclass
class Study:
    spec: Spec
    sets: dict[str, SampleSet]
    designs: dict[str, DesignResult]
    evaluations: dict[str, dict[str, Evaluation]]  # set name -> label -> evaluation
    responses: dict[str, np.ndarray]  # label -> trajectory at the nominal parameters
    nominal: SampleModel | None
    output_names: list[str]
    input_name: str
    elapsed: float = 0.0
    runs: int = 0
    notes: list[str] = field(default_factory=list)
    # a loop cosim closes (cosim.demand): label -> the actuator at the worst validation sample
    actuator: dict[str, ActuatorDemand] = field(default_factory=dict)
    coupling: Coupling | None = None  # the Co-Simulation coupling error, where the loop has one
    # at the spec's [manoeuvre] cycle_time: method -> (the design rounded to whole cycles, its
    # evaluation on the validation samples)
    at_cycle: dict[str, tuple] = field(default_factory=dict)
    # label -> {"nominal" | "worst": (parameters, times after the stop time, y - y_f)}: the
    # settle window at the nominal parameters and at the shaper's worst validation sample
    after: dict[str, dict[str, tuple]] = field(default_factory=dict)

    def shapers(self) -> dict[str, Evaluation]:
        return self.evaluations["design"]


class Session:
    """An opened spec: checked against its FMU, an executor running, samples' models cached.

    The FMU's code runs only in the executor's workers; this process reads the FMU's
    description and directs the work."""

    def __init__(self, spec: Spec, workers: int | None = None, need_modes: bool = True,
                 scheduler: str | None = None, executor: tuple[Executor, int] | None = None,
                 samples: int | None = None, shapers: int | None = None,
                 methods: tuple[str, ...] | None = None):
        """``executor``: an (executor, capacity) pair to share, which this session then neither
        makes nor shuts down; otherwise one is made from ``workers`` (capped to the work,
        cosim.workload.useful_workers) or ``scheduler``. ``samples`` and ``shapers``: the
        largest sample set and the number of shapers it will evaluate (default: the spec's
        design), whose memory is checked against ``[execution] max_memory`` before any work.
        ``methods``: those whose needs the plant is checked for (default: the spec's where
        modes are needed, else direct alone)."""
        self.spec = spec
        interface = loop_interface(spec.fmu, spec.interface) if spec.controller else spec.interface
        self.plant = Plant(spec.fmu, interface=interface, tolerance=spec.tolerance,
                           input=spec.input)
        # what this process computes (costs, exchange rounds) on one BLAS thread, as the
        # workers do (cosim.threads); restored on close
        self._threads = one_thread()
        self.executor = None
        self._owns_executor = executor is None
        self.notes: list[str] = []
        try:
            if methods is None:
                methods = spec.methods if need_modes else ("direct",)
            check_against(spec, self.plant, methods)
            self.route = modes_route(spec, self.plant)
            if spec.controller is not None:
                self.plant = ClosedLoop(self.plant, spec.controller, spec.energy, owns=True)
            self.need_modes = need_modes
            self._check_memory(samples, shapers)
            if executor is None and not scheduler:
                workers = self._useful_workers(workers or spec.workers)
            self.setup = RunSetup.from_file(spec.fmu, interface=interface,
                                            tolerance=spec.tolerance,
                                            parameters=dict(spec.parameters),
                                            initial=spec.initial, final=spec.final,
                                            time_limit=spec.time_limit,
                                            input=spec.input, controller=spec.controller,
                                            energy=spec.energy)
            self.executor, self.capacity = executor or make_executor(workers or spec.workers,
                                                                     scheduler)
            self.evaluator = Evaluator(self.setup, self.executor, self.capacity)
        except BaseException:
            self.close()
            raise
        self._models: dict[tuple, SampleModel] = {}
        self._windows: dict[tuple, Window] = {}

    def _check_memory(self, samples: int | None, shapers: int | None) -> None:
        spec = self.spec
        if samples is None:
            samples = max(workload.points(spec.sampling, spec.samples, len(spec.uncertain)),
                          _validation_points(spec))
        if shapers is None:
            shapers = len(spec.methods) + len(spec.baselines) + 4  # step, zv, zvd, ei
        states = len(self.plant.states)
        quantities = states + len(self.plant.outputs)
        need = workload.memory_bytes(samples, shapers, quantities, states, self.need_modes)
        if need > spec.max_memory * 2**20:
            raise BadInput(f"{shown(spec.path)}: [execution] max_memory: {workload.largest(samples)} "
                           f"samples x {shapers} shapers of {self.plant.name} ({quantities} "
                           f"outputs and states) need about {workload.mebibytes(need)}, more "
                           f"than max_memory = {spec.max_memory:,} MiB; use fewer samples, or "
                           "raise max_memory to run it anyway")

    def _useful_workers(self, requested: int) -> int:
        """``requested`` capped to the largest batch of tasks the design sends at once: its
        starts, or the samples it linearizes."""
        spec = self.spec
        tasks = max(spec.starts * len(spec.methods),
                    _validation_points(spec) if self.need_modes else 1)
        workers = workload.useful_workers(requested, tasks)
        if workers < requested:
            self.notes.append(f"{workers} worker processes, not the {requested} asked for: "
                              f"more would find no work (at most {tasks} tasks at once) or "
                              "no CPU of their own")
        return workers

    def models(self, samples: Samples) -> list[SampleModel] | None:
        """Each sample's modes, linearized or identified once per parameter point (in the
        workers) and remembered; None where no method needs them."""
        return self._modes_of(samples) if self.need_modes else None

    def _modes_of(self, samples: Samples) -> list[SampleModel]:
        keys = [tuple(sorted(p.items())) for p in samples]
        missing = list(dict.fromkeys(key for key in keys if key not in self._models))
        if self.route == "identified":
            calls = [(identified_model_task, (self.setup, dict(key), self.spec.output,
                                              self.spec.final_time)) for key in missing]
        else:
            calls = [(sample_model_task, (self.setup, dict(key), self.spec.output))
                     for key in missing]
        models = self.executor.run_tasks(calls, self._tick("modes"))
        self._models.update(zip(missing, models))
        return [self._models[key] for key in keys]

    def windows(self, samples: Samples) -> list[Window]:
        """Each sample's settle window after T (cosim.settle), from its linearization about the
        final equilibrium where the FMU has Model Exchange (made once per parameter point, in
        the workers), else from the spec's settle_window alone."""
        spec = self.spec
        band = spec.settle_band * abs(spec.final - spec.initial)
        keys = [tuple(sorted(p.items())) for p in samples]
        missing = list(dict.fromkeys(key for key in keys if key not in self._windows))
        if self.route == "identified":
            # the identified modes size the window (and the modal cost is fitted over it)
            for key, model in zip(keys, self._modes_of(samples)):
                if key in missing:
                    self._windows[key] = window_for_modes(model.output_modes, spec.output, band,
                                                          spec.settle_window, model.output_final)
            return [self._windows[key] for key in keys]
        if "ModelExchange" in self.plant.kinds:
            models = self.executor.run_tasks([(settle_model_task, (self.setup, dict(key),
                                                                   spec.output))
                                              for key in missing], self._tick("settle windows"))
        else:
            models = [None] * len(missing)
        for key, model in zip(missing, models):
            try:
                self._windows[key] = window_for(model, spec.output, band, spec.settle_window)
            except BadInput as error:
                raise BadInput(f"{spec.path}: {error}") from None
        return [self._windows[key] for key in keys]

    def available(self, methods: tuple[str, ...]) -> tuple[str, ...]:
        """``methods`` without those this plant cannot give: energy and observability need M,
        from an energy output through a linearization."""
        if self.spec.energy is None or self.route == "identified":
            return tuple(m for m in methods if m not in MASS_METHODS)
        return methods

    def identification_failures(self, samples: Samples, skip: set[int]) -> dict[int, str]:
        """Identify the samples' modes, one task each, remembering those that succeed; the
        samples (other than ``skip``) whose identification failed, with its message."""
        todo = [j for j in range(len(samples)) if j not in skip
                and tuple(sorted(samples.parameters(j).items())) not in self._models]
        outcomes = self.executor.run_tasks([
            (identified_or_failure_task, (self.setup, samples.parameters(j), self.spec.output,
                                          self.spec.final_time)) for j in todo])
        failed = {}
        for j, outcome in zip(todo, outcomes):
            if isinstance(outcome, str):
                failed[j] = outcome
            else:
                self._models[tuple(sorted(samples.parameters(j).items()))] = outcome
        return failed

    def linearizations(self, *sets: Samples, windows: tuple[Samples, ...] = ()) -> int:
        """How many linearization tasks ``models`` of ``sets`` and ``windows`` of ``windows``
        will send out: one per parameter point not yet done (the phase's total, up front)."""
        def points(groups):
            return {tuple(sorted(p.items())) for samples in groups for p in samples}

        count = len(points(sets) - set(self._models)) if self.need_modes else 0
        if "ModelExchange" in self.plant.kinds:
            count += len(points(windows) - set(self._windows))
        return count

    def _tick(self, what: str):
        """A run_tasks callback advancing ``self.progress`` (a cosim.progress.Phases) by one."""
        progress = getattr(self, "progress", None)
        if progress is None:
            return None
        return lambda i, result: progress.step(what)

    def sample_set(self, name: str, samples: Samples) -> SampleSet:
        return SampleSet(name, samples, self.models(samples), self.windows(samples))

    def cost_model(self, models: list[SampleModel] | None) -> CostModel:
        return CostModel(self.evaluator.names, models, self.spec.performance, self.spec.final)

    def stop_time(self, shaper: Shaper) -> float:
        """Read at the manoeuvre's final time T, or at a shaper's last impulse if that is later."""
        return max(self.spec.final_time, shaper.final_time)

    def evaluate(self, labelled: list[tuple[str, str, Shaper]], sample_set: SampleSet,
                 methods: tuple[str, ...]) -> dict[str, Evaluation]:
        shapers = [s for _, _, s in labelled]
        stops = [self.stop_time(s) for s in shapers]
        values = self.evaluator.final_values(shapers, list(sample_set.samples), stops,
                                             sample_set.windows)
        model = self.cost_model(sample_set.models)
        performance = model.performance_values(values)
        residual = values[..., self.evaluator.index(RESIDUAL)]
        settling = values[..., self.evaluator.index(SETTLING_TIME)]
        costs = {m: model.costs(values, m) for m in methods
                 if m == "direct" or sample_set.models is not None}
        return {
            label: Evaluation(label, role, shaper, stop, performance[c],
                              {m: v[c] for m, v in costs.items()}, residual[c], settling[c])
            for c, ((label, role, shaper), stop) in enumerate(zip(labelled, stops))
        }

    def responses(self, labelled: list[tuple[str, str, Shaper]], parameters: dict[str, float],
                  window: Window) -> dict[str, np.ndarray]:
        """Each shaper's trajectory at ``parameters``, run on over ``window`` past its end."""
        trajectories = self.executor.run_tasks([
            (trajectory_task, (self.setup, shaper, parameters,
                               self.stop_time(shaper) + window.duration, RESPONSE_POINTS))
            for _, _, shaper in labelled])
        return {label: t for (label, _, _), t in zip(labelled, trajectories)}

    def after_T(self, labelled: list[tuple[str, str, Shaper]], nominal: dict[str, float],
                window: Window, evaluations: dict[str, Evaluation],
                sample_set: SampleSet) -> dict[str, dict[str, tuple]]:
        """Each shaper's y - y_f over the settle window after its stop time, at ``nominal``
        and at its worst sample of ``sample_set`` by residual: label -> {"nominal": ...,
        "worst": ...}, each (parameters, times after the stop, y - y_f)."""
        calls, where = [], []
        for label, _, shaper in labelled:
            j = int(np.argmax(evaluations[label].residual))
            for kind, parameters, w in (("nominal", nominal, window),
                                        ("worst", sample_set.samples.parameters(j),
                                         sample_set.windows[j])):
                calls.append((window_trajectory_task, (self.setup, shaper, parameters,
                                                       self.stop_time(shaper), w)))
                where.append((label, kind, parameters))
        found: dict[str, dict[str, tuple]] = {}
        for (label, kind, parameters), (times, values) in zip(where,
                                                              self.executor.run_tasks(calls)):
            found.setdefault(label, {})[kind] = (parameters, times, values)
        return found

    def design(self, problems: dict[str, Problem], starts: dict[str, list[tuple[str, Shaper]]],
               progress: Callable[..., None] | None = None, checkpoint: Checkpoint | None = None,
               stage: str = "design") -> dict[str, DesignResult]:
        """Every start of every method, one task each, all at once; the best start per method.
        Starts the checkpoint already holds are taken from it; each finished one is added."""
        if progress:
            progress(None, more=sum(len(starts[m]) for m in problems))
        order = [(method, label, shaper) for method in problems
                 for label, shaper in starts[method]]
        keys = [f"{stage}/{method}/{label}" for method, label, _ in order]
        results = {i: checkpoint.get(key) for i, key in enumerate(keys)} if checkpoint else {}
        results = {i: r for i, r in results.items() if r is not None}
        todo = [i for i in range(len(order)) if i not in results]
        for i in results:
            if progress:
                progress(order[i][0])

        def done(j, result):
            i = todo[j]
            if checkpoint:
                checkpoint.put(keys[i], result)
            if progress:
                progress(order[i][0])

        calls = [(start_task, (self.setup, problems[order[i][0]], order[i][1], order[i][2]))
                 for i in todo]
        results.update(zip(todo, self.executor.run_tasks(calls, done)))
        return {method: best_of(method, [results[i] for i, (m, _, _) in enumerate(order)
                                         if m == method])
                for method in problems}

    def probe(self, samples: Samples) -> dict[int, str]:
        """Run the unshaped step at every sample, one sample per job; the samples where the FMU
        reports an error or non-finite values, with its message."""
        stop = self.spec.final_time
        jobs = [[Job(p, (1.0,), (0.0,), stop)] for p in samples]
        outcomes = self.executor.run_tasks([(probe_task, (self.setup, job)) for job in jobs])
        return {j: message for j, message in enumerate(outcomes) if message is not None}

    def close(self) -> None:
        if self.executor is not None and self._owns_executor:
            self.executor.shutdown(wait=True, cancel_futures=True)
        self.executor = None
        self.plant.close()
        self._threads.restore_original_limits()

    def __enter__(self) -> Session:
        return self

    def __exit__(self, kind, *exc) -> None:
        if kind is not None and self.executor is not None and self._owns_executor:
            terminate = getattr(self.executor, "terminate", None)
            if terminate:  # interrupted or failed: do not wait for the workers' current tasks
                terminate()
        self.close()


class Checkpoint:
    """The finished optimizer starts of a design, in a JSON file rewritten whole after each
    one, so that an interrupted design can resume where it stopped (``--resume``). Tied to the
    spec's text and the FMU's bytes: a checkpoint of anything else is refused."""

    def __init__(self, path: Path, spec: Spec, resume: bool):
        self.path = Path(path)
        self.spec = str(spec.path.resolve())
        self.digest = self.digest_of(spec)
        self.done: dict[str, dict] = {}
        if resume:
            self.done = self._read()

    @staticmethod
    def digest_of(spec: Spec) -> str:
        """What ties a checkpoint to its design: the spec's text and the FMU's bytes."""
        digest = hashlib.sha256(spec.extra.get("text", "").encode())
        with open(spec.fmu, "rb") as stream:
            for block in iter(lambda: stream.read(2**20), b""):
                digest.update(block)
        return digest.hexdigest()

    def _read(self) -> dict[str, dict]:
        """The finished starts of the checkpoint to resume from, each checked whole: one that
        is empty, incomplete or holds a non-finite number is refused before any work."""
        where = f"--resume: {shown(self.path)}"
        if not self.path.is_file():
            raise BadInput(f"--resume: there is no checkpoint {shown(self.path)} to resume "
                           "from (none is written until a start has finished)")
        try:
            document = read_json(self.path, "checkpoint")
        except BadInput as error:
            raise BadInput(f"--resume: {error}") from None
        if not isinstance(document, dict) or not isinstance(document.get("starts"), dict):
            raise BadInput(f"{where} is not a checkpoint cosim wrote (no table of starts)")
        if document.get("digest") != self.digest:
            raise BadInput(f"{where} belongs to another spec or FMU (or this spec changed "
                           "since); start afresh without --resume")
        for key, entry in document["starts"].items():
            problem = _entry_problem(entry)
            if problem:
                raise BadInput(f"{where}: start {key!r} {problem}; start afresh without "
                               "--resume")
        return document["starts"]

    def get(self, key: str) -> StartResult | None:
        entry = self.done.get(key)
        if entry is None:
            return None
        return StartResult(entry["start"], Shaper(entry["amplitudes"], entry["times"],
                                                  entry["method"]),
                           entry["worst"], np.array(entry["costs"]), entry["success"],
                           entry["message"], entry["nit"], entry["nfev"], entry["runs"])

    def put(self, key: str, result: StartResult) -> None:
        self.done[key] = {
            "start": result.start, "method": result.shaper.method,
            "amplitudes": list(result.shaper.amplitudes), "times": list(result.shaper.times),
            "worst": result.worst if math.isfinite(result.worst) else None,
            "costs": [float(c) for c in result.costs], "success": result.success,
            "message": result.message, "nit": result.nit, "nfev": result.nfev,
            "runs": result.runs,
        }
        self.path.parent.mkdir(parents=True, exist_ok=True)
        write_atomically(self.path, json.dumps({"digest": self.digest, "spec": self.spec,
                                                "starts": self.done}))

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)


# What a finished start in a checkpoint holds: key -> the types its value may have.
_ENTRY = {"start": (str,), "method": (str,), "amplitudes": (list,), "times": (list,),
          "worst": (int, float, type(None)), "costs": (list,), "success": (bool,),
          "message": (str,), "nit": (int,), "nfev": (int,), "runs": (int,)}


def _entry_problem(entry) -> str | None:
    """What makes ``entry`` no finished start of Checkpoint.put, or None."""
    if not isinstance(entry, dict) or not entry:
        return "is empty" if entry in ({}, None, []) else "is not a table"
    for key, kinds in _ENTRY.items():
        if key not in entry:
            return f"lacks {key!r}"
        value = entry[key]
        if not isinstance(value, kinds) or (isinstance(value, bool) and bool not in kinds):
            return f"has a {key!r} of the wrong kind ({type(value).__name__})"
    numbers = entry["amplitudes"] + entry["times"] + entry["costs"]
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool)
               and abs(v) <= sys.float_info.max for v in numbers):
        return "holds amplitudes, times or costs that are not finite numbers"
    try:
        Shaper(entry["amplitudes"], entry["times"], entry["method"])
    except BadInput as error:
        return f"holds {error}"
    return None


def _validation_points(spec: Spec) -> int:
    count = workload.validation_count(spec.sampling, spec.samples, spec.validation_factor)
    return workload.points(spec.sampling, count, len(spec.uncertain))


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
              skip_failed_samples: bool = False) -> Study:
    """Design every method of ``spec`` and evaluate all shapers. ``progress`` (a
    cosim.progress.Phases) is given each phase with its total once the spec has passed its
    checks: linearizing samples, designing (every start and exchange round), validating."""
    started = time.perf_counter()
    need_modes = any(m in MODAL_METHODS for m in spec.methods)
    progress = progress or Quiet()
    with Session(spec, workers, need_modes, scheduler) as session:
        notes = list(session.notes)
        design_points, validation_points = design_samples(spec), validation_samples(spec)
        nominal_points = nominal_samples(spec)
        session.progress = progress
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
        nominal = session.models(nominal_points)[0] if need_modes else None
        if nominal is not None:
            notes.append(modes_note(session.route, nominal, spec.energy))
        filt = Filter(spec.impulses, spec.final_time, spec.amplitude_bounds, spec.min_spacing)
        superpose, note = linearity(session, design.samples, filt, nominal)
        progress.finish("linearity check")
        notes.append(note)
        rng = np.random.default_rng(spec.seed)
        problems, starts = {}, {}
        for method in spec.methods:
            problems[method] = Problem(method, filt, tuple(design.samples),
                                       design.samples.weights, _tuple(design.models),
                                       stop_time=spec.final_time,
                                       max_iterations=spec.max_iterations,
                                       tolerance=spec.optimizer_tolerance,
                                       superposition=superpose,
                                       windows=design_windows(method, design.windows,
                                                              session.route))
            starts[method] = design_starts(spec, filt, nominal, rng)
        progress.phase("designing", sum(len(s) for s in starts.values())
                       + len(seed_starts(spec.methods)) + REFINE_ROUNDS * (1 + len(problems)),
                       unit="start")
        designs = session.design(problems, starts, progress, checkpoint)
        designs = seed_direct(session, problems, designs, progress, checkpoint)
        designs = refine(session, problems, designs, validation, progress, checkpoint)
        progress.finish("no more exchange rounds needed")
        designs = {m: dataclasses.replace(d, shaper=d.shaper.without_negligible())
                   for m, d in designs.items()}
        labelled = [(m, "designed", d.shaper) for m, d in designs.items()]
        labelled += baselines(spec, nominal)
        progress.phase("validating", 4 + (spec.cycle_time is not None)
                       + (spec.controller is not None), unit="set")
        evaluations = {}
        for sample_set in (design, validation):
            evaluations[sample_set.name] = session.evaluate(labelled, sample_set, spec.methods)
            progress.step(f"{len(labelled)} shapers on the {sample_set.name} samples")
        [nominal_window] = session.windows(nominal_points)
        responses = session.responses(labelled, spec.nominal, nominal_window)
        progress.step("nominal responses")
        after = session.after_T(labelled, spec.nominal, nominal_window,
                                evaluations["validation"], validation)
        progress.step("settle windows at the nominal and worst samples")
        at_cycle = at_cycle_time(session, designs, validation)
        actuator, coupling = {}, None
        if spec.controller is not None:
            actuator, coupling = demand.measure(session, labelled, evaluations["validation"],
                                                validation.samples)
            notes += [demand.short_note(label, d) for label, d in actuator.items()
                      if d.short_of_reference]
            progress.step("actuator demand")
        progress.finish(f"at the cycle time {spec.cycle_time:g} s" if at_cycle else None)
        progress.close()
        study = Study(spec, {"design": design, "validation": validation}, designs,
                      evaluations, responses, nominal,
                      output_names=[v.name for v in session.plant.outputs],
                      input_name=session.plant.input.name, notes=notes, at_cycle=at_cycle,
                      actuator=actuator, coupling=coupling, after=after)
        study.runs = session.evaluator.runs + sum(d.runs for d in designs.values())
    study.elapsed = time.perf_counter() - started
    return study


def at_cycle_time(session: Session, designs: dict[str, DesignResult],
                  validation: SampleSet) -> dict[str, tuple]:
    """Each design rounded to the spec's controller cycle (cosim.export.round_to_cycles) and
    evaluated on the validation samples: what the machine gets when it runs the filter."""
    cycle_time = session.spec.cycle_time
    if cycle_time is None:
        return {}
    from cosim.export import round_to_cycles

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
           validation: SampleSet, progress=None,
           checkpoint: Checkpoint | None = None) -> dict[str, DesignResult]:
    """Exchange rounds (after Remez): where a design's cost on the finer validation set exceeds
    its worst cost on the design samples, the worst of those validation samples join the design
    samples and the design is solved again from where it ended. The minimax over a few samples
    otherwise tends to leave its worst case between them."""
    weights = validation.samples.weights
    for round_ in range(REFINE_ROUNDS):
        labelled = [(m, "designed", d.shaper) for m, d in designs.items()]
        costs = session.evaluate(labelled, validation, tuple(designs))
        if progress:
            progress(f"exchange {round_ + 1}: validation costs")
        again, starts, added = {}, {}, {}
        for method, design in designs.items():
            weighted = weights * costs[method].costs[method]
            over = [j for j in np.argsort(-weighted)[:REFINE_SAMPLES]
                    if weighted[j] > design.worst * (1 + REFINE_TOLERANCE)]
            if not over:
                if progress:
                    progress(f"exchange {round_ + 1}: {method} holds")
                continue
            problem = problems[method]
            models = None if problem.models is None else problem.models + tuple(
                validation.models[j] for j in over)
            windows = None if problem.windows is None else problem.windows + tuple(
                validation.windows[j] for j in over)
            again[method] = dataclasses.replace(
                problem,
                samples=problem.samples + tuple(validation.samples.parameters(j) for j in over),
                weights=np.concatenate([problem.weights, weights[over]]),
                models=models,
                windows=windows,
            )
            starts[method] = [("refined", design.shaper)]
            added[method] = [validation.samples.parameters(j) for j in over]
        if not again:
            break
        problems = {**problems, **again}
        redone = session.design(again, starts, progress, checkpoint, f"exchange {round_ + 1}")
        for method, result in redone.items():
            designs[method] = result.after(designs[method], added[method])
    return designs


def linearity(session: Session, samples: Samples, filt: Filter,
              nominal: SampleModel | None) -> tuple[bool, str]:
    """Whether the design may judge candidates by superposition, and a note saying what the
    linearity check found: co-simulated and superposed final states of a few seeded random
    shapers (and the classic starts) at the first, middle and last design sample."""
    spec = session.spec
    if spec.superposition == "off":
        return False, "candidates co-simulated (superposition is off in the spec)"
    if session.route == "identified":
        return False, ("candidates co-simulated: with identified modes the modal cost is fitted "
                       "to each run's output after T")
    if "ModelExchange" not in session.plant.kinds:
        return False, ("candidates co-simulated (superposition needs Model Exchange to read the "
                       "outputs at a superposed state)")
    rng = np.random.default_rng(12345)
    shapers = [filt.shaper(filt.random_start(rng)) for _ in range(4)]
    if nominal is not None:
        shapers += [s for _, s in classic_starts(filt, nominal)[:2]]
    points = tuple(samples.parameters(j) for j in sorted({0, len(samples) // 2, len(samples) - 1}))
    [discrepancy] = session.executor.run_tasks(
        [(linearity_task, (session.setup, points, shapers, spec.final_time))])
    if discrepancy <= LINEARITY_TOLERANCE:
        return True, (f"candidates judged by superposition of each sample's co-simulated step "
                      f"response: the linearity check passed (co-simulated and superposed final "
                      f"states agree to {discrepancy:.1e} of the step's largest change over "
                      f"{len(shapers)} shapers at {len(points)} samples); every design and "
                      "evaluation shown here was co-simulated in full")
    return False, (f"candidates co-simulated: the plant is not linear enough for superposition "
                   f"(co-simulated and superposed final states differ by {discrepancy:.2g} of "
                   f"the step's largest change, more than {LINEARITY_TOLERANCE:g})")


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
