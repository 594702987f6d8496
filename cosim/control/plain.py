"""A bare Model Exchange plant (no controller of cosim's) integrated by the compiled loop of
cosim.control.native: the same Dormand-Prince 5(4) pair, step control and per-step FMI calls in C
that run closed loops, with the shaper's staircase driving the plant's own input. It is as fast as
the bundled FMUs' own Co-Simulation (bench/closedloop.py) where fmpy's CVode, called step by step
from Python, is several times slower.

``CompiledPlant`` is a cosim.fmi.plant.Plant whose runs through Model Exchange go this way; where
the loop cannot (FMI 3, event indicators, no states, no compiler) they are Plant's own.
"""

from __future__ import annotations

import ctypes
import math

import numpy as np

from cosim.common.expression import REFERENCE, parse_expression
from cosim.control import native
from cosim.control.runs import MAX_STEPS, TOLERANCE_FACTOR, native_library
from cosim.errors import SimulationFailed
from cosim.fmi.plant import Plant
from cosim.run.schedule import RunResult, run_schedule
from cosim.run.settle import Window, continue_over
from cosim.shapers.filter import Shaper

_FUNCTIONS = ["fmi2SetTime", "fmi2SetContinuousStates", "fmi2GetDerivatives", "fmi2SetReal",
              "fmi2GetReal", "fmi2CompletedIntegratorStep", "fmi2GetContinuousStates"]
# fmi2GetContinuousStates(component, x, nx), called directly: a run starts from its states
_GET_STATES = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.POINTER(ctypes.c_double),
                               ctypes.c_size_t)


class CompiledPlant(Plant):
    """A Plant whose Model Exchange runs the compiled loop integrates (see the module)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.loop_structs: dict[int, object] = {}
        self.reads: dict[str, object] = {}  # what every run reads, worked out once

    def compiled(self) -> bool:
        """Whether this plant's runs go through the compiled loop."""
        md = self.model_description
        return (self.interface == "ModelExchange" and self.fmi_version == "2.0"
                and not (md.numberOfEventIndicators or 0) and len(self.states) > 0
                and native_library() is not None)

    def run(self, shaper: Shaper | None = None, stop_time: float | None = None,
            initial: float = 0.0, final: float = 1.0, trajectory=None,
            window: Window | None = None) -> RunResult:
        """As Plant.run, integrated in compiled code."""
        if not self.compiled():
            return super().run(shaper, stop_time, initial, final, trajectory, window)
        shaper, stop_time, points, record = run_schedule(
            shaper, stop_time, trajectory, self.default_experiment.get("stop_time", 1.0))
        run = PlainRun(self, stop_time + (window.duration if window else 0.0), initial)
        levels = [shaper.level(t, initial, final) for t in [0.0, *points[:-1]]]
        rows = None
        if record is None:
            run.advance(points, levels)
        else:  # point by point, each recorded point read with the input set anew there
            wanted = {float(t) for t in record}
            names = [v.name for v in self.outputs] + list(self.states)
            vrs = [self.variables[n].value_reference for n in names]
            rows = [(0.0, levels[0], *run.read(levels[0], vrs))] if 0.0 in wanted else []
            for point, level in zip(points, levels):
                run.advance([point], [level])
                if point in wanted:
                    r = shaper.level(point, initial, final)
                    rows.append((point, r, *run.read(r, vrs)))
        result = run.result(stop_time, shaper.level(points[-1], initial, final))
        if rows is not None:
            columns = ["time", self.input.name, *names]
            result.trajectory = np.array(rows, dtype=[(n, float) for n in columns])
        if window is not None:
            result.residual = run.settle(window, result)
        return result


