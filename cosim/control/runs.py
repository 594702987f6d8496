"""One run of a closed loop (cosim.control.loop): the plant's coupled FMU instance and the
controller's states, advanced from communication point to communication point.

- ``ModelExchangeRun``: Model Exchange, exact coupling: the plant's states and the controller's are one ODE,
  integrated by the compiled loop (cosim.control.native: Dormand-Prince 5(4) in C calling the FMU's own
  functions) or, where that cannot be had, by scipy's RK45 over a Python right-hand side.
- ``CoSimulationRun``: Co-Simulation, closed at communication points in the coupling the loop
  chose (cosim.control.loop.COUPLINGS): the force held over each step (order one), the measured
  signals extrapolated to the step's middle (order two), or a predictor-corrector step with the
  force interpolated through FMI's input and output derivatives and rolled back through the FMU
  state (order three); in C or in Python likewise, step for step the same FMU calls.

Both track the actuator's demand (the peak |u| and the time at the limit) and continue over a
settle window after T as cosim.fmi.plant.Plant's runs do.
"""

from __future__ import annotations

import ctypes
import math
import warnings
from dataclasses import dataclass

import numpy as np

from cosim.common.expression import REFERENCE, parse_expression
from cosim.control.controller import Controller
from cosim.errors import SimulationFailed
from cosim.run.schedule import MERGE_INTERVAL, RunResult
from cosim.run.settle import Window, continue_over

# The Model Exchange loop integrates at the plant's own tolerance with the Dormand-Prince pair and
# step control of the bundled FMUs' Co-Simulation, so a bare plant closed here and the same loop
# compiled into an FMU take the same steps (tests/test_closedloop.py: equal to the last bit).
TOLERANCE_FACTOR = 1.0
MAX_STEPS = 50_000_000
_ME_FUNCTIONS = ["fmi2SetTime", "fmi2SetContinuousStates", "fmi2GetDerivatives", "fmi2SetReal",
                 "fmi2GetReal", "fmi2CompletedIntegratorStep"]
_CS_FUNCTIONS = ["fmi2SetReal", "fmi2GetReal", "fmi2DoStep"]
# what the interpolated coupling calls besides
_INTERPOLATING = ["fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate",
                  "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives"]
_WARNED: set[str] = set()


@dataclass
class ClosedLoopResult(RunResult):
    """A run's end (cosim.run.schedule.RunResult) and its actuator demand over the run: the peak |u|
    and the time |u| sat at the limit."""

    actuator_peak: float = 0.0
    saturated_time: float = 0.0


def native_library():
    from cosim.control import native

    library = native.library()
    if library is None and "native" not in _WARNED:
        _WARNED.add("native")
        warnings.warn(f"cosim's compiled closed loop is unavailable ({native.unavailable()}); "
                      "the loop runs in Python, about a hundred times slower", RuntimeWarning,
                      stacklevel=4)
    return library


