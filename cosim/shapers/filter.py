"""Time-delay filters (input shapers): Eq. 16, G(s) = sum_i A_i exp(-s T_i), and their TOML files.

A shaper turns a step of the reference from ``initial`` to ``final`` into a staircase: at time
``times[i]`` the reference rises by ``amplitudes[i] * (final - initial)``. For a rest-to-rest
manoeuvre the amplitudes sum to one, so the staircase ends at ``final``.
"""

from __future__ import annotations

import bisect
import functools
import itertools
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tomli_w

from cosim.common.files import shown, write_atomically
from cosim.common.toml import read_toml
from cosim.errors import BadInput

# Far more than any design or convolution of classic shapers gives; a run switches at each.
MAX_IMPULSES = 10_000

# An impulse below this fraction of the move moves nothing a plant or a controller could tell.
NEGLIGIBLE = 1e-9

# Impulses closer than this fraction of the final time are one impulse: no plant can tell them
# apart, and an integrator would have to take a step of a few ulps between them.
COINCIDENT = 1e-9


@dataclass(frozen=True)
class Shaper:
    """A time-delay filter, Eq. 16 of Kumar & Singh (2010): G(s) = sum_i A_i exp(-s T_i).

    Parameters
    ----------
    amplitudes : sequence of float
        The impulses' amplitudes ``A_i``; they sum to 1 for a rest-to-rest move.
    times : sequence of float
        Their times ``T_i`` in seconds, strictly ascending, from 0 or later; the last is the
        final time T.
    method : str
        What made it ("modal", "zv", ...), written to its file.
    extra : dict
        Further tables of its file (provenance, achieved costs), kept as read.

    Raises
    ------
    BadInput
        Lengths differ, a value is not finite, or the times are not ascending.

    Examples
    --------
    >>> zv = Shaper([0.5, 0.5], [0.0, 2.0], "zv")
    >>> zv.reference([0.0, 1.0, 2.0])      # the staircase, right-continuous
    array([0.5, 0.5, 1. ])
    """

    amplitudes: tuple[float, ...]
    times: tuple[float, ...]
    method: str = "custom"
    extra: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self):
        amplitudes = tuple(float(a) for a in self.amplitudes)
        times = tuple(float(t) for t in self.times)
        object.__setattr__(self, "amplitudes", amplitudes)
        object.__setattr__(self, "times", times)
        problem = _problem(amplitudes, times)
        if problem:
            raise BadInput(f"invalid shaper: {problem}")

    @classmethod
    def step(cls) -> Shaper:
        """The unshaped step: one impulse of unit amplitude at t = 0."""
        return cls((1.0,), (0.0,), method="step")

    @classmethod
    def read(cls, path: str | os.PathLike) -> Shaper:
        """The shaper in a shaper file (a ``[shaper]`` table of ``method``, ``amplitudes`` and
        ``times``); BadInput naming the file if it cannot be used."""
        return read_shaper(path)

    def write(self, path: str | os.PathLike, **tables: dict) -> None:
        """Write this shaper as a shaper file, with any further ``tables`` after ``[shaper]``;
        the file is written whole or not at all."""
        write_shaper(self, path, **tables)

    @property
    def final_time(self) -> float:
        """The time of the last impulse, the manoeuvre's final time T."""
        return self.times[-1]

    @property
    def gain(self) -> float:
        """G(0) = sum A_i: the fraction of the commanded move the filtered reference reaches."""
        return math.fsum(self.amplitudes)

    def reference(self, t, initial: float = 0.0, final: float = 1.0):
        """The shaped reference at time(s) ``t``; right-continuous (an impulse at t counts at t)."""
        t = np.asarray(t, dtype=float)
        steps = np.searchsorted(np.asarray(self.times), t, side="right")
        cumulative = np.concatenate([[0.0], np.cumsum(self.amplitudes)])
        return initial + (final - initial) * cumulative[steps]

    @functools.cached_property
    def _cumulative(self) -> tuple[float, ...]:
        return tuple(itertools.accumulate(self.amplitudes))

    def level(self, t: float, initial: float = 0.0, final: float = 1.0) -> float:
        """``reference`` at one time, without numpy: a run asks it at every switching time."""
        k = bisect.bisect_right(self.times, t)
        return initial + (final - initial) * (self._cumulative[k - 1] if k else 0.0)

    def without_negligible(self) -> Shaper:
        """This shaper without its impulses smaller than NEGLIGIBLE of the move (what an
        optimizer leaves at an amplitude bound), their sum added to the largest impulse so that
        G(0) stays as it was. The first impulse may go too: the move then starts late, at the
        new first time."""
        keep = [i for i, a in enumerate(self.amplitudes) if abs(a) >= NEGLIGIBLE]
        if len(keep) == len(self.amplitudes) or not keep:
            return self
        amplitudes = [self.amplitudes[i] for i in keep]
        largest = max(range(len(keep)), key=lambda i: abs(amplitudes[i]))
        amplitudes[largest] += math.fsum(self.amplitudes) - math.fsum(amplitudes)
        return Shaper(amplitudes, [self.times[i] for i in keep], self.method, self.extra)

    def _repr_html_(self) -> str:
        """How a notebook shows the shaper: its impulses as a table and the staircase it makes
        of a unit step, a PNG inline (a data: URI)."""
        import base64
        import html
        import io

        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        rows = "".join(f"<tr><td>{i}</td><td>{a:.6g}</td><td>{t:.6g}</td></tr>"
                       for i, (a, t) in enumerate(zip(self.amplitudes, self.times)))
        figure, axis = plt.subplots(figsize=(5.2, 2.4), layout="constrained")
        end = max(self.final_time, 1e-3) * 1.1
        t = np.concatenate([[-0.03 * end], self.times, [end]])
        axis.step(t, self.reference(t), where="post", color="#1f4e9c", linewidth=1.8)
        axis.set_xlabel("time [s]")
        axis.set_ylabel("shaped unit step")
        axis.grid(True, alpha=0.3)
        buffer = io.BytesIO()
        figure.savefig(buffer, format="png", dpi=90)
        plt.close(figure)
        image = base64.b64encode(buffer.getvalue()).decode("ascii")
        return (f"<div><p><b>Shaper {html.escape(self.method)}</b>: {len(self.times)} impulses "
                f"over {self.final_time:.6g} s, sum A = {self.gain:.6g}</p>"
                '<div style="display:flex;gap:1.5em;align-items:flex-start;flex-wrap:wrap">'
                "<table><tr><th>i</th><th>A_i</th><th>t_i [s]</th></tr>"
                f"{rows}</table>"
                f'<img alt="the shaped unit step" src="data:image/png;base64,{image}">'
                "</div></div>")

    def merged(self, tolerance: float = COINCIDENT) -> Shaper:
        """This shaper with impulses closer than ``tolerance`` of its final time made one, at
        the first one's time with their amplitudes summed."""
        gap = tolerance * self.times[-1]
        amplitudes, times = [self.amplitudes[0]], [self.times[0]]
        for a, t in zip(self.amplitudes[1:], self.times[1:]):
            if t - times[-1] < gap:
                amplitudes[-1] += a
            else:
                amplitudes.append(a)
                times.append(t)
        if len(times) == len(self.times):
            return self
        return Shaper(amplitudes, times, self.method, self.extra)

    def __str__(self) -> str:
        rows = "\n".join(f"  A={a:9.5f}  t={t:9.4f} s" for a, t in zip(self.amplitudes, self.times))
        return f"Shaper {self.method!r}, {len(self.times)} impulses, sum A = {self.gain:.6f}\n{rows}"