class PlainRun:
    """One run of a CompiledPlant: its instance, its states, the compiled loop's settings."""

    def __init__(self, plant: CompiledPlant, stop_time: float, initial: float):
        self.plant, self.native = plant, native_library()
        if not plant.reads:
            names = [v.name for v in plant.outputs] + list(plant.states)
            plant.reads.update(input=plant.input, names=names,
                               vrs=[plant.variables[n].value_reference for n in names])
        self.input_vr = plant.reads["input"].value_reference
        self.fmu = plant.loop_instance(stop_time, {plant.reads["input"].name: initial})
        self.nx = self.fmu.nx
        self.time = 0.0
        component, pointers = self.fmu.addresses(_FUNCTIONS)
        self.xc = (ctypes.c_double * self.nx)()  # the run's states, which the loop advances
        if _GET_STATES(pointers["fmi2GetContinuousStates"])(component, self.xc, self.nx) > 1:
            raise self.fmu.failure("fmi2GetContinuousStates failed")
        loop = plant.loop_structs.get(component)
        if loop is None:
            loop = native.Loop()
            plant.loop_structs = {component: loop}  # earlier runs' instance is this one, or gone
            loop.component = component
            for field_name, function in (("set_time", "fmi2SetTime"),
                                         ("set_states", "fmi2SetContinuousStates"),
                                         ("get_derivatives", "fmi2GetDerivatives"),
                                         ("set_real", "fmi2SetReal"),
                                         ("get_real", "fmi2GetReal"),
                                         ("completed_step", "fmi2CompletedIntegratorStep")):
                setattr(loop, field_name, pointers[function] or 0)
            md = plant.model_description.modelExchange
            loop.call_completed = int(not md.completedIntegratorStepNotNeeded)
            loop.nx = self.nx
            loop.actuator_vr = self.input_vr
            loop.position_index = loop.velocity_index = -1
            loop.plain = 1
            loop.max_steps = MAX_STEPS
        loop.rtol = plant.tolerance * TOLERANCE_FACTOR
        loop.h, loop.steps, loop.rejected, loop.evaluations = 0.0, 0, 0, 0
        loop.peak = loop.saturated = 0.0
        self.loop = loop

    def advance(self, points: list[float], levels: list[float]) -> None:
        """Integrate through ``points``, the input at ``levels[k]`` up to ``points[k]``."""
        loop = self.loop
        loop.time = self.time
        pts = (ctypes.c_double * len(points))(*points)
        lvl = (ctypes.c_double * len(levels))(*levels)
        status = native.run_model_exchange(self.native, self.fmu, loop, pts, lvl, self.xc,
                                           len(self.xc))
        self.time = loop.time
        if status != native.OK:
            raise self.fmu.failure(loop.message.decode(errors="replace"))

    def read(self, r: float, vrs: list[int]) -> list[float]:
        """The values of ``vrs`` now, the FMU at the run's states and the input at ``r``."""
        values = (ctypes.c_double * len(vrs))()
        status = self.native.cosim_read(ctypes.byref(self.loop), r, self.xc,
                                        (ctypes.c_uint * len(vrs))(*vrs), len(vrs), values)
        if status:
            raise self.fmu.failure(self.loop.message.decode(errors="replace"))
        return values[:]

    def result(self, stop_time: float, r: float) -> RunResult:
        plant, reads = self.plant, self.plant.reads
        values = self.read(r, reads["vrs"])
        named = dict(zip(reads["names"], values))
        bad = [n for n, v in named.items() if not math.isfinite(v)]
        if bad:
            raise SimulationFailed(f"{plant.name} returned non-finite values for {', '.join(bad)} "
                                   f"at t = {self.time:g} with {plant.describe_parameters()}")
        n = len(values) - self.nx
        return RunResult(stop_time, r, dict(zip(reads["names"][n:], values[n:])),
                         dict(zip(reads["names"][:n], values[:n])))

    def settle(self, window: Window, result: RunResult):
        """The run continued over ``window`` with the input held (as Plant's runs do)."""
        expression = parse_expression(window.output)
        names = expression.plant_names
        vrs = [self.plant.variable(n).value_reference for n in names]
        r = result.reference

        def output(readings) -> float:
            return float(expression.evaluate({**dict(zip(names, readings)), REFERENCE: r}))

        def step(end: float) -> tuple[float, np.ndarray]:
            self.advance([end], [r])
            return output(self.read(r, vrs)), np.array(self.xc[:])

        return continue_over(window, result.time, output([result[n] for n in names]),
                             np.array(self.xc[:]), step, self.plant)
