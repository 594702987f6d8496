"""Many runs of one plant: every candidate shaper at every uncertainty sample, each ending in the
final states and outputs, spread over worker processes or a Dask cluster.

The FMU's native code runs only in workers, never in the process that directs the work. Each
worker opens the FMU once and keeps it (one instance reused from run to run through the FMI
reset, cosim.fmi.plant), so nothing per sample is extracted or parsed twice. The FMU travels to the
workers as bytes with its SHA-256, so they need no shared file system; a worker keeps one copy
per hash. Work goes out in few, large tasks so that scheduling costs little next to the runs.
"""

from __future__ import annotations

import hashlib
import os
import threading
from concurrent.futures import Executor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.common.expression import REFERENCE, parse_expression
from cosim.control.controller import Controller
from cosim.fmi.archive import Limits, cache_folder
from cosim.run.settle import MODAL_COST, RESIDUAL, SETTLING_TIME, Window, measure_residual
from cosim.runtime.status import DEFAULT_TIME_LIMIT, WORKER_STATUS, at_sample, reporting
from cosim.shapers.filter import Shaper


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
    time_limit: float = DEFAULT_TIME_LIMIT  # seconds one run may take
    input: str | None = None  # the input the shaper drives (None: the FMU's one real input)
    controller: Controller | None = None  # closes the loop around a bare plant (cosim.control.loop)
    energy: str | None = None  # the plant's energy output (M and K; the closed loop's extends it)
    limits: Limits | None = None  # how far the FMU may unpack (the directing process's)

    @classmethod
    def from_file(cls, path, **options) -> RunSetup:
        data = Path(path).read_bytes()
        options.setdefault("limits", Limits.from_environment())
        return cls(Path(path).name, hashlib.sha256(data).hexdigest(), data, **options)

    @property
    def key(self) -> tuple:
        return (self.fmu_hash, self.interface, self.tolerance,
                tuple(sorted(self.parameters.items())), self.initial, self.final, self.input,
                self.controller, self.energy)


@dataclass(frozen=True)
class Job:
    """One run: the sample's parameters and the shaper, read at ``stop_time``, then continued
    over the sample's settle ``window`` (None: the run ends at ``stop_time``)."""

    parameters: dict[str, float]
    amplitudes: tuple[float, ...]
    times: tuple[float, ...]
    stop_time: float
    window: Window | None = None