def _problem(amplitudes: tuple[float, ...], times: tuple[float, ...]) -> str | None:
    if len(amplitudes) != len(times):
        return f"'amplitudes' has {len(amplitudes)} values but 'times' has {len(times)}"
    if not amplitudes:
        return "it has no impulses"
    if not all(math.isfinite(v) for v in amplitudes + times):
        return "amplitudes and times must be finite numbers"
    if times[0] < 0:
        return f"times must not be negative (first is {times[0]})"
    for i in range(1, len(times)):
        if times[i] <= times[i - 1]:
            return f"times must be strictly ascending (times[{i}] = {times[i]} follows {times[i - 1]})"
    return None


def read_shaper(path: str | os.PathLike) -> Shaper:
    """Read a shaper file (a ``[shaper]`` table with ``method``, ``amplitudes``,
    ``times``); tables other than ``[shaper]`` are kept in ``extra`` and otherwise ignored.
    Impulses closer than COINCIDENT of the final time are merged (``Shaper.merged``)."""
    path = Path(path)
    _, document = read_toml(path, "shaper")
    table = document.get("shaper")
    if not isinstance(table, dict):
        raise BadInput(f"{shown(path)}: no [shaper] table")
    for key in ("amplitudes", "times"):
        values = table.get(key)
        if not isinstance(values, list) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in values
        ):
            raise BadInput(f"{shown(path)}: [shaper] {key} must be a list of numbers")
        if len(values) > MAX_IMPULSES:
            raise BadInput(f"{shown(path)}: [shaper] {key} has {len(values):,} values, more "
                           f"than the {MAX_IMPULSES:,} impulses a shaper file may hold")
    method = table.get("method", "custom")
    if not isinstance(method, str):
        raise BadInput(f"{shown(path)}: [shaper] method must be a string")
    if not all(abs(v) <= sys.float_info.max for v in table["amplitudes"] + table["times"]):
        raise BadInput(f"{shown(path)}: amplitudes and times must be finite numbers")
    problem = _problem(tuple(map(float, table["amplitudes"])), tuple(map(float, table["times"])))
    if problem:
        raise BadInput(f"{shown(path)}: {problem}")
    extra = {k: v for k, v in document.items() if k != "shaper"}
    return Shaper(tuple(table["amplitudes"]), tuple(table["times"]), method, extra).merged()


def shaper_toml(shaper: Shaper, **tables: dict) -> str:
    """``shaper`` as the TOML text of a shaper file, with any further ``tables`` after
    ``[shaper]``."""
    document = {
        "shaper": {
            "method": shaper.method,
            "amplitudes": list(shaper.amplitudes),
            "times": list(shaper.times),
        }
    }
    document.update(tables)
    return tomli_w.dumps(document)


def write_shaper(shaper: Shaper, path: str | os.PathLike, **tables: dict) -> None:
    """Write ``shaper`` as TOML, with any further ``tables`` after ``[shaper]``; whole or not at
    all (a temporary file renamed into place)."""
    write_atomically(path, shaper_toml(shaper, **tables))
