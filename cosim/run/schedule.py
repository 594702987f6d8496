"""The schedule of one run and what it returns: the communication points a shaped input needs
(its switching times, merged where closer than ``MERGE_INTERVAL``, and T), the point from which a
variant of a shaper can restart from a saved state, and the ``RunResult`` read at T.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cosim.errors import BadInput
from cosim.run.settle import Residual
from cosim.shapers.filter import Shaper

# Switching times closer than this fraction of the run are one switching time: an FMU cannot
# take a communication step of a few ulps (an optimizer's iterate may put two impulses there).
MERGE_INTERVAL = 1e-12


@dataclass
class RunResult:
    """What one run of the plant ends in, read at ``time`` after the input has been set to its
    final value (README: "The final time")."""

    time: float
    reference: float
    states: dict[str, float]
    outputs: dict[str, float]
    trajectory: np.ndarray | None = field(default=None, repr=False)
    residual: Residual | None = None  # what the run did in its settle window past ``time``

    def __getitem__(self, name: str) -> float:
        if name in self.outputs:
            return self.outputs[name]
        if name in self.states:
            return self.states[name]
        raise KeyError(name)



def run_schedule(shaper: Shaper | None, stop_time: float | None, trajectory,
                 default_stop: float) -> tuple[Shaper, float, list[float], np.ndarray | None]:
    """What one run does when: the shaper (a unit step where None), the stop time (the shaper's
    end, or ``default_stop`` for a step), the communication points, and the recording times
    asked for by ``trajectory`` (an array of times, or their number evenly spaced; None: no
    recording), which become communication points too."""
    shaper = shaper or Shaper.step()
    if stop_time is None:
        stop_time = shaper.final_time
        if stop_time <= 0:
            stop_time = default_stop
    stop_time = float(stop_time)
    if not (stop_time > 0 and math.isfinite(stop_time)):
        raise BadInput(f"the stop time must be a positive number, not {stop_time}")
    points = switch_points(shaper, stop_time)
    record = None
    if trajectory is not None:
        if isinstance(trajectory, (int, np.integer)):
            record = np.linspace(0.0, stop_time, int(trajectory))
        else:
            record = np.asarray(trajectory, dtype=float)
            record = record[(record >= 0) & (record <= stop_time)]
        points = sorted(set(points) | {float(t) for t in record if t > 0})
    return shaper, stop_time, points, record


def switch_points(shaper: Shaper, stop_time: float) -> list[float]:
    """A run's communication points: the switching times inside (0, stop_time), and stop_time."""
    return [t for t in shaper.times if 0 < t < stop_time] + [stop_time]


def restart_point(base: Shaper, variant: Shaper, stop_time: float, initial: float,
                   final: float) -> float | None:
    """The last communication point p of ``base`` up to which a run of ``variant`` is the same
    run: the same points before p, p one of them, the same input before p. None where the two
    runs are the same run all the way (the same result)."""
    if base.level(0.0, initial, final) != variant.level(0.0, initial, final):
        return 0.0
    restart = 0.0
    for p, q in zip(switch_points(base, stop_time), switch_points(variant, stop_time)):
        if p != q:
            return restart
        restart = p
        if base.level(p, initial, final) != variant.level(p, initial, final):
            return restart
    if len(switch_points(base, stop_time)) == len(switch_points(variant, stop_time)):
        return None
    return restart
