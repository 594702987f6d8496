"""A study's session: the plant it checks the spec against, the executor and its workers, the
samples' linear models and settle windows, and the evaluations and designs it fans out.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable
from concurrent.futures import Executor

import numpy as np

from cosim.common.files import shown
from cosim.control.interface import choose_interface, fixed_step, spoken
from cosim.control.loop import loop_interface, open_plant
from cosim.errors import BadInput
from cosim.evaluation.runner import (
    Evaluator,
    Job,
    RunSetup,
    probe_task,
    trajectory_task,
    window_trajectory_task,
)
from cosim.evaluation.tasks import (
    identified_model_task,
    identified_or_failure_task,
    sample_model_task,
    settle_models_task,
)
from cosim.modes.identify import window_for_modes
from cosim.modes.model import SampleModel
from cosim.robust.costs import CostModel
from cosim.robust.corrected import start_task
from cosim.robust.minimax import DesignResult, Problem, best_of
from cosim.robust.sampling import Samples
from cosim.run.settle import RESIDUAL, SETTLING_TIME, Window, window_for
from cosim.runtime.executors import make_executor
from cosim.runtime.threads import one_thread
from cosim.shapers.filter import Shaper
from cosim.spec import workload
from cosim.spec.check import check_against, modes_route
from cosim.spec.model import MASS_METHODS, Spec
from cosim.study.checkpoint import Checkpoint
from cosim.study.results import SampleSet, ShaperEvaluation


class Session:
    """An opened spec: checked against its FMU, an executor running, samples' models cached.

    The FMU's code runs only in the executor's workers; this process reads the FMU's
    description and directs the work."""

    def __init__(self, spec: Spec, workers: int | None = None, need_modes: bool = True,
                 scheduler: str | None = None, executor: tuple[Executor, int] | None = None,
                 samples: int | None = None, shapers: int | None = None,
                 methods: tuple[str, ...] | None = None, warm: tuple[str, ...] | None = None):
        """``executor``: an (executor, capacity) pair to share, which this session then neither
        makes nor shuts down; otherwise one is made from ``workers`` (capped to the work,
        cosim.spec.workload.useful_workers) or ``scheduler``, its local workers started first,
        so that they import their libraries while this process opens the FMU. ``samples`` and
        ``shapers``: the largest sample set and the number of shapers it will evaluate
        (default: the spec's design), whose memory is checked against ``[execution]
        max_memory`` before any work. ``methods``: those whose needs the plant is checked for
        (default: the spec's where modes are needed, else direct alone). ``warm``: what each
        local worker imports as it starts (default: all a task may need,
        cosim.runtime.status.WARM_MODULES)."""
        self.spec = spec
        self.executor = None
        self._owns_executor = executor is None
        self._threads = None
        self.plant = None
        self.notes: list[str] = []
        self.need_modes = need_modes
        if methods is None:
            methods = spec.methods if need_modes else ("direct",)
        try:
            # the workers first: they start (spawned, importing numpy, scipy, fmpy) while this
            # process reads the FMU and checks the spec against it
            if executor is None and not scheduler:
                workers = self._useful_workers(workers or spec.workers)
            self.executor, self.capacity = executor or make_executor(
                workers or spec.workers, scheduler, spec.max_worker_memory, spec.fmu.name,
                warm=warm, start=True)
            interface = (loop_interface(spec.fmu, spec.interface) if spec.controller
                         else spec.interface)
            # the spec is checked against the bare plant (a controller that does not fit it is
            # refused naming the spec's line), which the spec's controller then closes
            self.plant = open_plant(spec.fmu, spec.controller, spec.energy,
                                    check=lambda plant: check_against(spec, plant, methods),
                                    interface=interface, tolerance=spec.tolerance,
                                    input=spec.input)
            # what this process computes (costs, exchange rounds) on one BLAS thread, as the
            # workers do (cosim.runtime.threads); restored on close
            self._threads = one_thread()
            self.route = modes_route(spec, self.plant)
            self._check_memory(samples, shapers)
            self.interface, self.interface_reason = self._interface(interface)
            self.time_grid = self._time_grid()
            self.setup = RunSetup.from_file(spec.fmu, interface=self.interface,
                                            tolerance=spec.tolerance,
                                            parameters=dict(spec.parameters),
                                            initial=spec.initial, final=spec.final,
                                            time_limit=spec.time_limit,
                                            input=spec.input, controller=spec.controller,
                                            energy=spec.energy)
            self.evaluator = Evaluator(self.setup, self.executor, self.capacity)
        except BaseException:
            self.close()
            raise
        self._models: dict[tuple, SampleModel] = {}
        self._windows: dict[tuple, Window] = {}

    def for_final_time(self, final_time: float, min_spacing: float | None = None) -> Session:
        """This session for a manoeuvre of another length T (and impulse spacing): the same plant,
        workers, and the samples' models and windows made so far (they depend on the parameters
        and the move, not on T). Only the session it came from is closed."""
        other = copy.copy(self)
        other.spec = dataclasses.replace(
            self.spec, final_time=final_time,
            min_spacing=self.spec.min_spacing if min_spacing is None else min_spacing)
        other._owns_executor = False
        return other

    def _interface(self, interface: str | None) -> tuple[str, str]:
        """The interface the runs go through and why (cosim.control.interface): a plain plant
        that offers both is compared through both at the nominal sample, in a worker; a loop
        cosim closes runs through Model Exchange where there is one (exact coupling)."""
        spec = self.spec
        if spec.controller is not None:
            chosen = interface or self.plant.interface
            why = ("as [plant] interface says" if spec.interface else
                   "exact coupling of the loop cosim closes" if chosen == "ModelExchange" else
                   f"the only interface {self.plant.name} has")
            return chosen, f"{spoken(chosen)}: {why}"
        if spec.interface is not None or len(self.plant.kinds) == 1:
            choice = choose_interface(spec.fmu, spec.interface, {}, spec.final_time)
        else:
            parameters = {**spec.parameters, **spec.nominal}
            choice = self.executor.run_tasks([(choose_interface, (
                spec.fmu, None, parameters, spec.final_time, spec.initial, spec.final,
                spec.tolerance, spec.input))])[0]
            if choice.interface == "ModelExchange":
                self.notes.append(choice.reason)
        self.plant.interface = choice.interface
        return choice.interface, choice.reason

    def _time_grid(self) -> float | None:
        """The fixed internal step of a plain plant's Co-Simulation whose output is piecewise
        constant in the impulse times (cosim.control.interface.fixed_step), probed in a worker;
        None where the runs follow the impulse times (or a loop cosim closes runs)."""
        spec = self.spec
        if spec.controller is not None or self.interface != "CoSimulation":
            return None
        parameters = {**spec.parameters, **spec.nominal}
        step = self.executor.run_tasks([(fixed_step, (
            spec.fmu, parameters, spec.final_time, spec.initial, spec.final, spec.tolerance,
            spec.input))])[0]
        if step is not None:
            self.notes.append(
                f"the FMU's Co-Simulation advances in whole fixed steps of {step:g} s (its output "
                "is piecewise constant in the impulse times): impulse times are put on that grid "
                "and optimised in whole steps")
        return step

    def _check_memory(self, samples: int | None, shapers: int | None) -> None:
        spec = self.spec
        if samples is None:
            samples = max(workload.points(spec.sampling, spec.samples, len(spec.uncertain)),
                          validation_points(spec))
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
                    validation_points(spec) if self.need_modes else 1)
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
        """Each sample's settle window after T (cosim.run.settle), from its linearization about the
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
            # a sample already linearized for its modes gives its window too; the others need
            # only the equilibrium and the output's row (cosim.modes.model.settle_model)
            shared = {key: self._models[key].settle for key in missing
                      if key in self._models and self._models[key].settle is not None}
            todo = [key for key in missing if key not in shared]
            found = dict(zip(todo, self._settle_models(todo)))
            models = [shared[key] if key in shared else found[key] for key in missing]
        else:
            models = [None] * len(missing)
        for key, model in zip(missing, models):
            try:
                self._windows[key] = window_for(model, spec.output, band, spec.settle_window)
            except BadInput as error:
                raise BadInput(f"{spec.path}: {error}") from None
        return [self._windows[key] for key in keys]

    def _settle_models(self, keys: list[tuple]) -> list:
        """The settle models at the parameter points ``keys``, in a few tasks of up to
        SETTLE_CHUNK samples each (at least four per worker where there are enough)."""
        size = max(1, min(SETTLE_CHUNK, -(-len(keys) // (4 * self.capacity))))
        chunks = [keys[i:i + size] for i in range(0, len(keys), size)]
        tick = self._tick("settle windows")
        done = None if tick is None else (
            lambda i, result: [tick(i, model) for model in result])
        found = self.executor.run_tasks(
            [(settle_models_task, (self.setup, [dict(k) for k in chunk], self.spec.output))
             for chunk in chunks], done)
        return [model for models in found for model in models]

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

        modelled = points(sets) | set(self._models) if self.need_modes else set()
        count = len(points(sets) - set(self._models)) if self.need_modes else 0
        if "ModelExchange" in self.plant.kinds:
            # a window at a point linearized for its modes costs no task of its own
            count += len(points(windows) - set(self._windows)
                         - (modelled if self.route != "identified" else set()))
        return count

    def _tick(self, what: str):
        """A run_tasks callback advancing ``self.progress`` (a cosim.common.progress.Phases) by one."""
        progress = getattr(self, "progress", None)
        if progress is None:
            return None
        return lambda i, result: progress.step(what)

    def sample_set(self, name: str, samples: Samples, windows: bool = True) -> SampleSet:
        """The samples with their models (where needed) and, unless ``windows`` is False (runs
        that end at T, no residual), their settle windows."""
        return SampleSet(name, samples, self.models(samples),
                         self.windows(samples) if windows else None)

    def cost_model(self, models: list[SampleModel] | None) -> CostModel:
        return CostModel(self.evaluator.names, models, self.spec.performance, self.spec.final)

    def stop_time(self, shaper: Shaper) -> float:
        """Read at the manoeuvre's final time T, or at a shaper's last impulse if that is later."""
        return max(self.spec.final_time, shaper.final_time)

    def evaluate(self, labelled: list[tuple[str, str, Shaper]], sample_set: SampleSet,
                 methods: tuple[str, ...]) -> dict[str, ShaperEvaluation]:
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
            label: ShaperEvaluation(label, role, shaper, stop, performance[c],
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
                window: Window, evaluations: dict[str, ShaperEvaluation],
                sample_set: SampleSet,
                worst: dict[str, dict[str, float]] | None = None) -> dict[str, dict[str, tuple]]:
        """Each shaper's y - y_f over the settle window after its stop time, at ``nominal``
        and at its worst point by residual (``worst[label]`` where given, else its worst sample
        of ``sample_set``): label -> {"nominal": ..., "worst": ...}, each (parameters, times
        after the stop, y - y_f)."""
        calls, where = [], []
        for label, _, shaper in labelled:
            if worst and label in worst:
                point = worst[label]
                [at] = self.windows(Samples(tuple(point), np.array([list(point.values())]),
                                            np.ones(1)))
            else:
                j = int(np.argmax(evaluations[label].residual))
                point, at = sample_set.samples.parameters(j), sample_set.windows[j]
            for kind, parameters, w in (("nominal", nominal, window), ("worst", point, at)):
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
        if self.plant is not None:  # None where opening it failed
            self.plant.close()
        if self._threads is not None:
            self._threads.restore_original_limits()
            self._threads = None

    def __enter__(self) -> Session:
        return self

    def __exit__(self, kind, *exc) -> None:
        if kind is not None and self.executor is not None and self._owns_executor:
            terminate = getattr(self.executor, "terminate", None)
            if terminate:  # interrupted or failed: do not wait for the workers' current tasks
                terminate()
        self.close()


# Samples per settle-model task at most: enough to make scheduling cheap beside the models,
# few enough that the progress bar moves and both workers get work.
SETTLE_CHUNK = 64

# Points of the nominal responses' trajectories (Figs. 7, 14), over the run and its window.
RESPONSE_POINTS = 1201


def validation_points(spec: Spec) -> int:
    count = workload.validation_count(spec.sampling, spec.samples, spec.validation_factor)
    return workload.points(spec.sampling, count, len(spec.uncertain))
