"""The FMI instance layer: one FMU instance of FMI 2.0 or 3.0, either interface, each call of the
standard mapped to one method over fmpy's FMI objects (the only code in cosim that calls them).

A failing call raises ``FmuFailed`` with the FMU's status; the plant above names the sample and
the FMU's last log lines. Model Exchange instances integrate with fmpy's CVode between
communication points; log lines from every instance of the process go through one registered
logger and are routed to their instance by its component environment.
"""

from __future__ import annotations

import functools
from ctypes import byref, c_double
from pathlib import Path

import numpy as np

# CVode's BDF method keeps the local error per step within its tolerance; over a manoeuvre the
# global error grows to about 100 times that (measured on the oscillator against the closed
# form), so the Model Exchange path asks CVode for 1/100 of the tolerance to match Co-Simulation.
CVODE_TOLERANCE_FACTOR = 0.01



@functools.cache
def _fmi_call_exception():
    from fmpy.fmi1 import FMICallException

    return FMICallException


class FmuFailed(Exception):
    """An FMI call returned an error status, or the integrator failed."""


class _NoInput:
    """fmpy's CVode wrapper asks an input object to apply itself; cosim sets inputs itself."""

    def apply(self, time, continuous=True, discrete=True, after_event=False):
        return None


class Instance:
    """One FMU instance, either interface, with the handful of operations cosim needs."""

    provides_directional_derivative = False

    def __init__(self, md, directory: Path, interface: str, log: list[str]):
        self.md = md
        self.interface = interface
        self.log = log
        self.solver = None
        self.nx = md.numberOfContinuousStates if hasattr(md, "numberOfContinuousStates") else 0
        self.nz = md.numberOfEventIndicators or 0
        try:
            self._create(directory)
        except FmuFailed:
            raise
        except Exception as error:
            raise FmuFailed(str(error)) from None

    def call(self, function, *args):
        try:
            return function(*args)
        except (_fmi_call_exception(), RuntimeError) as error:  # an FMI status, or CVode
            raise FmuFailed(str(error)) from None

    def start(self, tolerance, stop_time, values: dict[int, float], continuous: bool = False):
        """Initialize with start ``values`` (value reference -> value); Model Exchange instances
        then enter continuous-time mode, with CVode ready unless ``continuous`` (no runs)."""
        self.tolerance = tolerance
        self._initialize(tolerance, stop_time, values)
        if self.interface == "ModelExchange":
            self.handle_event(entered=True)
            if not continuous:
                self._make_solver()

    def handle_event(self, entered: bool = False) -> None:
        if not entered:
            self.call(self.fmu.enterEventMode)
        while True:
            needed, terminate, *_ = self._update_discrete_states()
            if terminate:
                raise FmuFailed("the FMU asked to terminate the simulation")
            if not needed:
                break
        self.call(self.fmu.enterContinuousTimeMode)

    def completed_step(self) -> bool:
        event, terminate = self.call(self.fmu.completedIntegratorStep)
        if terminate:
            raise FmuFailed("the FMU asked to terminate the simulation")
        return bool(event)

    def directional_derivative(self, unknowns, knowns, seed) -> list[float]:
        return self.call(self.fmu.getDirectionalDerivative, unknowns, knowns, seed)

    def reset(self) -> bool:
        try:
            self.fmu.reset()
        except Exception:  # any failure of the FMU's reset means: use a fresh instance
            return False
        self.solver = None
        return True

    def advance(self, t: float, h: float) -> None:
        if self.interface == "CoSimulation":
            self.do_step(t, h)
        else:
            self._integrate(t, t + h)

    def _integrate(self, t0: float, t1: float) -> None:
        # the input may have jumped at t0: restart the multistep integrator there
        self.call(self.solver.reset, t0)
        t = t0
        while t < t1:
            state_event, _, t = self.call(self.solver.step, t, t1)
            self.call(self.fmu.setTime, t)
            step_event = self.completed_step()
            if state_event or step_event:
                self.handle_event()
                self.call(self.solver.reset, t)

    def _make_solver(self) -> None:
        from fmpy.sundials import CVodeSolver

        fmu = self.fmu
        self.solver = CVodeSolver(
            nx=self.nx,
            nz=self.nz,
            get_x=fmu.getContinuousStates,
            set_x=fmu.setContinuousStates,
            get_dx=self._get_dx_function(),
            get_z=fmu.getEventIndicators,
            get_nominals=fmu.getNominalsOfContinuousStates,
            set_time=fmu.setTime,
            input=_NoInput(),
            startTime=0.0,
            relativeTolerance=self.tolerance * CVODE_TOLERANCE_FACTOR,
            maxNumSteps=1_000_000,
        )

    def nominals(self, n: int) -> np.ndarray:
        values = (c_double * n)()
        self.call(self.fmu.getNominalsOfContinuousStates, values, n)
        return np.array(values[:])

    def derivatives(self, n: int) -> np.ndarray:
        values = (c_double * n)()
        self.call(self._get_dx_function(), values, n)
        return np.array(values[:])

    def set_continuous_states(self, x: np.ndarray) -> None:
        values = (c_double * len(x))(*x)
        self.call(self.fmu.setContinuousStates, values, len(x))

    def discard(self) -> None:
        fmu, self.fmu = getattr(self, "fmu", None), None
        self.solver = None
        if fmu is None:
            return
        try:
            fmu.terminate()
        except Exception:  # an instance in error may refuse to terminate; free it regardless
            pass
        try:
            fmu.freeInstance()
        except Exception:
            pass

    def _logger_message(self, status: int, category: bytes, message: bytes) -> None:
        labels = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"]
        label = labels[status] if 0 <= status < len(labels) else str(status)
        text = message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message)
        self.log.append(f"[{label}] {text}")


