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

# FMI 3 arrays: an element of an array variable is addressed above this layer by one integer, its
# element reference, past the 32 bits of an FMI value reference: (flat index + 1) * 2**32 + vr.
_ELEMENT_SHIFT = 32
_VR_MASK = (1 << _ELEMENT_SHIFT) - 1


def element_reference(vr: int, index: int) -> int:
    """The reference of element ``index`` (0-based, row-major) of the array variable ``vr``."""
    return ((index + 1) << _ELEMENT_SHIFT) | vr


def split_reference(reference: int) -> tuple[int, int | None]:
    """(value reference, flat index) of an element reference; (vr, None) for a whole variable."""
    index = (reference >> _ELEMENT_SHIFT) - 1
    return reference & _VR_MASK, (index if index >= 0 else None)


def parse_start(text) -> list[float] | None:
    """The start attribute of an FMI 3 variable as numbers (arrays list them space-separated)."""
    if text is None:
        return None
    try:
        return [float(part) for part in str(text).split()]
    except ValueError:
        return None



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
        self._layout()

    def _layout(self) -> None:
        """The arrays and structural parameters of the model description: each array's
        dimensions (fixed sizes, or structural parameters' value references), the structural
        parameters' current values and each array's values as last written (its start values
        until then): an element is written by writing its whole array."""
        variables = self.md.modelVariables
        self.structural = {v.valueReference: int(float(v.start)) for v in variables
                           if v.causality == "structuralParameter" and v.start is not None}
        self.dimensions = {v.valueReference: [(d.start, d.valueReference) for d in v.dimensions]
                           for v in variables if v.dimensions}
        self._starts = {vr: parse_start(v.start) for v in variables
                        if (vr := v.valueReference) in self.dimensions}
        self.held = {vr: list(start) if start is not None else None
                     for vr, start in self._starts.items()}

    def size(self, vr: int) -> int:
        """How many values the variable ``vr`` has now (1 for a scalar)."""
        size = 1
        for fixed, reference in self.dimensions.get(vr, ()):
            size *= int(fixed) if fixed is not None else self.structural[reference]
        return size

    def reset(self) -> bool:
        if not super().reset():
            return False
        self._layout()  # the FMU is back at its start values and structure
        return True

    def _initialize(self, tolerance, stop_time, values: dict[int, float]) -> None:
        """Structural parameters in Configuration Mode first, then every array whose values
        are known at its (new) size, then the other values given."""
        fmu = self.fmu
        structural = {vr: int(v) for vr, v in values.items() if vr in self.structural}
        if structural:
            try:
                self.call(fmu.enterConfigurationMode)
            except FmuFailed as failure:
                raise FmuFailed(f"the FMU does not take new structural parameters: {failure}; "
                                "leave them at their start values") from None
            self.call(fmu.setUInt64, list(structural), list(structural.values()))
            self.call(fmu.exitConfigurationMode)
            self.structural.update(structural)
            for vr, held in self.held.items():  # inputs resized: at rest (zero) until set
                if (held is None or len(held) != self.size(vr)) and self._causality(vr) == "input":
                    self.held[vr] = [0.0] * self.size(vr)
        rest = {vr: v for vr, v in values.items() if vr not in structural}
        arrays = [vr for vr, held in self.held.items()
                  if held is not None and len(held) == self.size(vr) and vr not in rest
                  and self._settable(vr)]
        self._write(arrays, [self.held[vr] for vr in arrays])
        self.set_real(list(rest), list(rest.values()))
        self.call(fmu.enterInitializationMode, tolerance, 0.0, stop_time)
        self.call(fmu.exitInitializationMode)
        if self.interface == "ModelExchange":
            self.nx = self.fmu.getNumberOfContinuousStates()

    def directional_derivative(self, unknowns, knowns, seed) -> list[float]:
        """FMI 3 takes whole arrays here: the seed has a value per element of the knowns, the
        sensitivity one per element of the unknowns; element references are mapped to those."""
        refs = [split_reference(r) for r in (*unknowns, *knowns)]
        if all(index is None for _, index in refs):
            return super().directional_derivative(unknowns, knowns, seed)
        known_parts = [split_reference(r) for r in knowns]
        known_bases = list(dict.fromkeys(vr for vr, _ in known_parts))
        offsets, at = {}, 0
        for vr in known_bases:
            offsets[vr] = at
            at += self.size(vr)
        full_seed = [0.0] * at
        for (vr, index), value in zip(known_parts, seed):
            full_seed[offsets[vr] + (index or 0)] = float(value)
        unknown_parts = [split_reference(r) for r in unknowns]
        unknown_bases = list(dict.fromkeys(vr for vr, _ in unknown_parts))
        places, at = {}, 0
        for vr in unknown_bases:
            places[vr] = at
            at += self.size(vr)
        flat = self.call(self.fmu.getDirectionalDerivative, unknown_bases, known_bases,
                         full_seed, at)
        return [flat[places[vr] + (index or 0)] for vr, index in unknown_parts]

    def _causality(self, vr: int) -> str:
        return next(v.causality for v in self.md.modelVariables if v.valueReference == vr)

    def _settable(self, vr: int) -> bool:
        variable = next(v for v in self.md.modelVariables if v.valueReference == vr)
        return variable.causality in ("parameter", "input") and variable.type == "Float64"

    def _update_discrete_states(self):
        return self.call(self.fmu.updateDiscreteStates)

    def _get_dx_function(self):
        return self.fmu.getContinuousStateDerivatives

    def do_step(self, t: float, h: float) -> None:
        _, terminate, _, _ = self.call(self.fmu.doStep, t, h)
        if terminate:
            raise FmuFailed("the FMU asked to terminate the simulation")

    def set_real(self, vrs, values) -> None:
        """Set Float64 variables: ``vrs`` are value references (with a sequence of all its
        values for an array) or element references (cosim holds the rest of the array at its
        values as last written, and writes it whole)."""
        if not vrs:
            return
        order: list[int] = []
        whole: dict[int, list[float]] = {}
        for reference, value in zip(vrs, values):
            vr, index = split_reference(reference)
            if index is None and vr not in self.dimensions:
                whole[vr] = [value]
            elif index is None:
                whole[vr] = [float(x) for x in value]
                self.held[vr] = list(whole[vr])
            else:
                held = self.held.get(vr)
                if held is None or len(held) != self.size(vr):
                    raise FmuFailed(f"cosim knows no values of the whole array {vr} to set its "
                                    f"element {index + 1} in; set the whole array first")
                held[index] = float(value)
                whole[vr] = held
            if vr not in order:
                order.append(vr)
        self._write(order, [whole[vr] for vr in order])

    def _write(self, vrs: list[int], arrays: list[list[float]]) -> None:
        for vr, array in zip(vrs, arrays):
            if len(array) != self.size(vr):  # never hand the FMU a call cosim got wrong
                raise ValueError(f"value reference {vr} takes {self.size(vr)} values, not "
                                 f"{len(array)}")
        if vrs:
            self.call(self.fmu.setFloat64, vrs, [x for array in arrays for x in array])

    def get_real(self, vrs) -> list[float]:
        """Float64 values of value references (scalars) and element references; each array
        read is read whole, once."""
        if not vrs:
            return []
        parts = [split_reference(reference) for reference in vrs]
        bases = list(dict.fromkeys(vr for vr, _ in parts))
        sizes = [self.size(vr) for vr in bases]
        flat = self.call(self.fmu.getFloat64, bases, sum(sizes))
        at, offsets = 0, {}
        for vr, size in zip(bases, sizes):
            offsets[vr] = at
            at += size
        return [flat[offsets[vr] + (index or 0)] for vr, index in parts]
