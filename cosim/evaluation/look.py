"""One run of a plant to look at (``cosim simulate``): long enough to see what the machine does
after the shaper's last impulse, optionally beside the unshaped step, with the FMU's units on
every column and axis.

By default the run goes on past the shaper's end by the settle window of cosim.run.settle: three
periods of the slowest flexible mode of the linearization about the final reference. A bare plant
(a free mass driven by a force) has no equilibrium under a constant input: its modes are then
taken about the rest it starts from, and the run says so.
"""

from __future__ import annotations

import csv
import difflib
import io
import math
from dataclasses import dataclass

import numpy as np

from cosim.errors import BadInput, SimulationFailed
from cosim.shapers.filter import Shaper

__all__ = ["Look", "csv_text", "look", "plotted", "settle_window", "unit_label"]

# A plot starts this fraction of the run before t = 0, with the input at its rest value there,
# so that the step at t = 0 shows as the step it is.
LEAD_IN = 0.04

# Past the shaper's end where the plant cannot be linearized (no Model Exchange) and declares
# no default stop time: long enough for most machines' slowest modes to show a few periods.
FALLBACK_WINDOW = 10.0


@dataclass
class Look:
    """A run's trajectory (and the unshaped step's over the same times, if asked), what ended
    it, and the units of its columns."""

    trajectory: np.ndarray
    step: np.ndarray | None
    result: object  # the shaped run's cosim.run.schedule.RunResult
    stop_time: float
    window: float | None  # seconds run past the shaper's end; None: --stop-time given
    window_note: str
    units: dict[str, str]
    # why the window was sized about the rest instead of the final reference's equilibrium:
    # the first clause of the equilibrium's failure ("no equilibrium found at force=1"); "" else
    no_equilibrium: str = ""


def settle_window(plant, final: float) -> tuple[float, str]:
    """Seconds to run past a shaper's end, and a note saying where they come from."""
    window, note, _ = sized_window(plant, final)
    return window, note


def sized_window(plant, final: float) -> tuple[float, str, str]:
    """``settle_window`` and, where the final reference has no equilibrium (a bare plant under a
    constant force), why: the window then comes from the modes about the rest at 0."""
    from cosim.modes.model import settle_model
    from cosim.run.settle import WINDOW_PERIODS

    missing = ""
    if "ModelExchange" in plant.kinds and plant.outputs:
        output, parameters = plant.outputs[0].name, plant.parameter_values
        try:
            model = settle_model(plant, parameters, output, final)
            where = ""
        except SimulationFailed as error:
            try:
                model = settle_model(plant, parameters, output, 0.0)
            except SimulationFailed:
                raise error from None
            missing = str(error).split(":")[0]
            where = f" about the rest at {plant.input.name}=0"
        if model.slowest_period is not None:
            window = WINDOW_PERIODS * model.slowest_period
            return window, (f"{window:.4g} s past the shaper's end: {WINDOW_PERIODS} periods of "
                            f"the slowest flexible mode{where} ({model.slowest_period:.4g} s)"), missing
    window = plant.default_experiment.get("stop_time") or FALLBACK_WINDOW
    source = "the FMU's default stop time" if plant.default_experiment.get("stop_time") else (
        "no default stop time either")
    return float(window), (f"{window:g} s past the shaper's end (no flexible mode found to size "
                           f"the window, {source}; --settle-window sets it)"), missing


def look(plant, shaper: Shaper, final: float, points: int, stop_time: float | None = None,
         window: float | None = None, compare_step: bool = False,
         variables: tuple[str, ...] = ()) -> Look:
    """Run ``shaper`` on ``plant`` (parameters already set) to ``stop_time``, by default the
    shaper's end plus the settle window (``window`` seconds if given), recording ``points``
    evenly spaced points; with ``compare_step`` the unshaped step too, at the same times."""
    recorded = recordable(plant)
    for name in variables:
        if name not in recorded:
            close = difflib.get_close_matches(name, recorded, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise BadInput(f"--plot-var {name}: not recorded in a run of {plant.name}{hint} "
                           f"(the input, outputs and states: {', '.join(recorded)})")
    note = missing = ""
    if stop_time is None:
        if window is None:
            window, note, missing = sized_window(plant, final)
        else:
            note = f"{window:g} s past the shaper's end (--settle-window)"
        stop_time = shaper.final_time + window
    times = np.linspace(0.0, stop_time, points)
    result = plant.run(shaper, stop_time=stop_time, final=final, trajectory=times)
    step = None
    if compare_step:
        step = plant.run(Shaper.step(), stop_time=stop_time, final=final,
                         trajectory=times).trajectory
    units = {v.name: v.unit for v in plant.variables.values() if v.unit}
    units["time"] = "s"
    return Look(result.trajectory, step, result, stop_time, window, note, units, missing)


def plotted(seen: Look, input_name: str, outputs: list[str],
            initial: float = 0.0) -> tuple[np.ndarray, np.ndarray | None]:
    """The trajectory (and the step's) to draw: a first row LEAD_IN of the run before t = 0,
    where the input rests at ``initial`` and the states at their start values (the first row's),
    and the ``outputs`` are not drawn (NaN: one may depend on the input directly)."""
    def lead(trajectory):
        if trajectory is None or len(trajectory) == 0:
            return trajectory
        first = trajectory[:1].copy()
        first["time"] = -LEAD_IN * seen.stop_time
        first[input_name] = initial
        for name in outputs:
            first[name] = np.nan
        return np.concatenate([first, trajectory])

    return lead(seen.trajectory), lead(seen.step)


def recordable(plant) -> list[str]:
    """The variables a run records: the input, the outputs and the states."""
    return [plant.input.name, *(v.name for v in plant.outputs), *plant.states]


def unit_label(name: str, units: dict[str, str]) -> str:
    """``name [unit]``, or the bare name where the FMU declares no unit."""
    unit = units.get(name)
    return f"{name} [{unit}]" if unit else name


def csv_text(seen: Look) -> str:
    """The trajectory as CSV, headers with units; with the step compared, its columns follow
    as ``NAME (step) [unit]``."""
    names = list(seen.trajectory.dtype.names)
    headers = [unit_label(n, seen.units) for n in names]
    columns = [seen.trajectory[n] for n in names]
    if seen.step is not None:
        extra = [n for n in names if n != "time"]
        headers += [unit_label(n, seen.units).replace(n, f"{n} (step)", 1) for n in extra]
        columns += [seen.step[n] for n in extra]
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(headers)
    writer.writerows([_number(v) for v in row] for row in np.column_stack(columns))
    return buffer.getvalue()


def _number(value: float) -> str:
    return f"{value:.12g}" if math.isfinite(value) else "nan"