class Runner:
    """Runs the plant in this process: the worker's side of the evaluation."""

    def __init__(self, setup: RunSetup, fmu_path: str | Path):
        from cosim.control.loop import open_plant

        self.setup = setup
        self.plant = open_plant(fmu_path, setup.controller, setup.energy, interface=setup.interface,
                                tolerance=setup.tolerance, name=setup.fmu_name, limits=setup.limits,
                                input=setup.input)
        self.plant.set_parameters(setup.parameters)
        self.states = list(self.plant.states)
        self.outputs = [v.name for v in self.plant.outputs]
        # the residual and settling time of the settle window travel as two more quantities
        self.names = self.states + self.outputs + [RESIDUAL, SETTLING_TIME, MODAL_COST]
        self.runs = 0

    def _put(self, row: np.ndarray, result, window: Window | None = None) -> None:
        n, m = len(self.states), len(self.outputs)
        row[:n] = [result.states[name] for name in self.states]
        row[n:n + m] = [result.outputs[name] for name in self.outputs]
        residual = result.residual
        row[n + m:] = np.nan
        if residual and window is not None and window.modes is not None:
            # identified modes: y_f and each mode's amplitude fitted to y over the window
            from cosim.modes.identify import fit_amplitudes
            from cosim.modes.output_modes import modal_cost

            modes = window.modes
            amplitudes, y_f, _ = fit_amplitudes(modes, residual.times, residual.values)
            if window.target is None:  # the run recorded y itself
                residual = measure_residual(residual.times, residual.values - y_f, window.band)
            row[n + m + 2] = modal_cost(amplitudes, modes.frequencies, modes.oscillatory)
        if residual:
            row[n + m:n + m + 2] = residual.peak, residual.settling_time

    def run(self, jobs: list[Job], traces: list | None = None) -> np.ndarray:
        """``values[job, quantity]``: the states and outputs at the end of each job's run, and
        its residual and settling time (nan without a window). ``traces``: a list to append
        each job's y - y_f at its window's design points to (cosim.run.settle.Window.design)."""
        plant, setup = self.plant, self.setup
        values = np.empty((len(jobs), len(self.names)))
        parameters = None
        try:
            for row, job in enumerate(jobs):
                if job.parameters != parameters:  # jobs come sample by sample: set them once
                    parameters = job.parameters
                    plant.set_parameters(parameters)
                    WORKER_STATUS.running(at_sample(parameters), setup.time_limit)
                else:
                    WORKER_STATUS.restart_clock()
                result = plant.run(Shaper(job.amplitudes, job.times), stop_time=job.stop_time,
                                   initial=setup.initial, final=setup.final, window=job.window)
                self._put(values[row], result, job.window)
                if traces is not None:
                    traces.append(job.window.design(result.residual.values))
        finally:
            WORKER_STATUS.idle()
        self.runs += len(jobs)
        return values

    def family_values(self, base: Shaper, variants: list[Shaper], samples: list[dict[str, float]],
                      stop_time: float, windows: list[Window] | None = None,
                      traces: bool = False):
        """``values[c, j, q]`` for shaper c of [base, *variants] at sample j, the variants
        restarted from the base run's saved states (cosim.fmi.plant.Plant.run_family), each run
        continued over the sample's window of ``windows``. ``traces``: also return, per
        sample j, ``[c, m]``: y - y_f at the window's design points (a pair then)."""
        plant, setup = self.plant, self.setup
        values = np.empty((1 + len(variants), len(samples), len(self.names)))
        windows = windows or [None] * len(samples)
        by_sample = []
        for j, (sample, window) in enumerate(zip(samples, windows)):
            plant.set_parameters(sample)
            WORKER_STATUS.running(at_sample(sample), setup.time_limit * (1 + len(variants)))
            results = plant.run_family(base, variants, stop_time, setup.initial, setup.final,
                                       window)
            WORKER_STATUS.idle()
            for c, result in enumerate(results):
                self._put(values[c, j], result, window)
            if traces:
                by_sample.append(np.array([window.design(r.residual.values) for r in results]))
        self.runs += values.shape[0] * len(samples)
        return (values, by_sample) if traces else values

    def final_values(self, shapers: list[Shaper], samples: list[dict[str, float]],
                     stop_times: list[float], windows: list[Window] | None = None,
                     traces: bool = False):
        """``values[c, j, q]`` for shaper c at sample j, as ``Evaluator.final_values``;
        ``traces`` as for ``family_values``."""
        jobs = _jobs(shapers, samples, stop_times, windows)
        collected = [] if traces else None
        values = _by_shaper(self.run(jobs, collected), len(shapers), len(samples))
        if not traces:
            return values
        count = len(shapers)
        return values, [np.array(collected[j * count:(j + 1) * count])
                        for j in range(len(samples))]

    def window_trajectory(self, shaper: Shaper, parameters: dict[str, float], stop_time: float,
                          window: Window) -> tuple[np.ndarray, np.ndarray]:
        """One run of ``shaper`` at ``parameters`` continued over ``window``: the fine times
        past ``stop_time`` (seconds after it) and y - y_f there (y itself where the window has
        no target; every point co-simulated where it has no linear increments)."""
        plant, setup = self.plant, self.setup
        plant.set_parameters(parameters)
        with reporting(at_sample(parameters, "running over the settle window"), setup.time_limit):
            result = plant.run(shaper, stop_time=stop_time, initial=setup.initial,
                               final=setup.final, window=window)
        self.runs += 1
        return result.residual.times, result.residual.values

    def close(self) -> None:
        self.plant.close()


def _jobs(shapers, samples, stop_times, windows=None) -> list[Job]:
    """Every shaper at every sample, sample by sample (a worker sets a sample's parameters
    once for all the shapers run there), each continued over its sample's window."""
    windows = windows or [None] * len(samples)
    return [Job(sample, shaper.amplitudes, shaper.times, stop, window)
            for sample, window in zip(samples, windows)
            for shaper, stop in zip(shapers, stop_times)]


def _by_shaper(flat: np.ndarray, shapers: int, samples: int) -> np.ndarray:
    """``values[c, j, q]`` from the rows of ``_jobs``' order."""
    return flat.reshape(samples, shapers, flat.shape[-1]).transpose(1, 0, 2)


# -- the worker's side: one runner per setup, kept for the life of the process ----------------

