"""Which FMI interface runs a plant, chosen by evidence: where an FMU offers both, the nominal
sample's unshaped step and one shaped move run through its Co-Simulation and its Model Exchange
(cosim's own integrator at the plant's tolerance), and Model Exchange runs where the two differ
by more than a residual could bear (``AGREEMENT`` of the move, at T or over the window after it).
Many exported FMUs step their Co-Simulation with a fixed-step method, which can be both wrong by
much more than a residual and piecewise constant in the impulse times.

Also what a Co-Simulation interface declares it can do (``cs_capabilities``), for ``cosim info``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from cosim.errors import BadInput, SimulationFailed
from cosim.fmi.plant import Plant
from cosim.shapers.filter import Shaper

CO_SIMULATION, MODEL_EXCHANGE = "CoSimulation", "ModelExchange"
#: the two interfaces agree where every output and state differs by less than this fraction of
#: the move (or of the variable's own peak, where larger), at T and over the window after it
AGREEMENT = 1e-4
#: the window after T the comparison watches, as a fraction of T
WINDOW_FRACTION = 0.5
#: the times after T compared, evenly over the window
WINDOW_POINTS = 4


@dataclass(frozen=True)
class InterfaceChoice:
    """The interface a study runs through and the sentence that says why."""

    interface: str
    reason: str
    difference: float | None = None  # the compared runs' largest relative difference


def choose_interface(fmu, interface: str | None, parameters: dict[str, float],
                     stop_time: float, initial: float = 0.0, final: float = 1.0,
                     tolerance: float | None = None, input: str | None = None) -> InterfaceChoice:
    """The interface a plain plant (no controller of cosim's) runs through: ``interface`` where
    the spec forces one, the only one the FMU has, else Model Exchange where its Co-Simulation
    differs from it by more than AGREEMENT in a run to ``stop_time`` at ``parameters``."""
    with Plant(fmu, tolerance=tolerance, input=input) as plant:
        kinds, name = list(plant.kinds), plant.name
    if interface is not None:
        return InterfaceChoice(interface, f"{spoken(interface)}, as [plant] interface says")
    if len(kinds) == 1:
        return InterfaceChoice(kinds[0], f"{spoken(kinds[0])}, the only interface {name} has")
    try:
        difference, where = compare_interfaces(fmu, parameters, stop_time, initial, final,
                                               tolerance, input)
    except SimulationFailed as failure:
        return InterfaceChoice(CO_SIMULATION, f"Co-Simulation: the FMU's Model Exchange could "
                               f"not be compared with it ({failure})")
    if difference > AGREEMENT:
        return InterfaceChoice(
            MODEL_EXCHANGE, f"the FMU's Co-Simulation differs from its Model Exchange by "
            f"{difference:.2g} {where}: using Model Exchange", difference)
    agreement = ("exactly" if difference == 0 else
                 f"to {difference:.2g} of the move (within {AGREEMENT:g})")
    return InterfaceChoice(
        CO_SIMULATION, f"the FMU's Co-Simulation agrees with its Model Exchange {agreement}: "
        "using Co-Simulation", difference)


def compare_interfaces(fmu, parameters: dict[str, float], stop_time: float,
                       initial: float = 0.0, final: float = 1.0, tolerance: float | None = None,
                       input: str | None = None) -> tuple[float, str]:
    """The largest difference between the FMU's Co-Simulation and Model Exchange runs of the
    unshaped step and of a two-impulse move (half at 0, half at T/2), over every output and
    state at T and at WINDOW_POINTS more times over the window after it, relative to the move
    (or to the variable's value where larger); and where it is ("at T" or "after T")."""
    from cosim.control.loop import open_plant

    move = abs(final - initial) or 1.0
    stop_time = float(stop_time)
    ends = stop_time * (1.0 + WINDOW_FRACTION * np.arange(WINDOW_POINTS + 1) / WINDOW_POINTS)
    shapers = [Shaper.step(), Shaper([0.5, 0.5], [0.0, 0.5 * stop_time], "two-impulse")]
    runs = {}
    for kind in (CO_SIMULATION, MODEL_EXCHANGE):
        # the comparison's own plants keep quiet about a failing fmi2Reset: the runs that follow
        # say it, once per worker
        with warnings.catch_warnings(), open_plant(fmu, interface=kind, tolerance=tolerance,
                                                   input=input) as plant:
            warnings.simplefilter("ignore", RuntimeWarning)
            plant.set_parameters(parameters)
            runs[kind] = [plant.run(s, float(end), initial, final) for s in shapers
                          for end in ends]
            names = [v.name for v in plant.outputs] + list(plant.states)
    worst, where = 0.0, "at T"
    for k, (cs, me) in enumerate(zip(runs[CO_SIMULATION], runs[MODEL_EXCHANGE])):
        for name in names:
            gap = abs(cs[name] - me[name]) / max(move, abs(me[name]))
            if not math.isfinite(gap):
                return math.inf, "(non-finite values)"
            if gap > worst:
                worst, where = gap, "at T" if k % len(ends) == 0 else "after T"
    return worst, where


def spoken(interface: str) -> str:
    """The interface's name in a sentence: "Co-Simulation", "Model Exchange"."""
    return {CO_SIMULATION: "Co-Simulation", MODEL_EXCHANGE: "Model Exchange"}.get(interface,
                                                                               interface)


def cs_capabilities(plant: Plant) -> dict[str, object] | None:
    """What the FMU's Co-Simulation interface declares (None without one): a fixed internal
    step (FMI 3's fixedInternalStepSize; None where not declared), variable communication steps,
    getting and setting the FMU state, directional derivatives, interpolating inputs over a step
    and the highest order of output derivatives (what a closed loop's coupling can use:
    cosim.control.loop.ClosedLoop.coupling)."""
    element = plant.model_description.coSimulation
    if element is None:
        return None

    def flag(*names):
        return any(bool(getattr(element, n, False)) for n in names)

    fixed = getattr(element, "fixedInternalStepSize", None)
    try:
        fixed = float(fixed) if fixed is not None else None
    except (TypeError, ValueError):
        raise BadInput(f"{plant.path}: fixedInternalStepSize {fixed!r} is not a number") from None
    return {
        "fixed internal step": fixed,
        "variable step sizes": flag("canHandleVariableCommunicationStepSize"),
        "can get/set state": flag("canGetAndSetFMUstate", "canGetAndSetFMUState"),
        "directional derivatives": flag("providesDirectionalDerivative",
                                        "providesDirectionalDerivatives"),
        "interpolates inputs": flag("canInterpolateInputs"),
        "output derivatives up to order": int(getattr(element, "maxOutputDerivativeOrder", 0)
                                              or 0),
    }


#: the first probe's shift of an impulse time, as a fraction of T
PROBE_SHIFT = 1e-6
#: the grid step is found to this fraction of T
PROBE_RESOLUTION = 1e-10


def fixed_step(fmu, parameters: dict[str, float], stop_time: float, initial: float = 0.0,
               final: float = 1.0, tolerance: float | None = None,
               input: str | None = None) -> float | None:
    """The fixed internal step of the FMU's Co-Simulation where its output is piecewise constant
    in an impulse's time (the FMU advances in whole steps of it), else None: FMI 3's declared
    fixedInternalStepSize, or found by probing. The probe moves the second impulse of a
    two-impulse move by PROBE_SHIFT of T; where nothing at T changes, it finds two successive
    times at which the run does change (bisection), whose distance is the step."""
    stop_time = float(stop_time)
    with Plant(fmu, interface=CO_SIMULATION, tolerance=tolerance, input=input) as plant:
        declared = cs_capabilities(plant)["fixed internal step"]
        if declared:
            return declared
        plant.set_parameters(parameters)
        names = [v.name for v in plant.outputs] + list(plant.states)

        def end(t: float) -> tuple:
            result = plant.run(Shaper([0.5, 0.5], [0.0, t]), stop_time, initial, final)
            return tuple(result[n] for n in names)

        t0 = 0.371 * stop_time  # a time on no round grid
        here = end(t0)
        if end(t0 + PROBE_SHIFT * stop_time) != here:
            return None  # the run follows the impulse's time: no grid

        def next_change(t: float, value: tuple) -> float | None:
            """The first time after t at which the run differs from ``value``."""
            shift = PROBE_SHIFT * stop_time
            while end(t + shift) == value:
                shift *= 2.0
                if t + shift >= 0.5 * stop_time + t0:
                    return None
            low, high = t + shift / 2.0, t + shift
            while high - low > PROBE_RESOLUTION * stop_time:
                middle = 0.5 * (low + high)
                low, high = (middle, high) if end(middle) == value else (low, middle)
            return high

        first = next_change(t0, here)
        if first is None:
            return None
        second = next_change(first, end(first))
        if second is None:
            return None
        return float(f"{second - first:.6g}")  # the step as declared: 0.001, not 0.00099999976
