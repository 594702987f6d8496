"""A bare plant FMU and cosim's controller as one closed loop (the paper's Sect. 5), seen from
above as a plant whose one input is the controller's reference ``r``.

``ClosedLoop`` has the methods of cosim.fmi.plant.Plant that the rest of cosim uses (set parameters,
run a shaped reference to T, the model functions for linearization), so samples, modes, costs,
the optimizer and the evaluation run unchanged on it.

- Model Exchange plants: exact coupling. The plant's states and the controller's are one ODE,
  integrated with error control (Dormand-Prince 5(4), the pair the bundled FMUs' Co-Simulation
  uses) and restarted at every switching time of the shaper. The loop runs in compiled code
  (cosim.control.native) calling the FMU binary's own functions; in Python where that cannot be built
  (the runs themselves: cosim.control.runs).
- Co-Simulation plants: the loop is closed at communication points (``[controller] step``,
  default ``STEP_FRACTION`` of the fastest closed-loop mode's period), in the best coupling the
  FMU allows (``COUPLINGS``, ``ClosedLoop.coupling``):

  * ``interpolated`` where the FMU (FMI 2.0) declares canInterpolateInputs, a
    maxOutputDerivativeOrder of at least 1 and canGetAndSetFMUstate and the measured signals
    are outputs (the bundled bare plants): each step is predicted with the force's slope at its
    start (input derivatives; the slope from the measured signals' output derivatives),
    the law evaluated at its end, the FMU rolled back and the step taken again with the cubic
    through the force and its slope at both ends. Third order in the step, two doSteps a step.
  * ``extrapolated`` otherwise, where the FMU has Model Exchange to find the closed loop's modes
    from and the fastest mode's |eigenvalue| times the step is at most EXTRAPOLATION_LIMIT: the
    measured position and rate extrapolated linearly from the last point to the middle of the
    step, their force held. Second order, the cost of holding the force; its stability region on
    a fast real mode is half the held force's (measured: a real mode at -50 /s diverges from a
    step of 0.03 s, where the held force stays within 1e-3), hence the limit.
  * ``held`` otherwise: without Model Exchange (no modes to check the step against), with a mode
    too fast for the extrapolation, with the filtered derivative (the filter is advanced with the
    position held), or when asked for (``coupling_override``): the force at the step's start
    held. First order.
- The linearization is the plant's Model Exchange functions composed with the control law
  (``ClosedLoopFunctions``); the closed loop's energy output is the plant's energy plus the
  controller's virtual spring 0.5 kp (position - r)^2, so M and K, the modes and the modal
  weights follow as for a loop compiled into the FMU.

Every run also reports its actuator demand: the peak |u| over the run and, with a ``limit``,
the time spent saturated (``ClosedLoopResult``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from cosim.control.controller import GAINS, REFERENCE, Controller
from cosim.control.runs import ClosedLoopResult, CoSimulationRun, ModelExchangeRun, native_library
from cosim.errors import BadInput
from cosim.fmi.plant import Plant, Variable
from cosim.run.schedule import restart_point, run_schedule, switch_points
from cosim.run.settle import Window
from cosim.shapers.filter import Shaper

__all__ = ["COUPLINGS", "ClosedLoop", "ClosedLoopFunctions", "ClosedLoopResult",
           "ControllerError", "EXTRAPOLATION_LIMIT", "STEP_FRACTION", "coupling_of"]

# Default Co-Simulation communication step: this fraction of the fastest mode's period.
STEP_FRACTION = 1 / 50
# The extrapolated coupling only where the closed loop's fastest |eigenvalue| x step is at most
# this (half its stability limit on the real axis: measured, the error there is still far below
# the held force's, and grows past it by |eigenvalue| x step = 1)
EXTRAPOLATION_LIMIT = 0.5
# The Co-Simulation couplings (cosim.control.runs.CoSimulationRun): name -> (what it does, its
# order in the step)
COUPLINGS = {
    "held": ("the force held over each step", 1),
    "extrapolated": ("the measured signals extrapolated linearly to each step's middle, their "
                     "force held", 2),
    "interpolated": ("predictor-corrector steps, the force a cubic through FMI input derivatives, "
                     "rolled back through the FMU state", 3),
}
_OWN = object()  # model_functions' default: the loop's own energy output


class ControllerError(BadInput):
    """A ``[controller]`` that does not fit its plant; ``key`` is the key to fix."""

    def __init__(self, key: str | None, message: str):
        super().__init__(message)
        self.key = key


def loop_interface(fmu, interface: str | None) -> str | None:
    """The interface a loop around ``fmu`` runs through: the given one, else Model Exchange
    where the FMU has it (exact coupling), else what the plant chooses."""
    if interface is not None:
        return interface
    with Plant(fmu) as plant:
        return "ModelExchange" if "ModelExchange" in plant.kinds else None


def open_plant(fmu, controller: Controller | None = None, energy: str | None = "E",
               check: Callable[[Plant], None] | None = None, **options):
    """The plant a run drives: the FMU's ``Plant`` (``options`` are its keyword arguments), closed
    by ``controller`` into a ``ClosedLoop`` that owns it where one is given. ``check`` is first
    called with the bare plant (and may refuse it); the plant is closed if anything fails."""
    from cosim.control.plain import CompiledPlant

    # a bare plant's Model Exchange runs go through the compiled loop too (cosim.control.plain)
    plant = Plant(fmu, **options) if controller is not None else CompiledPlant(fmu, **options)
    try:
        if check is not None:
            check(plant)
        if controller is None:
            return plant
        return ClosedLoop(plant, controller, energy, owns=True)
    except BaseException:
        plant.close()
        raise


def coupling_of(fmu, controller: Controller, parameters: dict[str, float] | None = None,
                step: float | None = None) -> str | None:
    """The coupling (a COUPLINGS name) a Co-Simulation loop of ``controller`` around ``fmu``
    takes at ``parameters`` and the communication ``step`` (default: the controller's, else the
    default step), for the report's words on it; None where the FMU cannot tell (unreadable, or
    no Co-Simulation)."""
    if step is not None:
        controller = dataclasses.replace(controller, step=step)
    try:
        with Plant(fmu, interface="CoSimulation") as plant:
            loop = ClosedLoop(plant, controller)
            loop.set_parameters(dict(parameters or {}))
            return loop.coupling(loop.current_controller())
    except Exception:  # the report says less, it does not fail
        return None


def check_controller(controller: Controller, plant: Plant) -> None:
    """ControllerError unless the controller's names fit the plant: the actuator a real input,
    the measured signals outputs or states (not inputs)."""
    for key in ("actuator", "position", "velocity"):
        name = getattr(controller, key)
        if name is None:
            continue
        try:
            variable = plant.variable(name)
        except BadInput as error:
            raise ControllerError(key, str(error)) from None
        if variable.type not in ("Real", "Float64"):
            raise ControllerError(key, f"{name!r} is of type {variable.type}, not a real variable")
        if key == "actuator":
            if variable.causality != "input":
                inputs = ", ".join(v.name for v in plant.inputs) or "none"
                raise ControllerError(key, f"{name!r} in {plant.name} is {_a(variable.causality)} "
                                      f"variable, not an input (real inputs: {inputs})")
        else:
            measurable = variable.causality == "output" or name in plant.states
            if not measurable:
                choices = ", ".join([v.name for v in plant.outputs] + list(plant.states))
                raise ControllerError(key, f"{name!r} in {plant.name} is {_a(variable.causality)} "
                                      f"variable; the controller measures an output or a state "
                                      f"({choices})")
    if controller.position == controller.actuator or controller.velocity == controller.actuator:
        raise ControllerError("position", "the controller cannot measure its own actuator")


def _a(word: str) -> str:
    return f"{'an' if word[:1] in 'aeiou' else 'a'} {word}"


class ClosedLoop:
    """``plant`` closed by ``controller``: a plant whose input is the reference ``r``.

    ``energy``: the plant's energy output; in the closed loop it carries the controller's
    virtual spring too. ``owns``: close the plant with this loop."""

    closed_loop = True

    def __init__(self, plant: Plant, controller: Controller, energy: str | None = "E",
                 owns: bool = False):
        check_controller(controller, plant)
        self.plant = plant
        self.controller = controller
        self.owns = owns
        self.energy = energy if energy in {v.name for v in plant.outputs} else None
        self.path, self.name, self.interface = plant.path, plant.name, plant.interface
        self.kinds, self.fmi_version = plant.kinds, plant.fmi_version
        self.model_name = f"{plant.model_name} + {controller.kind.upper()}"
        self.default_experiment, self.tolerance = plant.default_experiment, plant.tolerance
        actuator = plant.variables[controller.actuator]
        gains = [Variable(g, -1, "Real", "parameter", "tunable", getattr(controller, g), 0.0,
                          None, None, f"controller gain {g}")
                 for g in (GAINS if controller.kind == "pid" else GAINS[:2])]
        self.reference = Variable(REFERENCE, -1, "Real", "input", "continuous", 0.0,
                                  description="the controller's reference")
        self.force = Variable(actuator.name, actuator.value_reference, actuator.type, "output",
                              "continuous", unit=actuator.unit,
                              description=f"the controller's force on {actuator.name}")
        self.variables = {**plant.variables, **{g.name: g for g in gains},
                          REFERENCE: self.reference, actuator.name: self.force}
        self.parameters = [*plant.parameters, *gains]
        self.calculated_parameters = plant.calculated_parameters
        self.inputs = [self.reference]
        self.outputs = [*plant.outputs, self.force]
        self.states = [*plant.states, *controller.states]
        self._gains: dict[str, float] = {}
        self._steps: dict[tuple, float] = {}
        self._eigenvalues: dict[tuple, np.ndarray] = {}
        self._aliases: dict[str, str] | None = None
        self._layouts: dict[Controller, dict] = {}
        self.loop_structs: dict[tuple, object] = {}
        # a Co-Simulation coupling to use instead of the best one (a COUPLINGS name), or None
        self.coupling_override: str | None = None
        if plant.interface == "ModelExchange" and (plant.model_description.numberOfEventIndicators or 0) > 0:
            raise BadInput(f"{plant.name} has event indicators, which cosim's Model Exchange "
                           "loop does not locate; close the loop through Co-Simulation "
                           "([plant] interface = \"CoSimulation\")")

    # -- what the loop is ----------------------------------------------------------------

    @property
    def input(self) -> Variable:
        return self.reference

    def variable(self, name: str, causality=None) -> Variable:
        if name not in self.variables:
            return self.plant.variable(name, causality)  # its message, with close names
        variable = self.variables[name]
        wanted = (causality,) if isinstance(causality, str) else causality
        if wanted is not None and variable.causality not in wanted:
            raise BadInput(f"{name!r} in the closed loop of {self.name} is a "
                           f"{variable.causality} variable, not {' or '.join(wanted)}")
        return variable

    def set_parameters(self, values: dict[str, float]) -> None:
        gains = {k: v for k, v in values.items() if k in self.variables
                 and self.variables[k].value_reference == -1 and k != REFERENCE}
        for name, value in gains.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                    value > 0 and math.isfinite(value)):
                raise BadInput(f"controller gain {name} must be a positive number, not {value!r}")
        self.plant.set_parameters({k: v for k, v in values.items() if k not in gains})
        self._gains.update({k: float(v) for k, v in gains.items()})

    @property
    def parameter_values(self) -> dict[str, float]:
        return {**self.plant.parameter_values, **self._gains}

    def current_controller(self) -> Controller:
        """The controller with the gains set so far; BadInput if one is missing."""
        controller = self.controller.with_gains(self._gains)
        controller.check_gains()
        return controller

    # -- running -------------------------------------------------------------------------

    def run(self, shaper: Shaper | None = None, stop_time: float | None = None,
            initial: float = 0.0, final: float = 1.0, trajectory=None,
            window: Window | None = None) -> ClosedLoopResult:
        """As cosim.fmi.plant.Plant.run, with the shaper driving the reference ``r`` (and the run
        continued over the settle ``window`` with r held)."""
        shaper, stop_time, points, record = run_schedule(
            shaper, stop_time, trajectory, self.default_experiment.get("stop_time", 1.0))
        run = self._start(stop_time + (window.duration if window else 0.0), shaper, initial,
                          final)
        levels = [shaper.level(t, initial, final) for t in [0.0, *points[:-1]]]
        if record is None:
            run.advance(points, levels)
            return run.settle(run.finish(stop_time, shaper.level(points[-1], initial, final)),
                              window)
        wanted = {float(t) for t in record}
        rows = [run.row(0.0, levels[0])] if 0.0 in wanted else []
        for point, level in zip(points, levels):
            run.advance([point], [level])
            if point in wanted:
                rows.append(run.row(point, shaper.level(point, initial, final)))
        result = run.finish(stop_time, shaper.level(points[-1], initial, final))
        names = ["time", REFERENCE, *(v.name for v in self.outputs), *self.states]
        result.trajectory = np.array([tuple(r) for r in rows], dtype=[(n, float) for n in names])
        return run.settle(result, window)

    def run_family(self, base: Shaper, variants: list[Shaper], stop_time: float,
                   initial: float = 0.0, final: float = 1.0,
                   window: Window | None = None) -> list[ClosedLoopResult]:
        """As cosim.fmi.plant.Plant.run_family: a Co-Simulation plant that can get and set its
        state restarts each variant at the last switching time it shares with ``base``;
        otherwise (and through Model Exchange, where a run is cheap) the runs are separate."""
        stop_time = float(stop_time)
        if not (self.interface == "CoSimulation" and self.plant.can_restore()):
            return [self.run(s, stop_time, initial, final, window=window)
                    for s in [base, *variants]]
        run = self._start(stop_time + (window.duration if window else 0.0), base, initial, final)
        saved = {}
        try:
            saved[0.0] = run.save()
            points = switch_points(base, stop_time)
            levels = [base.level(t, initial, final) for t in [0.0, *points[:-1]]]
            for k, point in enumerate(points):
                run.advance([point], [levels[k]])
                saved[point] = run.save()
            results = [run.settle(run.finish(stop_time, base.level(stop_time, initial, final)),
                                  window)]
            for variant in variants:
                restart = restart_point(base, variant, stop_time, initial, final)
                if restart is None:
                    results.append(results[0])
                    continue
                run.restore(saved[restart])
                later = [p for p in switch_points(variant, stop_time) if p > restart]
                levels = [variant.level(t, initial, final) for t in [restart, *later[:-1]]]
                run.advance(later, levels)
                results.append(run.settle(
                    run.finish(stop_time, variant.level(stop_time, initial, final)), window))
            return results
        finally:
            for state in saved.values():
                run.release(state)

    def measured_states(self) -> dict[str, str]:
        """Measured outputs that are one of the plant's states under another name (equal at
        random states): the compiled loop reads the state instead of asking the FMU for its
        outputs, which would evaluate the whole model once more per right-hand side."""
        if self._aliases is None:
            self._aliases = {}
            names = [n for n in (self.controller.position, self.controller.velocity)
                     if n is not None and n not in self.plant.states]
            if names and "ModelExchange" in self.kinds:
                functions = self.plant.model_functions(energy_output=None,
                                                       inputs=[self.controller.actuator])
                try:
                    rng = np.random.default_rng(7)
                    points = [rng.uniform(-1.0, 1.0, len(functions.states)) for _ in range(2)]
                    values = [functions.output_values(x, np.zeros(1)) for x in points]
                    for name in names:
                        j = functions.outputs.index(name)
                        same = [s for i, s in enumerate(functions.states)
                                if all(v[j] == x[i] for v, x in zip(values, points))]
                        if len(same) == 1:
                            self._aliases[name] = same[0]
                finally:
                    functions.close()
        return self._aliases

    def layout(self, controller: Controller) -> dict:
        """What every run with ``controller`` reads and writes, worked out once."""
        if controller not in self._layouts:
            v = self.plant.variables
            names = [v.name for v in self.plant.outputs]
            self._layouts[controller] = {
                "vrs": (v[controller.actuator].value_reference,
                        v[controller.position].value_reference,
                        v[controller.velocity or controller.position].value_reference),
                "read": [*(x.value_reference for x in self.plant.outputs),
                         *(v[n].value_reference for n in self.plant.states)],
                "energy": names.index(self.energy) if self.energy else None,
                "states": [*self.plant.states, *controller.states],
                "outputs": [*names, controller.actuator],
            }
        return self._layouts[controller]

    def _start(self, stop_time: float, shaper: Shaper, initial: float,
               final: float) -> ModelExchangeRun | CoSimulationRun:
        controller = self.current_controller()
        native = native_library()
        if self.interface == "ModelExchange":
            return ModelExchangeRun(self, controller, stop_time, initial, native)
        return CoSimulationRun(self, controller, stop_time, initial, native, self.step(controller),
                               self.coupling(controller))

    def coupling(self, controller: Controller | None = None) -> str:
        """The Co-Simulation coupling of runs with ``controller`` (a COUPLINGS name): the
        override where one is set, else ``interpolated`` where the FMU offers what it needs (see
        the module docstring), ``held`` with the filtered derivative, else ``extrapolated``."""
        if self.coupling_override is not None:
            if self.coupling_override not in COUPLINGS:
                raise BadInput(f"no Co-Simulation coupling {self.coupling_override!r}; "
                               f"known: {', '.join(COUPLINGS)}")
            return self.coupling_override
        controller = controller or self.controller
        if controller.filtered:
            return "held"
        cs = self.plant.model_description.coSimulation
        outputs = {v.name for v in self.plant.outputs}
        if (str(self.fmi_version).startswith("2") and cs is not None
                and cs.canInterpolateInputs and (cs.maxOutputDerivativeOrder or 0) >= 1
                and cs.canGetAndSetFMUstate
                and {controller.position, controller.velocity} <= outputs):
            return "interpolated"
        if "ModelExchange" not in self.kinds:
            return "held"
        try:
            fastest = float(np.max(np.abs(self.eigenvalues()), initial=0.0))
            step = self.step(controller)
        except BadInput:
            return "held"
        return "extrapolated" if fastest * step <= EXTRAPOLATION_LIMIT else "held"

    def step(self, controller: Controller | None = None) -> float:
        """The Co-Simulation communication step: ``[controller] step``, or STEP_FRACTION of the
        period of the fastest closed-loop mode at the current parameters (from the Model
        Exchange linearization)."""
        controller = controller or self.current_controller()
        if controller.step is not None:
            return controller.step
        key = tuple(sorted(self.parameter_values.items()))
        if key not in self._steps:
            self._steps[key] = STEP_FRACTION * 2 * math.pi / self.fastest_frequency()
        return self._steps[key]

    def fastest_frequency(self) -> float:
        """The largest |eigenvalue| [rad/s] among the closed loop's oscillatory modes (all
        modes where none oscillates) at the equilibrium of r = 0."""
        if "ModelExchange" not in self.kinds:
            raise BadInput(f"{self.name} has no Model Exchange interface to find its modes from; "
                           "give the communication step as [controller] step")
        eigenvalues = self.eigenvalues()
        oscillating = eigenvalues[np.abs(eigenvalues.imag) > 1e-9 * np.abs(eigenvalues)]
        chosen = oscillating if oscillating.size else eigenvalues
        fastest = float(np.max(np.abs(chosen), initial=0.0))
        if not fastest > 0:
            raise BadInput(f"the closed loop of {self.name} has no mode to take the "
                           "communication step from; give it as [controller] step")
        return fastest

    def eigenvalues(self) -> np.ndarray:
        """The closed loop's eigenvalues at the equilibrium of r = 0 at the current parameters
        and gains (from the Model Exchange linearization), worked out once for each."""
        controller = dataclasses.replace(self.current_controller(), step=None)
        key = (controller, tuple(sorted(self.parameter_values.items())))
        if key not in self._eigenvalues:
            from cosim.modes.linearize import linearize

            functions = self.model_functions(energy_output=None)
            try:
                self._eigenvalues[key] = np.linalg.eigvals(
                    np.asarray(linearize(functions, np.zeros(1)).A))
            finally:
                functions.close()
        return self._eigenvalues[key]

    # -- linearization -------------------------------------------------------------------

    def model_functions(self, energy_output: str | None = _OWN) -> ClosedLoopFunctions:
        """The closed loop's right-hand side and outputs (cosim.modes.linearize's ModelFunctions)
        at the parameters set so far: the plant's Model Exchange functions composed with the
        control law. ``energy_output``: default the loop's own energy output, None for none."""
        controller = self.current_controller()
        functions = self.plant.model_functions(energy_output=None,
                                               inputs=[controller.actuator])
        if energy_output is _OWN:
            energy_output = self.energy
        energy = energy_output if energy_output in {v.name for v in self.plant.outputs} else None
        # the loop's energy output carries the virtual spring whether or not M, K are wanted
        # about an equilibrium the drive holds without saturating, the limit plays no part
        # (and the clipped law's flat regions would stall the equilibrium's root finding)
        unlimited = dataclasses.replace(controller, limit=None)
        return ClosedLoopFunctions(functions, unlimited, self.plant, energy, self.energy)

    # -- lifetime ------------------------------------------------------------------------

    def close(self) -> None:
        if self.owns:
            self.plant.close()

    def __enter__(self) -> ClosedLoop:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"ClosedLoop({self.plant!r}, {self.controller.describe()})"