class LoopRun:
    """One run of a closed loop (``loop``, the cosim.control.loop.ClosedLoop that starts it): the
    plant's instance driven step by step and the controller's states."""

    def __init__(self, loop, controller: Controller, stop_time: float,
                 initial: float, native):
        self.loop, self.controller, self.plant = loop, controller, loop.plant
        layout = loop.layout(controller)
        self.actuator_vr, self.position_vr, self.velocity_vr = layout["vrs"]
        self.read_vrs, self.energy_index = layout["read"], layout["energy"]
        self.state_names, self.output_names = layout["states"], layout["outputs"]
        self.fmu = self.plant.loop_instance(stop_time, {controller.actuator: 0.0})
        self.time = 0.0
        self.peak = 0.0
        self.saturated = 0.0
        self.native = native
        self.controller_states = np.zeros(len(self.state_names) - len(self.plant.states))
        if controller.filtered:  # the filter starts at rest on the measured position
            self.controller_states[-2] = self.fmu.get_real([self.position_vr])[0]

    def advance(self, points: list[float], levels: list[float]) -> None:
        """Carry the run through ``points``, the reference at ``levels[k]`` up to ``points[k]``:
        integrated (Model Exchange) or stepped (Co-Simulation), in C where the subclass built
        the loop's struct, else in Python."""
        if self.struct is not None:
            self._advance_native(points, levels)
        else:
            self._advance_python(points, levels)

    def measured(self) -> tuple[float, float]:
        p, v = self.fmu.get_real([self.position_vr, self.velocity_vr])
        return p, self.controller.measured_velocity(v, self.controller_states)

    def force_now(self, r: float) -> tuple[float, float]:
        p, v = self.measured()
        return p, float(self.controller.force(r, p, v,
                                              self.controller.integral(self.controller_states)))

    def finish(self, stop_time: float, r: float) -> ClosedLoopResult:
        """The result at the end: the force for the final reference applied, then the plant's
        states and outputs read (the loop's energy with the virtual spring)."""
        values = self.row(stop_time, r)[2:]
        n = len(self.output_names)
        outputs = dict(zip(self.output_names, values[:n]))
        states = dict(zip(self.state_names, values[n:]))
        bad = [n for n, v in {**states, **outputs}.items() if not math.isfinite(v)]
        if bad:
            raise SimulationFailed(f"{self.plant.name} returned non-finite values for "
                                   f"{', '.join(bad)} at t = {self.time:g} with "
                                   f"{self.plant.describe_parameters()}")
        return ClosedLoopResult(stop_time, r, states, outputs, actuator_peak=self.peak,
                                saturated_time=self.saturated)

    def settle(self, result: ClosedLoopResult, window: Window | None) -> ClosedLoopResult:
        """Continue the run from its end over ``window`` with r held at its final value, and put
        what the output did there in ``result.residual`` (as cosim.fmi.plant.Plant's runs do): the
        output at each communication point of the window, and between them the window's
        linear increments from the closed loop's state there (cosim.run.settle.continue_over)."""
        if window is None:
            return result
        # the output may be an expression over the loop's outputs, states and r (held)
        expression = parse_expression(window.output)
        columns = [*self.output_names, *self.state_names]
        indices = [columns.index(name) for name in expression.plant_names]
        n, r = len(self.output_names), result.reference

        def output(values) -> float:
            return float(expression.evaluate({**{name: values[i] for name, i in
                                                 zip(expression.plant_names, indices)},
                                              REFERENCE: r}))

        def step(t: float) -> tuple[float, np.ndarray]:
            self.advance([t], [r])
            values = self.row(t, r)[2:]
            return output(values), np.array(values[n:])

        x = np.array([result.states[name] for name in self.state_names])
        result.residual = continue_over(window, result.time,
                                        output([result[name] for name in columns]), x, step,
                                        self.plant)
        return result

    def row(self, t: float, r: float) -> list[float]:
        """time, r, outputs, states now (a recorded point), for the reference r."""
        self._sync()
        p, force = self.force_now(r)
        self.fmu.set_real([self.actuator_vr], [force])
        values = self.fmu.get_real(self.read_vrs)  # the plant's outputs, then its states
        if self.energy_index is not None:
            values[self.energy_index] += self.controller.virtual_spring(r, p)
        n = len(self.plant.outputs)
        return [t, r, *values[:n], force, *values[n:], *self.controller_states]

    def _sync(self) -> None:
        """Bring the FMU's states up to date with the run's (Model Exchange)."""


