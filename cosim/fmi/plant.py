"""The plant: an FMU behind plain methods. This is the one module of cosim that touches fmpy's FMI
objects; everything above it speaks of parameters, references, states and outputs.

A ``Plant`` opens an FMI 2.0 or 3.0 FMU (Co-Simulation or Model Exchange), unpacked once per
machine into a folder shared by every process (cosim.fmi.archive), and runs it with a shaped
reference (Eq. 16): the input holds the staircase of the shaper between its switching times,
which are the only communication points. One FMU instance is reused from run to run through the
FMI reset, and replaced by a fresh one where an FMU's reset fails. Model Exchange FMUs are
integrated with fmpy's CVode.
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import math
import warnings
import weakref
from ctypes import c_double
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.common.expression import REFERENCE, parse_expression
from cosim.errors import BadInput, SimulationFailed
from cosim.fmi.archive import Limits, locked, unpack
from cosim.fmi.instance import (
    Fmi2Instance,
    Fmi3Instance,
    FmuFailed,
    Instance,
    element_reference,
    parse_start,
)
from cosim.run.schedule import MERGE_INTERVAL, RunResult, restart_point, run_schedule, switch_points
from cosim.run.settle import Residual, Window, continue_over
from cosim.shapers.filter import Shaper

DEFAULT_TOLERANCE = 1e-8


@dataclass(frozen=True)
class Variable:
    """One model variable as the FMU declares it."""

    name: str
    value_reference: int
    type: str
    causality: str
    variability: str
    start: float | None = None
    min: float | None = None
    max: float | None = None
    unit: str | None = None
    description: str | None = None
    derivative_of: str | None = None  # for a derivative variable: the state it differentiates
    # FMI 3 arrays: each dimension a fixed size or the name of a structural parameter; the shape
    # those give now, and the start values (row-major) where the FMU declares them
    dimensions: tuple = ()
    shape: tuple[int, ...] | None = None
    starts: tuple[float, ...] | None = None
    element_of: str | None = None  # for an element such as A[2,1]: its array, A

    def __str__(self) -> str:
        parts = [f"{self.name}"]
        if self.shape is not None:
            sizes = " x ".join(str(n) for n in self.shape)
            named = " x ".join(str(d) for d in self.dimensions)
            parts.append(f"[{sizes}]" + (f" ({named})" if named != sizes else ""))
            if self.starts is not None:
                shown = format_value(np.reshape(self.starts, self.shape).tolist()
                                     if len(self.starts) == math.prod(self.shape) else
                                     list(self.starts))
                parts.append(f"= {shown}")
        elif self.start is not None:
            parts.append(f"= {self.start:g}")
        if self.unit:
            parts.append(f"[{self.unit}]")
        if self.min is not None or self.max is not None:
            parts.append(_range(self.min, self.max))
        if self.description:
            parts.append(f"  {self.description}")
        return " ".join(parts)


def format_value(value) -> str:
    """A parameter's value as messages show it: ``0.6``, ``[[0, 1], [-4, -0.1]]``."""
    if isinstance(value, (list, tuple, np.ndarray)):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    return f"{value:g}"


def _shape_text(shape: tuple[int, ...]) -> str:
    return " x ".join(str(n) for n in shape)


def _range(low: float | None, high: float | None) -> str:
    """A declared range as people write it: ``in [0, 1]``, ``>= 0`` or ``<= 5``."""
    if high is None:
        return f">= {low:g}"
    if low is None:
        return f"<= {high:g}"
    return f"in [{low:g}, {high:g}]"