class ClosedLoopFunctions:
    """The closed loop as functions of its states (the plant's, then the controller's) and
    its input r (cosim.modes.linearize.ModelFunctions): the plant's functions composed with the
    control law; the energy output gains the controller's virtual spring 0.5 kp (p - r)^2."""

    def __init__(self, functions, controller: Controller, plant: Plant, energy: str | None,
                 loop_energy: str | None = None):
        """``energy``: the energy output for M and K (or None); ``loop_energy``: the output
        that carries the virtual spring (default ``energy``)."""
        self._plant = functions
        self.controller = controller
        self.states = [*functions.states, *controller.states]
        self.inputs = [REFERENCE]
        self.outputs = [*functions.outputs, controller.actuator]
        self.energy_output = energy
        self.positions, self.rates = list(functions.positions), list(functions.rates)
        n = len(controller.states)
        self.nominals = np.concatenate([functions.nominals, np.ones(n)])
        self.start_states = np.concatenate([functions.start_states, np.zeros(n)])
        self._nx = len(functions.states)
        self._measure = {}
        for key in ("position", "velocity"):
            name = getattr(controller, key)
            if name is None:
                continue
            self._measure[key] = (("state", functions.states.index(name)) if name in plant.states
                                  else ("output", functions.outputs.index(name)))
        loop_energy = loop_energy or energy
        self._energy = functions.outputs.index(loop_energy) if loop_energy else None

    def _signals(self, xp: np.ndarray, xc: np.ndarray) -> tuple[float, float]:
        values = None
        measured = {}
        for key, (where, index) in self._measure.items():
            if where == "state":
                measured[key] = float(xp[index])
            else:
                if values is None:  # the measured outputs must not feed through from u
                    values = self._plant.output_values(xp, np.zeros(1))
                measured[key] = float(values[index])
        velocity = self.controller.measured_velocity(measured.get("velocity"), xc)
        return measured["position"], velocity

    def _force(self, x, u) -> tuple[np.ndarray, np.ndarray, float, float, float]:
        x = np.asarray(x, dtype=float)
        xp, xc = x[: self._nx], x[self._nx:]
        r = float(np.atleast_1d(u)[0])
        p, v = self._signals(xp, xc)
        force = float(self.controller.force(r, p, v, self.controller.integral(xc)))
        return xp, xc, r, p, force

    def derivatives(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        xp, xc, r, p, force = self._force(x, u)
        plant = self._plant.derivatives(xp, np.array([force]))
        return np.concatenate([plant, self.controller.state_derivatives(r, p, xc)])

    def output_values(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        xp, xc, r, p, force = self._force(x, u)
        values = np.array(self._plant.output_values(xp, np.array([force])), dtype=float)
        if self._energy is not None:
            values[self._energy] += self.controller.virtual_spring(r, p)
        return np.append(values, force)

    def directional_jacobians(self, x, u):
        """(A, B, C, D) of the closed loop composed from the plant's linearization (its
        directional derivatives, else central differences) and the control law's: with
        u_a = Kx x + Kc x_c + Kr r the actuator's force (zero gains where it is saturated),
        A = [[A_p + B_p Kx, B_p Kc], [controller rows]], B = [[B_p Kr], [controller column]],
        C = [[C_p + D_p Kx, D_p Kc], [Kx, Kc]], D = [[D_p Kr], [Kr]], and the energy row gains
        the gradient of the virtual spring. The measured signals are taken as having no direct
        feedthrough from the actuator (as ``derivatives`` evaluates them)."""
        from cosim.modes.linearize import finite_difference_jacobians

        x = np.asarray(x, dtype=float)
        xp, xc, r, p, force = self._force(x, u)
        c, nx, nc = self.controller, self._nx, len(self.controller.states)
        plant = self._plant.directional_jacobians(xp, np.array([force]))
        if plant is None:
            plant = finite_difference_jacobians(self._plant, xp, np.array([force]))
        Ap, Bp, Cp, Dp = (np.asarray(m, dtype=float) for m in plant)
        rows = {"state": np.eye(nx), "output": Cp}
        where, index = self._measure["position"]
        cp = rows[where][index]
        cv = np.zeros(nx)
        if not c.filtered:
            where, index = self._measure["velocity"]
            cv = rows[where][index]
        Kx, Kc, Kr = -c.kp * cp - c.kd * cv, np.zeros(nc), c.kp
        if c.kind == "pid":
            Kc[0] = c.ki
        if c.filtered:
            Kc[-1] = -c.kd
        if c.limit is not None and abs(force) >= c.limit:  # clipped: the force does not move
            Kx, Kc, Kr = np.zeros(nx), np.zeros(nc), 0.0
        b, d = Bp[:, 0], Dp[:, 0]
        A = np.zeros((nx + nc, nx + nc))
        A[:nx, :nx] = Ap + np.outer(b, Kx)
        A[:nx, nx:] = np.outer(b, Kc)
        B = np.zeros((nx + nc, 1))
        B[:nx, 0] = b * Kr
        i = 0
        if c.kind == "pid":  # integral' = r - p
            A[nx, :nx], B[nx, 0], i = -cp, 1.0, 1
        if c.filtered:  # pf' = vf, vf' = (p - pf - 2 tau vf) / tau^2
            tau = c.filter_time
            A[nx + i, nx + i + 1] = 1.0
            A[nx + i + 1, :nx] = cp / tau**2
            A[nx + i + 1, nx + i] = -1.0 / tau**2
            A[nx + i + 1, nx + i + 1] = -2.0 / tau
        C = np.vstack([np.hstack([Cp + np.outer(d, Kx), np.outer(d, Kc)]),
                       np.concatenate([Kx, Kc])[None, :]])
        D = np.append(d * Kr, Kr)[:, None]
        if self._energy is not None:
            C[self._energy, :nx] += c.kp * (p - r) * cp
            D[self._energy, 0] -= c.kp * (p - r)
        return A, B, C, D

    def close(self) -> None:
        self._plant.close()
