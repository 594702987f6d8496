"""Which FMI interface runs a plant, chosen by evidence: where an FMU offers both, the nominal
sample's unshaped step and one shaped move run through its Co-Simulation and its Model Exchange
(cosim's own integrator at the plant's tolerance), and Model Exchange runs where the two differ
by more than a residual could bear (``AGREEMENT`` of the move, at T or over the window after it).
Many exported FMUs step their Co-Simulation with a fixed-step method, which can be both wrong by
much more than a residual and piecewise constant in the impulse times.

Also what a Co-Simulation interface declares it can do (``cs_capabilities``), for ``cosim info``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim.errors import BadInput
from cosim.fmi.plant import Plant
from cosim.shapers.filter import Shaper

CO_SIMULATION, MODEL_EXCHANGE = "CoSimulation", "ModelExchange"
#: the two interfaces agree where every output and state differs by less than this fraction of
#: the move (or of the variable's own peak, where larger), at T and over the window after it
AGREEMENT = 1e-4
#: the window after T the comparison watches, as a fraction of T
WINDOW_FRACTION = 0.5
#: recorded points over [0, T + window]
POINTS = 31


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
        return InterfaceChoice(interface, f"{_spoken(interface)}, as [plant] interface says")
    if len(kinds) == 1:
        return InterfaceChoice(kinds[0], f"{_spoken(kinds[0])}, the only interface {name} has")
    difference, where = compare_interfaces(fmu, parameters, stop_time, initial, final,
                                           tolerance, input)
    if difference > AGREEMENT:
        return InterfaceChoice(
            MODEL_EXCHANGE, f"the FMU's Co-Simulation differs from its Model Exchange by "
            f"{difference:.2g} {where}: using Model Exchange", difference)
    return InterfaceChoice(
        CO_SIMULATION, f"the FMU's Co-Simulation agrees with its Model Exchange to "
        f"{difference:.2g} of the move: using Co-Simulation", difference)


def compare_interfaces(fmu, parameters: dict[str, float], stop_time: float,
                       initial: float = 0.0, final: float = 1.0, tolerance: float | None = None,
                       input: str | None = None) -> tuple[float, str]:
    """The largest difference between the FMU's Co-Simulation and Model Exchange runs of the
    unshaped step and of a two-impulse move (half at 0, half at T/2), over every output and
    state, relative to the move (or to the variable's peak where larger); and where it is
    ("at T" or "after T")."""
    move = abs(final - initial) or 1.0
    stop_time = float(stop_time)
    end = stop_time * (1.0 + WINDOW_FRACTION)
    times = np.unique(np.concatenate([np.linspace(0.0, end, POINTS), [stop_time]]))
    at_t = int(np.searchsorted(times, stop_time))
    shapers = [Shaper.step(), Shaper([0.5, 0.5], [0.0, 0.5 * stop_time], "two-impulse")]
    runs = {}
    for kind in (CO_SIMULATION, MODEL_EXCHANGE):
        with Plant(fmu, interface=kind, tolerance=tolerance, input=input) as plant:
            plant.set_parameters(parameters)
            runs[kind] = [plant.run(s, end, initial, final, trajectory=times).trajectory
                          for s in shapers]
            names = [v.name for v in plant.outputs] + list(plant.states)
    worst, where = 0.0, "at T"
    for cs, me in zip(runs[CO_SIMULATION], runs[MODEL_EXCHANGE]):
        for name in names:
            scale = max(move, float(np.max(np.abs(me[name]))))
            gap = np.abs(cs[name] - me[name]) / scale
            if not np.all(np.isfinite(gap)):
                return float("inf"), "(non-finite values)"
            if gap[at_t] > worst:
                worst, where = float(gap[at_t]), "at T"
            if float(np.max(gap[at_t:])) > worst:
                worst, where = float(np.max(gap[at_t:])), "after T"
    return worst, where


def _spoken(interface: str) -> str:
    return {CO_SIMULATION: "Co-Simulation", MODEL_EXCHANGE: "Model Exchange"}.get(interface,
                                                                               interface)


def cs_capabilities(plant: Plant) -> dict[str, object] | None:
    """What the FMU's Co-Simulation interface declares (None without one): a fixed internal
    step (FMI 3's fixedInternalStepSize; None where not declared), variable communication steps,
    getting and setting the FMU state, directional derivatives."""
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
    }
