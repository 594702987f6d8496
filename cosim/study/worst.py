"""The true worst case between the samples: a bounded search about each shaper's worst sample.

A shaper's residual (or cost) over the uncertain box is a ridged function: each mode's residual
has lobes whose peaks fall between the points of any fixed grid, so the worst sample of the
validation set can lie well below the worst of the box. Starting at the worst sample, each round
tries points spread along every uncertain parameter's axis between the worst point's neighbours
(the bracket), moves to the best of them and narrows the bracket to that point's neighbours,
until a round raises the worst by less than ``GROWTH`` (relative) or the rounds run out. A
coordinate-wise search: along one axis it is a bounded 1-D search that shrinks its bracket by
``POINTS + 1`` per round.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from cosim.robust.sampling import Samples

__all__ = ["GROWTH", "POINTS", "ROUNDS", "Worst", "brackets", "refine_worst"]

GROWTH = 0.005  # a round raising the worst by less than this fraction ends the search
POINTS = 4  # new points tried along each axis per round
ROUNDS = 6  # at most; the bracket is then (POINTS + 1) ** -ROUNDS of the samples' spacing


@dataclass(frozen=True)
class Worst:
    """Where a quantity's search ended: its largest value found, at ``parameters``; the sample
    set's own worst for comparison, and the points the search ran."""

    value: float
    parameters: dict[str, float]
    sampled: float
    evaluated: int

    @property
    def growth(self) -> float:
        """How far the search raised the sample set's worst (relative)."""
        return self.value / self.sampled - 1.0 if self.sampled > 0 else 0.0


def brackets(samples: Samples, j: int, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """``[i] = (below, above)``: along each parameter i, the nearest other value the sample set
    holds on either side of sample j's (the box's edge where none is)."""
    point = samples.values[j]
    out = np.empty((len(point), 2))
    for i, x in enumerate(point):
        axis = samples.values[:, i]
        below, above = axis[axis < x], axis[axis > x]
        out[i] = (below.max() if below.size else low[i], above.min() if above.size else high[i])
    return out


def refine_worst(evaluate: Callable[[dict[str, np.ndarray]], dict[str, np.ndarray]],
                 values: dict[str, np.ndarray], samples: Samples, low: np.ndarray,
                 high: np.ndarray) -> dict[str, Worst]:
    """Each key's worst over the box, searched from its worst sample in ``values[key]`` (one
    value per sample of ``samples``). ``evaluate({key: points[k, i]})`` returns each key's
    values at its points; it is called once per round for all keys still searching, so a caller
    can run every key's points in one batch. Keys whose values are all non-finite or zero keep
    their sample worst.

    Along one axis at a time (coordinate ascent): the axis's bracket shrinks about the best point
    each round until a round adds less than ``GROWTH``; then the next axis, its bracket the
    samples' spacing about the point; the search ends when a cycle over every axis adds less than
    ``GROWTH`` (one axis: when its search does), or after ``ROUNDS`` rounds per axis."""
    dimensions = len(samples.names)
    searches = {}
    for key, v in values.items():
        finite = np.where(np.isfinite(v), v, -np.inf)
        j = int(np.argmax(finite))
        first = brackets(samples, j, low, high)
        searches[key] = _Search(samples.values[j].astype(float), float(finite[j]), first,
                                first - samples.values[j][:, None])
        if not (np.isfinite(finite[j]) and finite[j] > 0 and dimensions):
            searches[key].active = False
    for _ in range(ROUNDS * max(dimensions, 1)):
        asked = {key: s.candidates() for key, s in searches.items() if s.active}
        asked = {key: points for key, points in asked.items() if len(points)}
        if not asked:
            break
        answers = evaluate(asked)
        for key, points in asked.items():
            searches[key].update(points, answers[key], low, high)
    return {key: Worst(s.v, dict(zip(samples.names, map(float, s.x))), s.sampled, s.evaluated)
            for key, s in searches.items()}


class _Search:
    """One key's coordinate ascent: its best point and value, the current axis and bracket."""

    def __init__(self, x: np.ndarray, v: float, bracket: np.ndarray, spacing: np.ndarray):
        self.x, self.v, self.sampled = x, v, v
        self.bracket, self.spacing = bracket, spacing  # spacing[i]: (below, above) offsets
        self.axis, self.passes, self.evaluated, self.active = 0, 0, 0, True
        self.pass_start = self.cycle_start = v

    def candidates(self) -> np.ndarray:
        """``POINTS`` points along the current axis, evenly inside its bracket, x excluded."""
        i, (below, above) = self.axis, self.bracket[self.axis]
        out = []
        for t in np.linspace(below, above, POINTS + 2)[1:-1]:
            if not np.isclose(t, self.x[i], rtol=0.0, atol=1e-12 * max(1.0, abs(self.x[i]))):
                point = self.x.copy()
                point[i] = t
                out.append(point)
        return np.array(out).reshape(-1, len(self.x))

    def update(self, points: np.ndarray, found: np.ndarray, low: np.ndarray,
               high: np.ndarray) -> None:
        found = np.where(np.isfinite(found), found, -np.inf)
        self.evaluated += len(points)
        before, i = self.v, self.axis
        k = int(np.argmax(found))
        if found[k] > self.v:
            self.x, self.v = points[k].copy(), float(found[k])
        axis = np.concatenate([self.bracket[i], points[:, i]])
        lower, upper = axis[axis < self.x[i]], axis[axis > self.x[i]]
        self.bracket[i] = (lower.max() if lower.size else self.x[i],
                           upper.min() if upper.size else self.x[i])
        if self.v > before * (1 + GROWTH):
            return  # this axis still gains: narrow on
        self.passes += 1
        dimensions = len(self.x)
        if self.passes % dimensions == 0:  # a cycle over every axis done
            if dimensions == 1 or self.v <= self.cycle_start * (1 + GROWTH):
                self.active = False
                return
            self.cycle_start = self.v
        self.axis = (i + 1) % dimensions
        j = self.axis
        self.bracket[j] = np.clip(self.x[j] + self.spacing[j], low[j], high[j])