_RUNNERS: dict[tuple, Runner] = {}


def worker_runner(setup: RunSetup) -> Runner:
    """This process's runner for ``setup``, made on first use from the FMU's bytes (written
    once per hash into the machine's FMU cache, where cosim.fmi.archive unpacks it once)."""
    # one runner per thread: a Dask worker may run several tasks at once, an FMU instance not
    key = (setup.key, threading.get_ident())
    runner = _RUNNERS.get(key)
    if runner is None:
        path = cache_folder() / f"{setup.fmu_hash}.fmu"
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


def probe_task(setup: RunSetup, jobs: list[Job]) -> str | None:
    """A task for an executor: run ``jobs``; None if they all run, else what went wrong (an
    FMU error or non-finite values; a crash or a hang is the pool's business)."""
    from cosim.errors import SimulationFailed

    try:
        worker_runner(setup).run(jobs)
    except SimulationFailed as failure:
        return str(failure)
    return None


def names_task(setup: RunSetup) -> list[str]:
    return worker_runner(setup).names


def window_trajectory_task(setup: RunSetup, shaper: Shaper, parameters: dict[str, float],
                           stop_time: float, window: Window) -> tuple[np.ndarray, np.ndarray]:
    """A task for an executor: ``Runner.window_trajectory`` in this worker (times past
    ``stop_time`` and y - y_f over the settle window)."""
    return worker_runner(setup).window_trajectory(shaper, {**setup.parameters, **parameters},
                                                  stop_time, window)


def trajectory_task(setup: RunSetup, shaper: Shaper, parameters: dict[str, float],
                    stop_time: float, points: int = 601) -> np.ndarray:
    """A task for an executor: one run recording its trajectory."""
    plant = worker_runner(setup).plant
    plant.set_parameters({**setup.parameters, **parameters})
    WORKER_STATUS.running(at_sample(parameters), setup.time_limit)
    trajectory = plant.run(shaper, stop_time=stop_time, initial=setup.initial,
                           final=setup.final, trajectory=points).trajectory
    WORKER_STATUS.idle()
    return trajectory


# -- the directing side ----------------------------------------------------------------------


class Evaluator:
    """Runs shapers over samples on an executor (a concurrent.futures Executor whose tasks run
    in other processes: cosim.runtime.executors), in ``chunks`` tasks per call."""

    def __init__(self, setup: RunSetup, executor: Executor, chunks: int = 2):
        self.setup = setup
        self.executor = executor
        self.chunks = max(1, int(chunks))
        [self.names] = executor.run_tasks([(names_task, (setup,))])
        self.runs = 0

    def index(self, name: str) -> int:
        return self.names.index(name)

    def final_values(self, shapers: list[Shaper], samples: list[dict[str, float]],
                     stop_times: list[float] | None = None,
                     windows: list[Window] | None = None) -> np.ndarray:
        """``values[c, j, q]``: quantity ``names[q]`` at the end of shaper c's run at sample j;
        shaper c's run ends at ``stop_times[c]`` (default: its final time), then continues over
        ``windows[j]`` for the residual and settling time (cosim.run.settle)."""
        if stop_times is None:
            stop_times = [s.final_time for s in shapers]
        jobs = _jobs(shapers, samples, stop_times, windows)
        self.runs += len(jobs)
        chunks = [c for c in np.array_split(np.arange(len(jobs)), self.chunks) if len(c)]
        flat = np.concatenate(self.executor.run_tasks(
            [(run_jobs_task, (self.setup, [jobs[i] for i in chunk])) for chunk in chunks]))
        return _by_shaper(flat, len(shapers), len(samples))


# -- superposition: an accelerator for plants that pass a linearity check --------------------

STEP_POINTS = 4001  # samples of the step response; cubic splines through them err ~1e-10 here
LINEARITY_TOLERANCE = 1e-6  # relative to the largest state change of the step response