# fmpy's logger proxy (it formats the variadic message in C) keeps ONE process-wide Python
# logger, whichever was registered last: so cosim registers one logger that lives as long as the
# process and routes each message to its instance by the componentEnvironment the FMU passes back.
_FMI2_INSTANCES: dict[int, Instance] = {}


_FMI2_LOGGER = None


def _fmi2_logger(logger_type):
    global _FMI2_LOGGER
    if _FMI2_LOGGER is None:

        def route(environment, name, status, category, message):
            instance = _FMI2_INSTANCES.get(environment or 0)
            if instance is not None:
                instance._logger_message(status, category, message)

        _FMI2_LOGGER = logger_type(route)
    return _FMI2_LOGGER


class Fmi2Instance(Instance):
    def get_state(self):
        return self.call(self.fmu.getFMUstate)

    def set_state(self, state) -> None:
        self.call(self.fmu.setFMUstate, state)

    def free_state(self, state) -> None:
        self.call(self.fmu.freeFMUstate, state)

    def discard(self) -> None:
        super().discard()
        _FMI2_INSTANCES.pop(getattr(self, "_log_key", None), None)

    def _create(self, directory: Path) -> None:
        from fmpy.fmi1 import calloc, free
        from fmpy.fmi2 import (
            FMU2Model,
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )
        from fmpy.logging import addLoggerProxy

        element = self.md.coSimulation if self.interface == "CoSimulation" else self.md.modelExchange
        self.provides_directional_derivative = bool(element.providesDirectionalDerivative)
        cls = FMU2Slave if self.interface == "CoSimulation" else FMU2Model
        self.fmu = cls(
            guid=self.md.guid,
            unzipDirectory=str(directory),
            modelIdentifier=element.modelIdentifier,
            instanceName="cosim",
        )
        callbacks = fmi2CallbackFunctions()
        self._log_key = id(self)
        _FMI2_INSTANCES[self._log_key] = self
        callbacks.componentEnvironment = self._log_key
        callbacks.logger = _fmi2_logger(fmi2CallbackLoggerTYPE)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(callbacks))
        self._callbacks = callbacks
        self.fmu.instantiate(callbacks=callbacks, loggingOn=False)
        self.nx = self.md.numberOfContinuousStates

    def _initialize(self, tolerance, stop_time, values: dict[int, float]) -> None:
        fmu = self.fmu
        self.call(fmu.setupExperiment, tolerance, 0.0, stop_time)
        self.set_real(list(values), list(values.values()))
        self.call(fmu.enterInitializationMode)
        self.call(fmu.exitInitializationMode)

    def _update_discrete_states(self):
        return self.call(self.fmu.newDiscreteStates)

    def _get_dx_function(self):
        return self.fmu.getDerivatives

    def do_step(self, t: float, h: float) -> None:
        self.call(self.fmu.doStep, t, h)

    def set_real(self, vrs, values) -> None:
        if vrs:
            self.call(self.fmu.setReal, vrs, values)

    def get_real(self, vrs) -> list[float]:
        return self.call(self.fmu.getReal, vrs) if vrs else []


def _fmi3_provides_directional_derivatives(directory: Path, interface: str) -> bool:
    """FMI 3's providesDirectionalDerivatives of the interface element. fmpy (0.3.32) does not
    keep it (its model description has only FMI 2's providesDirectionalDerivative, which it
    fills for FMI 2 only), so it is read from modelDescription.xml, already parsed by fmpy."""
    import xml.etree.ElementTree as ElementTree

    try:
        root = ElementTree.parse(directory / "modelDescription.xml").getroot()
    except (OSError, ElementTree.ParseError):
        return False
    element = root.find(interface)
    return element is not None and element.get("providesDirectionalDerivatives") in ("true", "1")


class Fmi3Instance(Instance):
    def get_state(self):
        return self.call(self.fmu.getFMUState)

    def set_state(self, state) -> None:
        self.call(self.fmu.setFMUState, state)

    def free_state(self, state) -> None:
        self.call(self.fmu.freeFMUState, state)

    def _create(self, directory: Path) -> None:
        from fmpy.fmi3 import FMU3Model, FMU3Slave

        element = self.md.coSimulation if self.interface == "CoSimulation" else self.md.modelExchange
        self.provides_directional_derivative = _fmi3_provides_directional_derivatives(
            directory, self.interface
        )
        cls = FMU3Slave if self.interface == "CoSimulation" else FMU3Model
        self.fmu = cls(
            guid=self.md.guid,
            unzipDirectory=str(directory),
            modelIdentifier=element.modelIdentifier,
            instanceName="cosim",
        )
        self.fmu.instantiate(
            logMessage=lambda env, status, category, message: self._logger_message(
                status, category, message
            )
        )
        self.nx = self.fmu.getNumberOfContinuousStates() if self.interface == "ModelExchange" else 0

    def _initialize(self, tolerance, stop_time, values: dict[int, float]) -> None:
        fmu = self.fmu
        self.set_real(list(values), list(values.values()))
        self.call(fmu.enterInitializationMode, tolerance, 0.0, stop_time)
        self.call(fmu.exitInitializationMode)

    def _update_discrete_states(self):
        return self.call(self.fmu.updateDiscreteStates)

    def _get_dx_function(self):
        return self.fmu.getContinuousStateDerivatives

    def do_step(self, t: float, h: float) -> None:
        _, terminate, _, _ = self.call(self.fmu.doStep, t, h)
        if terminate:
            raise FmuFailed("the FMU asked to terminate the simulation")

    def set_real(self, vrs, values) -> None:
        if vrs:
            self.call(self.fmu.setFloat64, vrs, values)

    def get_real(self, vrs) -> list[float]:
        return self.call(self.fmu.getFloat64, vrs) if vrs else []