class Plant:
    """An FMU as a plant: its variables, parameters set by name, runs driven by a shaper.

    Parameters
    ----------
    path : str or path-like
        The FMU file (FMI 2.0 or 3.0, Model Exchange and/or Co-Simulation).
    interface : {"CoSimulation", "ModelExchange"}, optional
        Which interface runs (default: Co-Simulation where there is one).
    tolerance : float, optional
        The integrator's relative tolerance (default: the FMU's default experiment, else 1e-8).
    name : str, optional
        What messages call the FMU (default: its file name).

    Attributes
    ----------
    variables : dict of str to Variable
        Every model variable as the FMU declares it (start, min, max, unit).
    parameters, inputs, outputs : list of Variable
    states : list of str
        The continuous states, in the FMU's order.

    Raises
    ------
    BadInput
        The file is not a usable FMU.

    Examples
    --------
    >>> with Plant("fmus/ThreeMassOscillator.fmu") as plant:
    ...     plant.set_parameters({"k": 0.6})
    ...     result = plant.run(Shaper.step(), stop_time=12.0)
    ...     result.outputs["F"]
    """

    def __init__(self, path, interface: str | None = None, tolerance: float | None = None,
                 name: str | None = None, limits: Limits | None = None,
                 input: str | None = None):
        """``name``: what messages call the FMU (default: its file name); ``limits``: how far
        the archive may unpack (default: cosim.fmi.archive's, from the environment); ``input``: the
        input the shaper drives (default: the FMU's one real input)."""
        self.path = Path(path)
        self.name = name or self.path.name
        self.input_name = input
        self._directory = unpack(self.path, limits)  # shared: never written to but by locked()
        self._read_description()
        self.interface = self._choose_interface(interface)
        self._ensure_binary()
        experiment_tolerance = self.default_experiment.get("tolerance")
        self.tolerance = tolerance or experiment_tolerance or DEFAULT_TOLERANCE
        self._instance: Instance | None = None
        self._warned_reset = False
        # the Model Exchange instance a closed ModelFunctions handed back, reset for the next
        # (instantiating costs more than a linearization's model evaluations)
        self._spare_model: Instance | None = None
        self._log: list[str] = []  # the FMU's log lines since the current run started

    # -- what the FMU is ---------------------------------------------------------------------

    def _read_description(self) -> None:
        from fmpy import read_model_description

        try:
            md = read_model_description(str(self._directory), validate=False)
        except Exception as error:  # fmpy raises bare Exceptions for malformed descriptions
            raise BadInput(f"{self.path}: cannot read modelDescription.xml ({error})") from None
        self.model_description = md
        if md.fmiVersion not in ("2.0",) and not md.fmiVersion.startswith("3."):
            raise BadInput(f"{self.path}: FMI version {md.fmiVersion} is not supported (2.0 or 3.0)")
        self.fmi_version = md.fmiVersion
        self.model_name = md.modelName
        variables = {}
        by_reference = {v.valueReference: v.name for v in md.modelVariables}
        for v in md.modelVariables:
            dimensions = tuple(int(d.start) if d.start is not None
                               else by_reference.get(d.valueReference, d.valueReference)
                               for d in getattr(v, "dimensions", ()))
            starts = parse_start(v.start) if dimensions else None
            variables[v.name] = Variable(
                name=v.name,
                value_reference=v.valueReference,
                type=v.type,
                causality=v.causality,
                variability=v.variability,
                start=None if dimensions else _number(v.start),
                min=_number(v.min),
                max=_number(v.max),
                unit=v.declaredType.unit if v.unit is None and v.declaredType else v.unit,
                description=v.description,
                derivative_of=v.derivative.name if v.derivative is not None else None,
                dimensions=dimensions,
                starts=tuple(starts) if starts is not None else None,
            )
        self._declared: dict[str, Variable] = self._integer_ranges(variables)
        self._state_arrays = [d.variable.derivative.name for d in md.derivatives]
        self._derivative_arrays = [d.variable.name for d in md.derivatives]
        self.parameters = [v for v in variables.values() if v.causality == "parameter"]
        self.structural_parameters = [
            v for v in variables.values() if v.causality == "structuralParameter"
        ]
        self.calculated_parameters = [
            v for v in variables.values() if v.causality == "calculatedParameter"
        ]
        self._parameters: dict[str, float] = {}
        self._expand()
        de = md.defaultExperiment
        self.default_experiment = {}
        if de is not None:
            for key, attribute in (
                ("start_time", "startTime"),
                ("stop_time", "stopTime"),
                ("tolerance", "tolerance"),
                ("step_size", "stepSize"),
            ):
                value = _number(getattr(de, attribute, None))
                if value is not None:
                    self.default_experiment[key] = value
        self.kinds = [
            kind
            for kind, present in (
                ("CoSimulation", md.coSimulation),
                ("ModelExchange", md.modelExchange),
            )
            if present is not None
        ]

    def _integer_ranges(self, variables: dict[str, Variable]) -> dict[str, Variable]:
        """The min and max of FMI 3 unsigned integer variables (fmpy 0.3 keeps those of signed
        ones only), read from modelDescription.xml: they bound the structural parameters."""
        unsigned = [v.name for v in variables.values()
                    if v.type.startswith("UInt") and v.min is None and v.max is None]
        if not unsigned:
            return variables
        import xml.etree.ElementTree as ElementTree

        try:
            root = ElementTree.parse(self._directory / "modelDescription.xml").getroot()
        except (OSError, ElementTree.ParseError):
            return variables
        for element in root.iter():
            name = element.get("name")
            if name in unsigned and element.tag.startswith("UInt"):
                variables[name] = dataclasses.replace(variables[name],
                                                      min=_number(element.get("min")),
                                                      max=_number(element.get("max")))
        return variables

    def _structure(self) -> dict[str, int]:
        """The structural parameters' values: as set, else their start values."""
        values = {v.name: int(v.start) for v in self.structural_parameters if v.start is not None}
        values.update({n: int(x) for n, x in self._parameters.items() if n in values})
        return values

    def _expand(self) -> None:
        """``variables`` with an entry per element of every array (``A[2,1]``, 1-based as FMI
        writes them) at the shape the structural parameters give now, and the states, inputs
        and outputs as scalars (the elements in place of their arrays)."""
        structure = self._structure()
        variables: dict[str, Variable] = {}
        elements: dict[str, list[str]] = {}
        for v in self._declared.values():
            if not v.dimensions:
                variables[v.name] = v
                continue
            shape = tuple(d if isinstance(d, int) else structure.get(d, 0) for d in v.dimensions)
            whole = dataclasses.replace(v, shape=shape)
            variables[v.name] = whole
            fits = v.starts is not None and len(v.starts) == math.prod(shape)
            names = []
            for flat, index in enumerate(np.ndindex(*shape)):
                name = f"{v.name}[{','.join(str(i + 1) for i in index)}]"
                names.append(name)
                variables[name] = Variable(
                    name=name, value_reference=element_reference(v.value_reference, flat),
                    type=v.type, causality=v.causality, variability=v.variability,
                    start=v.starts[flat] if fits else None, min=v.min, max=v.max, unit=v.unit,
                    description=v.description, element_of=v.name,
                    derivative_of=(f"{v.derivative_of}[{name[len(v.name) + 1:]}"
                                   if v.derivative_of else None))
            elements[v.name] = names
        self.variables: dict[str, Variable] = variables

        def scalars(names):
            return [e for n in names for e in elements.get(n, [n])]

        self.states = scalars(self._state_arrays)
        self._derivative_names = scalars(self._derivative_arrays)
        self.inputs = [variables[n] for n in scalars(v.name for v in self._declared.values()
                                                      if v.causality == "input")]
        self.outputs = [variables[n] for n in scalars(v.name for v in self._declared.values()
                                                       if v.causality == "output")]
        self.arrays = [variables[n] for n in elements]
        self.parameters = [variables[v.name] for v in self.parameters]

    def _choose_interface(self, interface: str | None) -> str:
        if not self.kinds:
            raise BadInput(f"{self.path}: the FMU offers neither Co-Simulation nor Model Exchange")
        if interface is None:
            return self.kinds[0]
        if interface not in ("CoSimulation", "ModelExchange"):
            raise BadInput(f"unknown FMI interface {interface!r} (CoSimulation or ModelExchange)")
        if interface not in self.kinds:
            raise BadInput(f"{self.path}: the FMU has no {interface} interface")
        return interface

    def _library_paths(self) -> dict[str, Path]:
        import fmpy

        platform = fmpy.platform if self.fmi_version == "2.0" else fmpy.platform_tuple
        paths = {}
        for kind, element in (
            ("CoSimulation", self.model_description.coSimulation),
            ("ModelExchange", self.model_description.modelExchange),
        ):
            if element is not None:
                name = element.modelIdentifier + fmpy.sharedLibraryExtension
                paths[kind] = self._directory / "binaries" / platform / name
        return paths

    def _ensure_binary(self) -> None:
        import fmpy

        missing = [p for p in self._library_paths().values() if not p.is_file()]
        if not missing:
            return
        platform = fmpy.platform if self.fmi_version == "2.0" else fmpy.platform_tuple
        if not (self._directory / "sources").is_dir():
            raise BadInput(
                f"{self.path}: the FMU has no binary for this platform ({platform}) and ships no "
                "sources to build one from"
            )
        from cosim.fmi.build import build_binary

        try:
            with locked(self._directory):  # one process builds into the shared folder
                if any(not p.is_file() for p in self._library_paths().values()):
                    build_binary(self._directory)
        except BadInput as error:
            raise BadInput(
                f"{self.path}: the FMU has no binary for {platform}; building it from its sources "
                f"failed: {error}"
            ) from None
        if any(not p.is_file() for p in self._library_paths().values()):
            raise BadInput(f"{self.path}: building the {platform} binary from sources made no library")

    # -- looking things up -------------------------------------------------------------------

    def variable(self, name: str, causality: str | tuple[str, ...] | None = None) -> Variable:
        """The variable ``name``; BadInput with the closest names where there is none, or where
        it is not of the given causality."""
        base = name.split("[", 1)[0]
        array = self.variables.get(base)
        if name not in self.variables and array is not None and array.shape is not None:
            sizes = ", ".join(f"{k} = {v}" for k, v in self._structure().items()
                              if k in array.dimensions)
            first = f"{base}[{','.join('1' * len(array.shape))}]"
            last = f"{base}[{','.join(str(n) for n in array.shape)}]"
            described = (f"{array.shape[0]}-element" if len(array.shape) == 1
                         else _shape_text(array.shape))
            raise BadInput(f"{self.name} has no variable {name!r}: {base} is a {described} array"
                           + (f" with {sizes}" if sizes else "")
                           + f", its elements {first} to {last}")
        if name not in self.variables:
            close = difflib.get_close_matches(name, list(self.variables), n=3, cutoff=0.5)
            hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
            raise BadInput(f"{self.name} has no variable {name!r}{hint}")
        variable = self.variables[name]
        if causality is not None:
            wanted = (causality,) if isinstance(causality, str) else causality
            if variable.causality not in wanted:
                raise BadInput(
                    f"{name!r} in {self.name} is a {variable.causality} variable, not "
                    f"{' or '.join(wanted)}"
                )
        return variable

    @property
    def input(self) -> Variable:
        """The input the shaper drives: the one named at construction, else the FMU's one real
        input."""
        if self.input_name is not None:
            variable = self.variable(self.input_name, "input")
            if variable.shape is not None:
                raise BadInput(f"{variable.name!r} in {self.name} is an array of "
                               f"{math.prod(variable.shape)} inputs; cosim drives one: name an "
                               f"element such as '{variable.name}[{','.join('1' * len(variable.shape))}]'")
            return variable
        reals = [v for v in self.inputs if v.type in ("Real", "Float64")]
        if len(reals) != 1:
            names = ", ".join(v.name for v in reals) or "none"
            raise BadInput(
                f"{self.name} has {len(reals)} real inputs ({names}); cosim drives exactly one"
            )
        return reals[0]

    # -- parameters --------------------------------------------------------------------------

    def set_parameters(self, values: dict[str, float]) -> None:
        """Set parameters (or start values of states) for every following run: numbers, an
        FMI 3 array whole as a (nested) sequence of its shape, one element as ``A[2,1]``, and
        structural parameters (whole numbers; they are set first and give the arrays' shapes)."""
        def structural(name):
            return name in self.variables and self.variables[name].causality == "structuralParameter"

        ordered = sorted(values.items(), key=lambda item: not structural(item[0]))
        for name, value in ordered:
            if structural(name):
                self._set_structural(name, value)
                continue
            variable = self.variable(name)
            if variable.causality == "calculatedParameter":
                raise BadInput(f"{name!r} is a calculated parameter of {self.name}; set the "
                               "parameters it is computed from instead")
            settable = variable.causality in ("parameter", "input") or (
                variable.name in self.states and variable.start is not None
            )
            if not settable:
                raise BadInput(
                    f"{name!r} in {self.name} is a {variable.causality} variable and cannot be set"
                )
            if variable.type not in ("Real", "Float64"):
                raise BadInput(f"{name!r} is of type {variable.type}; cosim sets only real values")
            if variable.shape is not None:
                self._set_array(variable, value)
                continue
            if isinstance(value, (list, tuple, np.ndarray)):
                raise BadInput(f"{name!r} in {self.name} is a scalar: give it one number, not "
                               f"{format_value(value)}")
            try:
                number = float(value)
            except (TypeError, ValueError):
                raise BadInput(f"value of {name!r} must be a number, not {value!r}") from None
            if not math.isfinite(number):
                raise BadInput(f"value of {name!r} must be finite, not {value!r}")
            if variable.min is not None and number < variable.min or (
                variable.max is not None and number > variable.max
            ):
                raise BadInput(f"{name} = {number:g} is outside its declared range: "
                               f"{name} {_range(variable.min, variable.max)}")
            self._parameters[name] = number

    def _set_structural(self, name: str, value) -> None:
        variable = self.variables[name]
        try:
            number = float(value)
        except (TypeError, ValueError):
            number = math.nan
        if isinstance(value, bool) or not math.isfinite(number) or not number.is_integer():
            shown = format_value(value) if isinstance(value, (list, tuple)) else repr(value)
            raise BadInput(f"{name!r} is a structural parameter of {self.name} (a size): give "
                           f"it a whole number, not {shown}")
        if variable.min is not None and number < variable.min or (
            variable.max is not None and number > variable.max
        ):
            raise BadInput(f"{name} = {number:g} is outside its declared range: "
                           f"{name} {_range(variable.min, variable.max)}")
        if variable.type not in ("UInt64", "UInt32", "UInt16", "UInt8", "Int64", "Int32",
                                 "Int16", "Int8"):
            raise BadInput(f"{name!r} is a structural parameter of type {variable.type}; "
                           "cosim sets integer structural parameters only")
        self._parameters[name] = int(number)
        self._expand()

    def _set_array(self, variable: Variable, value) -> None:
        name, shape = variable.name, variable.shape
        named = " x ".join(str(d) for d in variable.dimensions)
        if not isinstance(value, (list, tuple, np.ndarray)):
            hint = (f"{name}[{','.join('1' * len(shape))}]" if shape else name)
            raise BadInput(f"{name!r} in {self.name} is a {_shape_text(shape)} array ({named}): "
                           f"give all {math.prod(shape)} values as a (nested) array of that "
                           f"shape, or set one element by its name such as {hint!r}")
        try:
            array = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise BadInput(f"value of {name!r} must be a rectangular array of numbers of shape "
                           f"{_shape_text(shape)}, not {format_value(value)}") from None
        if array.shape != shape:
            raise BadInput(f"{name!r} in {self.name} is {_shape_text(shape)} ({named}) with "
                           f"{', '.join(f'{k} = {v}' for k, v in self._structure().items())}"
                           f"; the value given is {_shape_text(array.shape) or 'a scalar'}")
        if not np.all(np.isfinite(array)):
            raise BadInput(f"every value of {name!r} must be finite")
        low, high = variable.min, variable.max
        if (low is not None and array.min() < low) or (high is not None and array.max() > high):
            raise BadInput(f"a value of {name} is outside its declared range: "
                           f"{name} {_range(low, high)}")
        for other in [n for n in self._parameters
                      if self.variables.get(n) and self.variables[n].element_of == name]:
            del self._parameters[other]  # the whole array replaces elements set before
        self._parameters.pop(name, None)
        self._parameters[name] = tuple(array.ravel().tolist())

    @property
    def parameter_values(self) -> dict[str, float]:
        """The values set so far with ``set_parameters``."""
        return dict(self._parameters)

    # -- running -----------------------------------------------------------------------------

    def run(
        self,
        shaper: Shaper | None = None,
        stop_time: float | None = None,
        initial: float = 0.0,
        final: float = 1.0,
        trajectory: np.ndarray | int | None = None,
        window: Window | None = None,
    ) -> RunResult:
        """Drive the input with ``shaper``'s staircase from ``initial`` to ``final`` and return the
        state and outputs at ``stop_time``, read after the input has been set to its value there.

        Parameters
        ----------
        shaper : Shaper, optional
            The shaped reference; None is a unit step at t = 0 (``Shaper.step()``).
        stop_time : float, optional
            End of the run [s]. Default: the shaper's final time, or the FMU's default stop
            time (1 s without one) for a step at 0.
        initial, final : float
            The reference's rest value before t = 0 and the value the shaper moves it to.
        trajectory : int or array of float, optional
            Record the reference, the outputs and the states along the run: an int ``N`` asks
            for ``N`` evenly spaced times from 0 to ``stop_time`` (both included), an array
            for those times (times outside [0, ``stop_time``] are dropped). They become extra
            communication points. Default None: nothing is recorded.
        window : Window, optional
            Then continue the same run over this settle window with the input held, and put
            what the output did there in ``result.residual`` (cosim.run.settle).

        Returns
        -------
        RunResult
            ``time``, ``reference``, ``states`` and ``outputs`` (dicts by name) at
            ``stop_time``; ``result[name]`` reads an output or a state. ``trajectory`` is
            **None unless** the ``trajectory`` argument is given; then it is a NumPy
            structured array with one row per recorded time and the fields ``time``, the
            input's name (the reference), each output and each state, e.g.
            ``result.trajectory["y"]``. ``residual`` is None unless ``window`` is given.

        Examples
        --------
        >>> run = plant.run(stop_time=20.0, trajectory=2001)  # doctest: +SKIP
        >>> run.trajectory["time"][1]  # doctest: +SKIP
        0.01
        """
        shaper, stop_time, points, record = run_schedule(
            shaper, stop_time, trajectory, self.default_experiment.get("stop_time", 1.0))
        instance = self._begin(stop_time + (window.duration if window else 0.0), initial)
        rows = []
        wanted = set(record) if record is not None else set()

        def sample(point: float, r: float) -> None:
            if point in wanted:
                rows.append((point, r, *self._outputs_now(instance), *self._states_now(instance)))

        t, r = self._drive(instance, shaper, 0.0, points, initial, final, sample)
        result = self._ended(instance, stop_time, t, r, window)
        if record is not None:
            names = ["time", self.input.name, *(v.name for v in self.outputs), *self.states]
            result.trajectory = np.array(rows, dtype=[(n, float) for n in names])
        return result

    def _settle(self, instance: Instance, window: Window, t: float,
                result: RunResult) -> Residual:
        """Continue a run from its end ``t`` (its ``result``) over ``window`` with the input held
        at its last value: the output at every fine point of the window, from the co-simulated
        state at each communication point and the window's linear increments between them
        (cosim.run.settle.continue_over)."""
        # the output may be an expression over outputs, states and r (held at its final value)
        expression = parse_expression(window.output)
        names = expression.plant_names
        output_vrs = [self.variable(n).value_reference for n in names]

        def output(readings) -> float:
            return float(expression.evaluate({**dict(zip(names, readings)),
                                              REFERENCE: result.reference}))

        state_vrs = [self.variables[n].value_reference for n in self.states]
        x = np.array([result.states[n] for n in self.states])

        def step(end: float) -> tuple[float, np.ndarray]:
            nonlocal t
            instance.advance(t, end - t)
            t = end
            if window.increments is None:  # the output alone: no increments to start from x
                return output(instance.get_real(output_vrs)), x
            readings = instance.get_real(state_vrs + output_vrs)
            return output(readings[len(state_vrs):]), np.array(readings[:len(state_vrs)])

        try:
            return continue_over(window, result.time, output([result[n] for n in names]), x,
                                 step, self)
        except FmuFailed as failure:
            message = self._failure_message(failure)
            self._drop_instance()
            raise SimulationFailed(f"{message} (in the settle window after T)") from None

    def run_family(self, base: Shaper, variants: list[Shaper], stop_time: float,
                   initial: float = 0.0, final: float = 1.0,
                   window: Window | None = None) -> list[RunResult]:
        """The runs of ``base`` and of each of ``variants`` to ``stop_time``, such as an
        optimizer's point and its finite-difference neighbours. A variant restarts from the FMU
        state the base run saved at the last switching time up to which the two agree, so only
        what differs is integrated again. The results are those of separate runs, bit for bit:
        a fresh run reaches exactly the restored state there. Without get/set FMU state (or
        through Model Exchange) the runs are simply separate. ``window``: each run continues
        over it, as in ``run``."""
        stop_time = float(stop_time)
        if not self.can_restore():
            return [self.run(s, stop_time, initial, final, window=window)
                    for s in [base, *variants]]
        instance = self._begin(stop_time + (window.duration if window else 0.0), initial)
        saved: dict[float, tuple] = {}
        try:
            saved[0.0] = (instance.get_state(), 0.0)

            def save(point: float, r: float, t: float) -> None:
                saved[point] = (instance.get_state(), t)

            points = switch_points(base, stop_time)
            t, r = self._drive(instance, base, 0.0, points, initial, final, save_state=save)
            results = [self._ended(instance, stop_time, t, r, window)]
            for variant in variants:
                restart = restart_point(base, variant, stop_time, initial, final)
                if restart is None:
                    results.append(results[0])
                    continue
                state, t = saved[restart]
                instance.set_state(state)
                later = [p for p in switch_points(variant, stop_time) if p > restart]
                if restart > 0.0:
                    # the restored state precedes the input's switch at the restart point
                    r = variant.level(restart, initial, final)
                    instance.set_real([self.input.value_reference], [r])
                t, r = self._drive(instance, variant, t, later, initial, final,
                                   first=(restart == 0.0))
                results.append(self._ended(instance, stop_time, t, r, window))
            return results
        except FmuFailed as failure:
            message = self._failure_message(failure)
            self._drop_instance()
            raise SimulationFailed(message) from None
        finally:
            if self._instance is not None:
                for state, _ in saved.values():
                    self._instance.free_state(state)

    def _ended(self, instance: Instance, stop_time: float, t: float, r: float,
               window: Window | None) -> RunResult:
        result = self._result(instance, stop_time, t, r)
        if window is not None:
            result.residual = self._settle(instance, window, t, result)
        return result

    def can_restore(self) -> bool:
        element = self.model_description.coSimulation
        return (self.interface == "CoSimulation" and element is not None
                and bool(element.canGetAndSetFMUstate))

    def _begin(self, stop_time: float, initial: float) -> Instance:
        """An instance initialized for a run to ``stop_time`` with the input at ``initial``."""
        instance = self._ready_instance()
        self._log.clear()
        try:
            instance.start(self.tolerance, stop_time, self._start_values(initial))
        except FmuFailed as failure:
            message = self._failure_message(failure, "refused to initialize")
            self._drop_instance()
            raise BadInput(message) from None
        return instance

    def _drive(self, instance: Instance, shaper: Shaper, t: float, points: list[float],
               initial: float, final: float, sample=None, save_state=None,
               first: bool = True) -> tuple[float, float]:
        """Hold the input at the staircase's value from ``t`` to each of ``points`` in turn and
        set it anew there; returns the FMU's time and the input's last value. ``first``: set the
        input's value at ``t`` first (a run's start)."""
        input_vr = self.input.value_reference
        r = shaper.level(t, initial, final)
        try:
            if first:
                instance.set_real([input_vr], [r])
                if sample:
                    sample(t, r)
            negligible = MERGE_INTERVAL * points[-1] if points else 0.0
            for point in points:
                if point - t > negligible:
                    instance.advance(t, point - t)
                    t = point
                # else: impulses closer than an FMU can step apart act as one, at time t
                if save_state:
                    save_state(point, r, t)
                r = shaper.level(point, initial, final)
                instance.set_real([input_vr], [r])
                if sample:
                    sample(point, r)
        except FmuFailed as failure:
            message = self._failure_message(failure)
            self._drop_instance()
            raise SimulationFailed(message) from None
        return t, r

    def _states_now(self, instance: Instance) -> list[float]:
        return instance.get_real([self.variables[n].value_reference for n in self.states])

    def _outputs_now(self, instance: Instance) -> list[float]:
        return instance.get_real([v.value_reference for v in self.outputs])

    def _result(self, instance: Instance, stop_time: float, t: float, r: float) -> RunResult:
        try:
            states = dict(zip(self.states, self._states_now(instance)))
            outputs = dict(zip((v.name for v in self.outputs), self._outputs_now(instance)))
        except FmuFailed as failure:
            message = self._failure_message(failure)
            self._drop_instance()
            raise SimulationFailed(message) from None
        bad = [n for n, v in {**states, **outputs}.items() if not math.isfinite(v)]
        if bad:
            raise SimulationFailed(
                f"{self.name} returned non-finite values for {', '.join(bad)} at t = {t:g} "
                f"with {self.describe_parameters()}"
            )
        return RunResult(stop_time, r, states, outputs)

    def _start_values(self, initial: float) -> dict[int, float]:
        values = self._parameter_values()
        values[self.input.value_reference] = float(initial)
        return values

    def _parameter_values(self) -> dict[int, float]:
        """Value reference (element reference for an element) -> value of everything set, whole
        arrays (flat, row-major) before elements; BadInput where a resized array has no values
        of its new shape (cosim never writes the FMU an array of the wrong size)."""
        for array in self.arrays:
            shape, starts = array.shape, array.starts
            if (array.causality == "parameter" and array.name not in self._parameters
                    and (starts is None or len(starts) != math.prod(shape))):
                sizes = ", ".join(f"{k} = {v}" for k, v in self._structure().items())
                have = f"{len(starts)} start values" if starts else "no start values"
                raise BadInput(f"with {sizes}, {array.name} in {self.name} is "
                               f"{_shape_text(shape)} and the FMU declares {have} for it: set "
                               f"{array.name} as well (a TOML array of that shape)")
        values = {}
        for later in (False, True):
            for name, value in self._parameters.items():
                variable = self.variables[name]
                if (variable.element_of is not None) == later:
                    values[variable.value_reference] = value
        return values

    def _ready_instance(self) -> Instance:
        if self._instance is not None:
            if self._instance.reset():
                return self._instance
            if not self._warned_reset:
                warnings.warn(
                    f"{self.name}: fmi2Reset failed; using a fresh instance for every run",
                    RuntimeWarning,
                    stacklevel=3,
                )
                self._warned_reset = True
            self._instance.discard()
        self._instance = self._new_instance(self.interface)
        return self._instance

    def _new_instance(self, interface: str) -> Instance:
        cls = Fmi2Instance if self.fmi_version == "2.0" else Fmi3Instance
        try:
            return cls(self.model_description, self._directory, interface, self._log)
        except FmuFailed as failure:
            raise BadInput(f"{self.path}: cannot instantiate the FMU: {failure}") from None

    def describe_parameters(self) -> str:
        if not self._parameters:
            return "the default parameters"
        return ", ".join(f"{k} = {self._shown(k, v)}" for k, v in self._parameters.items())

    def _shown(self, name: str, value) -> str:
        variable = self.variables.get(name)
        if variable is not None and variable.shape is not None and isinstance(value, tuple):
            return format_value(np.reshape(value, variable.shape).tolist())
        return format_value(value)

    def _drop_instance(self) -> None:
        if self._instance is not None:
            self._instance.discard()
            self._instance = None

    def _failure_message(self, failure: FmuFailed, what: str = "failed") -> str:
        errors = [line for line in self._log if line.startswith(("[Error]", "[Fatal]"))]
        said = errors or self._log
        said = f"; the FMU said: {said[0]}" if said else ""
        return f"{self.name} {what} ({failure}) with {self.describe_parameters()}{said}"

    # -- Model Exchange view for linearization -----------------------------------------------

    def model_functions(self, energy_output: str | None = None,
                        inputs: list[str] | None = None) -> ModelFunctions:
        """The model's right-hand side and outputs as functions of states and inputs, through its
        Model Exchange interface, with the parameters set so far (cosim.modes.linearize's protocol).
        ``inputs``: the real inputs u stands for (default: the plant's one real input)."""
        if "ModelExchange" not in self.kinds:
            raise BadInput(
                f"{self.name} has no Model Exchange interface; linearization needs it to set "
                "states and read derivatives (export the FMU with Model Exchange)"
            )
        if energy_output is not None and energy_output not in {v.name for v in self.outputs}:
            energy_output = None
        values = self._parameter_values()
        instance, self._spare_model = self._spare_model, None
        if instance is not None and not instance.reset():
            instance.discard()
            instance = None
        if instance is None:
            instance = self._new_instance("ModelExchange")
        self._log.clear()
        try:
            for name in inputs or [self.input.name]:
                values.setdefault(self.variables[name].value_reference, 0.0)
            instance.start(self.tolerance, None, values, continuous=True)
        except FmuFailed as failure:
            message = self._failure_message(failure, "refused to initialize")
            instance.discard()
            raise BadInput(message) from None
        return ModelFunctions(self, instance, energy_output, inputs)

    # -- for code that steps the FMU itself (cosim.control.loop) -------------------------------

    def loop_instance(self, stop_time: float, inputs: dict[str, float]) -> LoopInstance:
        """This plant's instance, reset and initialized for a run to ``stop_time`` with the
        parameters set so far and the real ``inputs`` at the given values, for a caller that
        steps it itself; a Model Exchange instance is left in continuous-time mode."""
        values = self._parameter_values()
        instance = self._ready_instance()
        self._log.clear()
        values.update({self.variables[n].value_reference: float(v) for n, v in inputs.items()})
        try:
            instance.start(self.tolerance, stop_time, values, continuous=True)
        except FmuFailed as failure:
            message = self._failure_message(failure, "refused to initialize")
            self._drop_instance()
            raise BadInput(message) from None
        return LoopInstance(self, instance)

    # -- lifetime ----------------------------------------------------------------------------

    def _keep_model_instance(self, instance: Instance) -> None:
        """Keep a closed ModelFunctions' instance for the next ``model_functions``."""
        if self._spare_model is None:
            self._spare_model = instance
        else:
            instance.discard()

    def close(self) -> None:
        self._drop_instance()
        spare, self._spare_model = self._spare_model, None
        if spare is not None:
            spare.discard()

    def __enter__(self) -> Plant:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"Plant({str(self.path)!r}, FMI {self.fmi_version}, {self.interface}, "
                f"{len(self.states)} states)")