class SuperposedRunner:
    """Final values by superposition of each sample's co-simulated step response, shifted and
    scaled: x(T) = x_0 + sum_i A_i (s(T - t_i) - x_0), exact for a linear time-invariant plant
    at rest (and only there: use it where ``linearity_check`` passed). s is interpolated with
    cubic splines through ``STEP_POINTS`` co-simulated points; the outputs at T are the FMU's,
    read through Model Exchange at the superposed state and the final input. The settle window
    is propagated from the superposed state at T by the window's linear increments, which for
    such a plant is what the co-simulated window gives."""

    def __init__(self, runner: Runner, samples: tuple[dict[str, float], ...], stop_time: float):
        setup = runner.setup
        self.names, self.states, self.outputs = runner.names, runner.states, runner.outputs
        self._whole: dict[tuple, np.ndarray] = {}
        self.setup, self.runner, self.stop_time = setup, runner, stop_time
        self.runs = 0  # co-simulations: the step responses
        self.superposed = 0  # final states found by superposition instead
        self._splines, self._start, self._functions = {}, {}, {}
        self._stacks: dict[tuple, tuple] = {}
        self._expressions: dict[str, object] = {}
        self._linear_outputs: dict[tuple, tuple[np.ndarray, float] | None] = {}
        self.add(samples)

    def add(self, samples) -> None:
        """Co-simulate the step responses of those of ``samples`` this runner has not got."""
        from scipy.interpolate import CubicSpline

        plant, setup, stop_time = self.runner.plant, self.setup, self.stop_time
        for sample in samples:
            key = tuple(sorted(sample.items()))
            if key in self._splines:
                continue
            plant.set_parameters(sample)
            with reporting(at_sample(sample, "running its step response"), setup.time_limit):
                trajectory = plant.run(Shaper.step(), stop_time=stop_time, initial=setup.initial,
                                       final=setup.final, trajectory=STEP_POINTS).trajectory
            self.runs += 1
            values = np.column_stack([trajectory[n] for n in self.states])
            self._start[key] = values[0]
            self._splines[key] = CubicSpline(trajectory["time"], values - values[0], axis=0)
            self._functions[key] = plant.model_functions(energy_output=None)

    def final_values(self, shapers: list[Shaper], samples: list[dict[str, float]],
                     stop_times: list[float], windows: list[Window] | None = None,
                     traces: bool = False, outputs: bool = True):
        """As Runner.final_values; ``outputs=False``: the states alone, the outputs NaN (no
        call into the FMU)."""
        n, m = len(self.states), len(self.outputs)
        states = self.final_states(shapers, samples, stop_times)
        values = np.full((len(shapers), len(samples), len(self.names)), np.nan)
        values[..., :n] = states
        by_sample = [[] for _ in samples]
        if outputs:
            setup = self.setup
            windows = windows or [None] * len(samples)
            for j, (sample, window) in enumerate(zip(samples, windows)):
                key = tuple(sorted(sample.items()))
                functions = self._functions[key]
                if window is not None and (key, window) not in self._whole:
                    self._whole[key, window] = window.whole()
                for c, (shaper, stop) in enumerate(zip(shapers, stop_times)):
                    amplitudes = np.asarray(shaper.amplitudes)
                    active = np.asarray(shaper.times) <= stop
                    r = setup.initial + (setup.final - setup.initial) * amplitudes[active].sum()
                    x = states[c, j]
                    values[c, j, n:n + m] = read = functions.output_values(x, np.array([r]))
                    if window is None:
                        continue
                    y = self._window_output(functions, window, x, r, read)
                    e = y - window.target + self._whole[key, window] @ (x - window.equilibrium)
                    residual = measure_residual(window.step * np.arange(len(e)), e, window.band)
                    values[c, j, n + m:n + m + 2] = residual.peak, residual.settling_time
                    if traces:
                        by_sample[j].append(window.design(e))
        self.superposed += len(shapers) * len(samples)
        return (values, [np.array(t) for t in by_sample]) if traces else values

    def family_values(self, base: Shaper, variants: list[Shaper], samples, stop_time: float,
                      windows: list[Window] | None = None, traces: bool = False):
        shapers = [base, *variants]
        return self.final_values(shapers, samples, [stop_time] * len(shapers), windows, traces)

    def _window_output(self, functions, window: Window, x: np.ndarray, r: float,
                       read: np.ndarray | None = None) -> float:
        """The window's output (a variable or an expression) at the state ``x``, input ``r``."""
        if read is None:
            read = functions.output_values(x, np.array([r]))
        point = {**dict(zip(self.states, x)), **dict(zip(self.outputs, read)), REFERENCE: r}
        if window.output not in self._expressions:
            self._expressions[window.output] = parse_expression(window.output)
        return float(self._expressions[window.output].evaluate(point))

    def window_sensitivities(self, shaper: Shaper, samples: list[dict[str, float]],
                             stop_time: float, windows: list[Window]
                             ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per sample, the window's values y - y_f at its design points (as ``final_values``
        traces them) and their derivatives ``[point, parameter]`` with respect to the filter's
        parameters (sensitivities' order), in closed form: the values are
        e = y(x(T), r) - y_f + W (x(T) - x_eq), W the window's propagation from the state at T
        (Window.whole), so de/dp = (dy/dx + W) dx(T)/dp + dy/dr dr/dp, with dx(T)/dp from
        ``sensitivities``, dr/dA_i the move, and dy/dx, dy/dr central differences of the
        output read through Model Exchange at the superposed state (``_output_partials``)."""
        setup = self.setup
        times = np.asarray(shaper.times, dtype=float)
        amplitudes = np.asarray(shaper.amplitudes, dtype=float)
        active = times <= stop_time
        n = len(times)
        move = setup.final - setup.initial
        r = setup.initial + move * amplitudes[active].sum()
        dr = np.zeros(2 * n - 2)
        dr[:n][active] = move
        dx = self.sensitivities(shaper, samples, stop_time)
        states = self.final_states([shaper], samples, [stop_time])[0]
        out = []
        for j, (sample, window) in enumerate(zip(samples, windows)):
            key = tuple(sorted(sample.items()))
            functions = self._functions[key]
            if (key, window) not in self._whole:
                self._whole[key, window] = window.whole()
            whole = self._whole[key, window]
            x = states[j]
            y = self._window_output(functions, window, x, r)
            gradient, slope = self._output_partials(key, functions, window, x, r)
            design = window.design(whole)  # the design points' rows alone
            e = y - window.target + design @ (x - window.equilibrium)
            de = (design + gradient) @ dx[j] + slope * dr
            out.append((e, de))
        return out

    def _output_partials(self, key, functions, window: Window, x: np.ndarray,
                         r: float) -> tuple[np.ndarray, float]:
        """dy/dx and dy/dr of the window's output at (x, r), by central differences. Where the
        output is linear (its partials at the window's equilibrium and final input equal, to
        1e-9, those a tenth of the states' scale away) those at the equilibrium serve every
        call: found at a fixed point, they do not depend on which candidate came first."""

        def partials(x, r):
            gradient = np.empty(len(x))
            for k in range(len(x)):
                h = 1e-6 * max(1.0, abs(x[k]))
                up, down = x.copy(), x.copy()
                up[k] += h
                down[k] -= h
                gradient[k] = (self._window_output(functions, window, up, r)
                               - self._window_output(functions, window, down, r)) / (2 * h)
            h = 1e-6 * max(1.0, abs(r))
            slope = (self._window_output(functions, window, x, r + h)
                     - self._window_output(functions, window, x, r - h)) / (2 * h)
            return gradient, slope

        cached = (key, window.output)
        if cached not in self._linear_outputs:
            linear = None
            if window.equilibrium is not None:
                at = np.asarray(window.equilibrium, dtype=float)
                final = self.setup.final
                found = partials(at, final)
                shift = 0.1 * max(1.0, float(np.max(np.abs(at))))
                other = partials(at + shift, final + shift)
                scale = max(float(np.max(np.abs(found[0]))), abs(found[1]), 1e-300)
                if (np.max(np.abs(other[0] - found[0])) <= 1e-9 * scale
                        and abs(other[1] - found[1]) <= 1e-9 * scale):
                    linear = found
            self._linear_outputs[cached] = linear
        linear = self._linear_outputs[cached]
        return linear if linear is not None else partials(x, r)

    def _stacked(self, samples) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The knots, the splines' coefficients ``[power, interval, sample, state]`` and the
        start states ``[sample, state]`` of ``samples``, side by side (every step response of
        one runner is sampled at the same times)."""
        keys = tuple(tuple(sorted(s.items())) for s in samples)
        if keys not in self._stacks:
            splines = [self._splines[k] for k in keys]
            self._stacks[keys] = (splines[0].x, np.stack([s.c for s in splines], axis=2),
                                  np.stack([self._start[k] for k in keys]))
        return self._stacks[keys]

    @staticmethod
    def _piecewise(knots: np.ndarray, c: np.ndarray, lags: np.ndarray,
                   derivative: bool = False) -> np.ndarray:
        """``[lag, sample, state]``: the stacked cubics (or their derivatives) at ``lags``, each
        on its interval, past the last knot the last interval's cubic (as CubicSpline)."""
        i = np.clip(np.searchsorted(knots, lags, side="right") - 1, 0, len(knots) - 2)
        h = (lags - knots[i])[:, None, None]
        c3, c2, c1, c0 = c[0, i], c[1, i], c[2, i], c[3, i]
        if derivative:
            return (3.0 * c3 * h + 2.0 * c2) * h + c1
        return ((c3 * h + c2) * h + c1) * h + c0

    def final_states(self, shapers: list[Shaper], samples: list[dict[str, float]],
                     stop_times: list[float]) -> np.ndarray:
        """``[shaper, sample, state]``: the superposed states at each stop time, every sample
        at once (what final_values gives without outputs or windows)."""
        knots, c, starts = self._stacked(samples)
        out = np.empty((len(shapers), len(samples), len(self.states)))
        for k, (shaper, stop) in enumerate(zip(shapers, stop_times)):
            times = np.asarray(shaper.times, dtype=float)
            active = times <= stop
            amplitudes = np.asarray(shaper.amplitudes, dtype=float)[active]
            out[k] = starts + np.einsum("m,mjn->jn", amplitudes,
                                        self._piecewise(knots, c, stop - times[active]))
        return out

    def sensitivities(self, shaper: Shaper, samples: list[dict[str, float]],
                      stop_time: float) -> np.ndarray:
        """``d[j, k, i]``: the derivative of state k at ``stop_time`` at sample j with respect to
        the filter's parameter i, the amplitudes A_0..A_{n-1} then the interior times
        t_1..t_{n-2} (cosim.robust.minimax.Filter's vector). From x(T) = x_0 + sum_i A_i
        s(T - t_i): d x / d A_i = s(T - t_i) and d x / d t_i = -A_i s'(T - t_i), s' the
        derivative of the same cubic spline, so the derivatives are exact for the superposed
        values (no run, no difference quotient)."""
        times = np.asarray(shaper.times, dtype=float)
        amplitudes = np.asarray(shaper.amplitudes, dtype=float)
        n = len(times)
        active = times <= stop_time
        out = np.zeros((len(samples), len(self.states), 2 * n - 2))
        knots, c, _ = self._stacked(samples)
        lag = np.where(active, stop_time - times, 0.0)
        level = self._piecewise(knots, c, lag)  # [impulse, sample, state]
        slope = self._piecewise(knots, c, lag, derivative=True)
        level[~active] = 0.0
        slope[~active] = 0.0
        out[:, :, :n] = level.transpose(1, 2, 0)
        out[:, :, n:] = -(amplitudes[1:-1, None, None] * slope[1:-1]).transpose(1, 2, 0)
        return out


_SUPERPOSED: dict[tuple, SuperposedRunner] = {}


def superposed_runner(setup: RunSetup, samples: tuple[dict[str, float], ...],
                      stop_time: float) -> SuperposedRunner:
    """This worker's superposition runner with (at least) these samples: one per setup and T,
    each sample's step response co-simulated once (an exchange round's added samples alone)."""
    key = (setup.key, stop_time, threading.get_ident())
    if key not in _SUPERPOSED:
        _SUPERPOSED[key] = SuperposedRunner(worker_runner(setup), samples, stop_time)
    else:
        _SUPERPOSED[key].add(samples)
    return _SUPERPOSED[key]


def linearity_task(setup: RunSetup, samples: tuple[dict[str, float], ...],
                   shapers: list[Shaper], stop_time: float) -> float:
    """A task for an executor: the largest difference between co-simulated and superposed final
    states over ``shapers`` at ``samples``, relative to the largest state change of the step."""
    runner = worker_runner(setup)
    superposed = SuperposedRunner(runner, samples, stop_time)
    stops = [stop_time] * len(shapers)
    exact = runner.final_values(shapers, list(samples), stops)[..., : len(runner.states)]
    approx = superposed.final_values(shapers, list(samples), stops)[..., : len(runner.states)]
    # the splines' constant coefficients are the step response's changes at its knots
    scale = max(float(np.max(np.abs(s.c[-1]))) for s in superposed._splines.values())
    return float(np.max(np.abs(exact - approx))) / (scale or 1.0)