def _loop_struct(run: LoopRun, functions: list[str], nx: int):
    """The C loop's settings for this run (made once per instance and controller, then only
    its counters reset)."""
    from cosim.control import native

    addresses = run.fmu.addresses(functions)
    if addresses is None:
        if "fmi3" not in _WARNED:
            _WARNED.add("fmi3")
            warnings.warn(f"{run.plant.name} is an FMI {run.plant.fmi_version} FMU and cosim's "
                          "compiled closed loop calls FMI 2.0: the loop runs in Python, about a "
                          "hundred times slower", RuntimeWarning, stacklevel=5)
        return None
    component, pointers = addresses
    c = run.controller
    key = (component, c, nx, tuple(functions))
    loop = run.loop.loop_structs.get(key)
    if loop is not None:
        loop.h, loop.steps, loop.rejected, loop.evaluations = 0.0, 0, 0, 0
        return loop
    loop = native.Loop()
    run.loop.loop_structs = {key: loop}  # the instance of earlier runs is this one, or gone
    loop.component = component
    for field_name, function in (("set_time", "fmi2SetTime"),
                                 ("set_states", "fmi2SetContinuousStates"),
                                 ("get_derivatives", "fmi2GetDerivatives"),
                                 ("set_real", "fmi2SetReal"), ("get_real", "fmi2GetReal"),
                                 ("completed_step", "fmi2CompletedIntegratorStep"),
                                 ("do_step", "fmi2DoStep"), ("get_state", "fmi2GetFMUstate"),
                                 ("set_state", "fmi2SetFMUstate"),
                                 ("free_state", "fmi2FreeFMUstate"),
                                 ("set_input_derivatives", "fmi2SetRealInputDerivatives"),
                                 ("get_output_derivatives", "fmi2GetRealOutputDerivatives")):
        setattr(loop, field_name, pointers.get(function) or 0)
    md = run.plant.model_description.modelExchange
    loop.call_completed = int(md is not None and not md.completedIntegratorStepNotNeeded)
    loop.nx = nx
    loop.actuator_vr, loop.position_vr, loop.velocity_vr = (run.actuator_vr, run.position_vr,
                                                           run.velocity_vr)
    states = run.plant.states
    aliases = run.loop.measured_states() if nx else {}
    position = aliases.get(c.position, c.position)
    velocity = aliases.get(c.velocity, c.velocity)
    loop.position_index = states.index(position) if nx and position in states else -1
    loop.velocity_index = (states.index(velocity)
                           if nx and velocity and velocity in states else -1)
    loop.pid, loop.filtered = int(c.kind == "pid"), int(c.filtered)
    loop.kp, loop.kd, loop.ki = c.kp, c.kd, c.ki or 0.0
    loop.limit = c.limit or 0.0
    loop.tau = c.filter_time if c.filtered else 0.0
    loop.rtol = run.plant.tolerance * TOLERANCE_FACTOR
    loop.h = 0.0
    loop.max_steps = MAX_STEPS
    return loop


def _array(values) -> ctypes.Array:
    return (ctypes.c_double * len(values))(*values)


class ModelExchangeRun(LoopRun):
    """Exact coupling through Model Exchange: one ODE over the plant's and the controller's
    states, restarted at every communication point."""

    def __init__(self, loop, controller, stop_time, initial, native):
        super().__init__(loop, controller, stop_time, initial, native)
        self.nx = self.fmu.nx
        self.x = np.concatenate([self.fmu.continuous_states(), self.controller_states])
        self.struct = _loop_struct(self, _ME_FUNCTIONS, self.nx) if native else None

    def _advance_native(self, points, levels) -> None:
        from cosim.control import native

        x = _array(self.x)
        loop = self.struct
        loop.time = self.time
        loop.peak = self.peak
        loop.saturated = self.saturated
        status = native.run_model_exchange(self.native, self.fmu, loop, _array(points),
                                           _array(levels), x, self.nx)
        self.time, self.peak, self.saturated = loop.time, loop.peak, loop.saturated
        self.x = np.array(x[:])
        if status != native.OK:
            raise self.fmu.failure(loop.message.decode(errors="replace"))
        self.controller_states = self.x[self.nx:]

    def _rhs(self, r: float):
        fmu, c, nx = self.fmu, self.controller, self.nx
        position_index = (self.plant.states.index(c.position)
                          if c.position in self.plant.states else None)

        def rhs(t, x):
            fmu.set_time(t)
            fmu.set_continuous_states(x[:nx])
            p = x[position_index] if position_index is not None else fmu.get_real(
                [self.position_vr])[0]
            xc = x[nx:]
            v = c.measured_velocity(None if c.filtered else fmu.get_real([self.velocity_vr])[0],
                                    xc)
            u = float(c.force(r, p, v, c.integral(xc)))
            fmu.set_real([self.actuator_vr], [u])
            return np.concatenate([fmu.derivatives(), c.state_derivatives(r, p, xc)]), u

        return rhs

    def _advance_python(self, points, levels) -> None:
        """The same loop in Python: scipy's Dormand-Prince (RK45) over the composed right-hand
        side, restarted at every point."""
        from scipy.integrate import solve_ivp

        rtol = self.plant.tolerance * TOLERANCE_FACTOR
        for point, r in zip(points, levels):
            rhs = self._rhs(r)
            if point - self.time > MERGE_INTERVAL * points[-1]:
                solution = solve_ivp(lambda t, x, f=rhs: f(t, x)[0], (self.time, point), self.x,
                                     method="RK45", rtol=rtol, atol=1e-3 * rtol)
                if not solution.success:
                    raise self.fmu.failure(f"the integrator failed: {solution.message}")
                for t, x in zip(solution.t, solution.y.T):
                    u = rhs(t, x)[1]
                    self._track(u, t)
                self.x = solution.y[:, -1].copy()
            self.time = point
            self.controller_states = self.x[self.nx:]

    def _track(self, u: float, t: float) -> None:
        previous = getattr(self, "_last", None)
        limit = self.controller.limit
        saturated = limit is not None and abs(u) >= limit
        if previous is not None and t > previous[0]:
            self.saturated += 0.5 * (t - previous[0]) * (saturated + previous[1])
        self._last = (t, saturated)
        self.peak = max(self.peak, abs(u))

    def _sync(self) -> None:
        if self.struct is None:  # the compiled loop's last evaluation was at these states
            self.fmu.set_continuous_states(self.x[: self.nx])
        self.controller_states = self.x[self.nx:]