class ModelFunctions:
    """States -> derivatives and outputs of a Model Exchange instance (as
    cosim.modes.linearize.ModelFunctions wants them)."""

    def __init__(self, plant: Plant, instance: Instance, energy_output: str | None,
                 inputs: list[str] | None = None):
        self._plant = plant
        self._instance = instance
        self._finalizer = weakref.finalize(self, instance.discard)
        v = plant.variables
        self.states = list(plant.states)
        self.inputs = list(inputs) if inputs else [plant.input.name]
        self.outputs = [o.name for o in plant.outputs]
        self.energy_output = energy_output
        self._input_vrs = [v[n].value_reference for n in self.inputs]
        self._output_vrs = [v[n].value_reference for n in self.outputs]
        self._derivative_vrs = [v[n].value_reference for n in plant._derivative_names]
        self._state_vrs = [v[n].value_reference for n in self.states]
        self.start_states = np.array([v[n].start or 0.0 for n in self.states])
        self.nominals = instance.nominals(len(self.states))
        self._structure: tuple[list[str], list[str]] | None = None

    @property
    def positions(self) -> list[str]:
        """The states that are positions (their derivative is another state, a rate)."""
        return self._second_order()[0]

    @property
    def rates(self) -> list[str]:
        """The rate of each of ``positions``, in order."""
        return self._second_order()[1]

    def _second_order(self) -> tuple[list[str], list[str]]:
        if self._structure is None:  # found when first asked (a settle window never asks)
            self._structure = self._second_order_structure()
        return self._structure

    def _second_order_structure(self) -> tuple[list[str], list[str]]:
        """Pairs (position, rate) with der(position) = rate: the derivative variable is an alias
        of the rate state, or numerically equal to it at a random point."""
        vr_to_state = {vr: name for vr, name in zip(self._state_vrs, self.states)}
        rng = np.random.default_rng(0)
        x = rng.uniform(-1.0, 1.0, len(self.states)) * np.maximum(self.nominals, 1e-3)
        dx = self.derivatives(x, np.zeros(len(self.inputs)))
        positions, rates = [], []
        for i, (state, dvr) in enumerate(zip(self.states, self._derivative_vrs)):
            rate = vr_to_state.get(dvr)
            if rate is None:
                matches = [j for j in range(len(x)) if j != i and dx[i] == x[j]]
                rate = self.states[matches[0]] if len(matches) == 1 else None
            if rate is not None and rate != state:
                positions.append(state)
                rates.append(rate)
        return positions, rates

    def derivatives(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        with self._failing():
            self._set(x, u)
            return self._instance.derivatives(len(self.states))

    def output_values(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        with self._failing():
            self._set(x, u)
            return np.array(self._instance.get_real(self._output_vrs))

    def directional_jacobians(self, x: np.ndarray, u: np.ndarray):
        """Exact (A, B, C, D) from the FMU's directional derivatives, or None without them."""
        if not self._instance.provides_directional_derivative:
            return None
        with self._failing():
            self._set(x, u)
            unknowns = self._derivative_vrs + self._output_vrs
            columns = []
            for known in self._state_vrs + self._input_vrs:
                columns.append(self._instance.directional_derivative(unknowns, [known], [1.0]))
        jacobian = np.array(columns).T
        n = len(self.states)
        return jacobian[:n, :n], jacobian[:n, n:], jacobian[n:, :n], jacobian[n:, n:]

    @contextlib.contextmanager
    def _failing(self):
        """An FMI call that fails while cosim linearizes is a SimulationFailed naming the FMU,
        the sample (its parameters) and the FMU's own log line."""
        self._plant._log.clear()
        try:
            yield
        except FmuFailed as failure:
            raise SimulationFailed(self._plant._failure_message(
                failure, "failed while cosim linearized it")) from None

    def _set(self, x, u) -> None:
        x = np.asarray(x, dtype=float)
        self._instance.set_real(self._input_vrs, [float(a) for a in np.atleast_1d(u)])
        self._instance.set_continuous_states(x)

    def close(self) -> None:
        """Done with the functions: the instance goes back to the plant, which resets it for
        its next ``model_functions`` (or frees it, with the plant)."""
        if self._finalizer.detach() is not None:
            self._plant._keep_model_instance(self._instance)


class LoopInstance:
    """A started instance (``Plant.coupled``) for code that steps it itself: plain operations,
    and for FMI 2.0 the component and function addresses a compiled loop calls directly. Every
    failure is a SimulationFailed carrying the FMU's message; the instance is then dropped."""

    def __init__(self, plant: Plant, instance: Instance):
        self._plant = plant
        self._instance = instance
        self.interface = instance.interface
        self.nx = instance.nx if instance.interface == "ModelExchange" else 0

    def _do(self, function, *args):
        try:
            return function(*args)
        except FmuFailed as failure:
            raise self.failure(str(failure)) from None

    def failure(self, what: str) -> SimulationFailed:
        """The SimulationFailed for ``what`` went wrong, with the FMU's log; drops the instance."""
        message = self._plant._failure_message(FmuFailed(what))
        self._plant._drop_instance()
        return SimulationFailed(message)

    def addresses(self, names: list[str]) -> tuple[int, dict[str, int]] | None:
        """(component, {function name: address}) of an FMI 2.0 instance, None for FMI 3."""
        from ctypes import c_void_p, cast

        if not isinstance(self._instance, Fmi2Instance):
            return None
        fmu = self._instance.fmu
        cache = self._instance.__dict__.setdefault("_addresses", {})  # the same every run
        key = (id(fmu), tuple(names))
        if key not in cache:
            cache[key] = (cast(fmu.component, c_void_p).value or 0,
                          {n: cast(getattr(fmu.dll, n), c_void_p).value for n in names})
        return cache[key]

    def get_real(self, vrs) -> list[float]:
        return self._do(self._instance.get_real, list(vrs))

    def set_real(self, vrs, values) -> None:
        self._do(self._instance.set_real, list(vrs), [float(v) for v in values])

    def continuous_states(self) -> np.ndarray:
        values = (c_double * self.nx)()
        self._do(self._instance.call, self._instance.fmu.getContinuousStates, values, self.nx)
        return np.array(values[:])

    def set_continuous_states(self, x) -> None:
        self._do(self._instance.set_continuous_states, np.asarray(x, dtype=float))

    def derivatives(self) -> np.ndarray:
        return self._do(self._instance.derivatives, self.nx)

    def set_time(self, t: float) -> None:
        self._do(self._instance.call, self._instance.fmu.setTime, t)

    def completed_step(self) -> bool:
        """The FMU's completedIntegratorStep: True where it asks for an event."""
        return self._do(self._instance.completed_step)

    def handle_event(self) -> None:
        self._do(self._instance.handle_event)

    def do_step(self, t: float, h: float) -> None:
        self._do(self._instance.do_step, t, h)

    def set_input_derivatives(self, vrs, orders, values) -> None:
        """fmi2SetRealInputDerivatives (FMI 2.0 Co-Simulation): the ``orders``-th time
        derivatives of the inputs ``vrs`` over the next communication step."""
        fmu = self._instance.fmu
        self._do(self._instance.call, fmu.setRealInputDerivatives, list(vrs), list(orders),
                 [float(v) for v in values])

    def output_derivatives(self, vrs, orders) -> list[float]:
        """fmi2GetRealOutputDerivatives (FMI 2.0 Co-Simulation) of the outputs ``vrs``."""
        fmu = self._instance.fmu
        return list(self._do(self._instance.call, fmu.getRealOutputDerivatives, list(vrs),
                             list(orders)))

    @property
    def can_restore(self) -> bool:
        return self._plant.can_restore()

    def get_state(self):
        return self._do(self._instance.get_state)

    def set_state(self, state) -> None:
        self._do(self._instance.set_state, state)

    def free_state(self, state) -> None:
        if self._plant._instance is self._instance:
            self._do(self._instance.free_state, state)


# -- the FMI layer proper ---------------------------------------------------------------------






















def _number(value) -> float | None:
    if value is None:
        return None
    try:
        return float(value)
    except (TypeError, ValueError):
        return None