class CoSimulationRun(LoopRun):
    """The loop closed at communication points of at most ``step`` in the loop's coupling
    (``held``, ``extrapolated`` or ``interpolated``: cosim.control.loop.ClosedLoop.coupling)."""

    def __init__(self, loop, controller, stop_time, initial, native, step: float,
                 coupling: str = "held"):
        super().__init__(loop, controller, stop_time, initial, native)
        from cosim.control import native as compiled

        self.step = step
        self.coupling = coupling
        # the extrapolated coupling's last point: whether there is one, its p and v, the step
        self.last = (0, 0.0, 0.0, 0.0)
        functions = _CS_FUNCTIONS + (_INTERPOLATING if coupling == "interpolated" else [])
        self.struct = _loop_struct(self, functions, 0) if native else None
        if self.struct is not None:
            self.struct.coupling = compiled.COUPLINGS[coupling]

    def _advance_native(self, points, levels) -> None:
        from cosim.control import native

        nc = len(self.controller_states)
        c = _array(self.controller_states) if nc else (ctypes.c_double * 1)()
        done = ctypes.c_int(0)
        loop = self.struct
        loop.time, loop.peak, loop.saturated = self.time, self.peak, self.saturated
        loop.has_last, loop.last_p, loop.last_v, loop.last_h = self.last
        status = self.native.cosim_cs_run(ctypes.byref(loop), len(points), _array(points),
                                          _array(levels), self.step, c, None, ctypes.byref(done))
        self.time, self.peak, self.saturated = loop.time, loop.peak, loop.saturated
        self.last = (loop.has_last, loop.last_p, loop.last_v, loop.last_h)
        self.controller_states = np.array(c[:nc])
        if status != native.OK:
            raise self.fmu.failure(loop.message.decode(errors="replace"))

    def _advance_python(self, points, levels) -> None:
        step = {"held": self._held, "extrapolated": self._extrapolated,
                "interpolated": self._interpolated}[self.coupling]
        for point, r in zip(points, levels):
            while point - self.time > 1e-12 * max(1.0, point):
                h = min(self.step, point - self.time)
                if point - (self.time + h) < 1e-9 * self.step:
                    h = point - self.time
                step(r, h)
                self.time += h
            self.time = point

    def _law(self, r: float, p: float, v: float, integral: float) -> tuple[float, bool]:
        """The force and whether it is clipped (as the C loop's ``force``)."""
        c = self.controller
        u = c.kp * (r - p) - c.kd * v + (c.ki * integral if c.kind == "pid" else 0.0)
        if c.limit is not None and abs(u) > c.limit:
            return (c.limit if u > 0 else -c.limit), True
        return u, False

    def _track(self, u: float, saturated: bool, h: float) -> None:
        self.peak = max(self.peak, abs(u))
        if saturated:
            self.saturated += h

    def _held(self, r: float, h: float) -> None:
        c = self.controller
        p, u = self.force_now(r)
        self.peak = max(self.peak, abs(u))
        if c.limit is not None and abs(u) >= c.limit:
            self.saturated += h
        self.fmu.set_real([self.actuator_vr], [u])
        self.fmu.do_step(self.time, h)
        self.controller_states = _advance_controller(c, self.controller_states, r, p, h)

    def _extrapolated(self, r: float, h: float) -> None:
        """As the C loop's cs_extrapolated."""
        pid = self.controller.kind == "pid"
        integral = float(self.controller_states[0]) if pid else 0.0
        p, v = self.fmu.get_real([self.position_vr, self.velocity_vr])
        u, saturated = self._law(r, p, v, integral)
        self._track(u, saturated, h)
        pm, vm = p, v
        has, last_p, last_v, last_h = self.last
        if has:
            f = 0.5 * h / last_h
            pm += f * (p - last_p)
            vm += f * (v - last_v)
            u, _ = self._law(r, pm, vm, integral)
        self.fmu.set_real([self.actuator_vr], [u])
        self.fmu.do_step(self.time, h)
        if pid:
            self.controller_states = self.controller_states.copy()
            self.controller_states[0] += (r - pm) * h
        self.last = (1, p, v, h)

    def _rate(self, r: float, p: float, saturated: bool) -> tuple[float, float]:
        """The force's time derivative now (and the position's), as the C loop's force_rate."""
        c = self.controller
        dp, dv = self.fmu.output_derivatives([self.position_vr, self.velocity_vr], [1, 1])
        if saturated:
            return 0.0, dp
        return -c.kp * dp - c.kd * dv + (c.ki * (r - p) if c.kind == "pid" else 0.0), dp

    def _interpolated(self, r: float, h: float) -> None:
        """As the C loop's cs_interpolated: predict with the force's slope, correct with the
        cubic through the force and its slope at both ends of the step."""
        pid = self.controller.kind == "pid"
        integral = float(self.controller_states[0]) if pid else 0.0
        fmu, a = self.fmu, self.actuator_vr
        p0, v0 = fmu.get_real([self.position_vr, self.velocity_vr])
        u0, sat0 = self._law(r, p0, v0, integral)
        self._track(u0, sat0, h)
        fmu.set_real([a], [u0])
        d0, dp0 = self._rate(r, p0, sat0)
        state = fmu.get_state()
        try:
            fmu.set_input_derivatives([a], [1], [d0])
            fmu.do_step(self.time, h)
            p1, v1 = fmu.get_real([self.position_vr, self.velocity_vr])
            u1, sat1 = self._law(r, p1, v1, integral + h * (r - 0.5 * (p0 + p1)))
            fmu.set_real([a], [u1])
            d1, dp1 = self._rate(r, p1, sat1)
            if not (sat0 and sat1 and u0 == u1):
                if sat0 or sat1:
                    poly = [(u1 - u0) / h, 0.0, 0.0]
                else:
                    slope = (u1 - u0) / h
                    poly = [d0, 2.0 * (3.0 * slope - 2.0 * d0 - d1) / h,
                            6.0 * (d0 + d1 - 2.0 * slope) / (h * h)]
                fmu.set_state(state)
                fmu.set_real([a], [u0])
                fmu.set_input_derivatives([a, a, a], [1, 2, 3], poly)
                fmu.do_step(self.time, h)
        finally:
            fmu.free_state(state)
        if pid:
            self.controller_states = self.controller_states.copy()
            if sat0 and sat1 and u0 == u1:
                self.controller_states[0] += (r - 0.5 * (p0 + p1)) * h
            else:
                self.controller_states[0] += (r * h - 0.5 * h * (p0 + p1)
                                              - h * h * (dp0 - dp1) / 12.0)

    def save(self):
        return (self.fmu.get_state(), self.time, self.controller_states.copy(), self.peak,
                self.saturated, self.last)

    def restore(self, saved) -> None:
        state, self.time, states, self.peak, self.saturated, self.last = saved
        self.fmu.set_state(state)
        self.controller_states = states.copy()

    def release(self, saved) -> None:
        self.fmu.free_state(saved[0])


def _advance_controller(c: Controller, states: np.ndarray, r: float, p: float,
                        h: float) -> np.ndarray:
    """The controller's states after a communication step h with the position p held: the
    integral of r - p, and the exact step of the critically damped derivative filter."""
    out = np.array(states, dtype=float)
    if c.kind == "pid":
        out[0] += (r - p) * h
    if c.filtered:
        a = 1.0 / c.filter_time
        e = math.exp(-a * h)
        d, w = out[-2] - p, out[-1]
        out[-2] = p + e * ((1.0 + a * h) * d + h * w)
        out[-1] = e * (-a * a * h * d + (1.0 - a * h) * w)
    return out
