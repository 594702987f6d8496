"""A shaper for a machine controller: its impulse times rounded to whole controller cycles, and
the filter as source a controller runs once per cycle (a C header, an IEC 61131-3 Structured
Text function block) or as a table (CSV, JSON).

The filter is Eq. 16 in discrete time on deviations from the reference at rest ``u0``:

    y[k] = u0 + sum_i A_i (u[k - n_i] - u0),    n_i = T_i / Ts cycles,

which turns a step of ``u`` into cosim's staircase (cosim.shapers.filter) and any other reference into
the superposition of the staircases of its steps. The past references live in a ring buffer
of ``n_max + 1`` values, allocated once (statically), never per cycle.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass

from cosim.errors import BadInput
from cosim.shapers.filter import Shaper

__all__ = ["FORMATS", "MAX_HISTORY", "Rounded", "c_header", "export", "round_to_cycles",
           "structured_text", "table_csv", "table_json"]

FORMATS = ("c", "st", "csv", "json")
# Past references a filter keeps: 8 MB of doubles. A longer history means a cycle time far
# shorter than the shaper needs; the message says so.
MAX_HISTORY = 1_000_000


@dataclass(frozen=True)
class Rounded:
    """A shaper whose impulse times are whole multiples of ``cycle_time``.

    ``delays[i]`` is impulse i's time in cycles; ``largest_shift`` the largest |rounded - given|
    time over the impulses, in seconds (``shifted`` the impulse it belongs to); ``merged`` how
    many impulses fell on a cycle another impulse already held (their amplitudes add)."""

    shaper: Shaper
    original: Shaper
    cycle_time: float
    delays: tuple[int, ...]
    largest_shift: float
    shifted: int
    merged: int

    @property
    def history(self) -> int:
        """Past references the filter keeps: the last impulse's delay and the present one."""
        return self.delays[-1] + 1

    def describe(self) -> str:
        """One line: the cycle, the largest shift, what was merged, the kept sum."""
        if self.largest_shift <= 1e-9 * self.cycle_time:  # already on cycles, up to rounding
            text = f"impulse times already on whole cycles of {self.cycle_time:g} s (no shift)"
        else:
            text = (f"impulse times rounded to whole cycles of {self.cycle_time:g} s: largest "
                    f"shift {self.largest_shift:.3g} s (impulse {self.shifted + 1} of "
                    f"{len(self.original.times)})")
        if self.merged:
            text += f", {self.merged} impulse(s) merged into a neighbour on the same cycle"
        return text + f"; sum of amplitudes kept at {self.shaper.gain:.15g}"


def round_to_cycles(shaper: Shaper, cycle_time: float) -> Rounded:
    """Round each impulse time to the nearest whole cycle of ``cycle_time`` seconds. Impulses
    that land on one cycle become one impulse with their summed amplitude, so the sum of the
    amplitudes (the filter's static gain G(0) of Eq. 16) is kept exactly as it was."""
    if not (isinstance(cycle_time, (int, float)) and math.isfinite(cycle_time) and cycle_time > 0):
        raise BadInput(f"--cycle-time must be a positive number of seconds, not {cycle_time}")
    cycles = [round(t / cycle_time) for t in shaper.times]
    if cycles[-1] + 1 > MAX_HISTORY:
        raise BadInput(f"--cycle-time {cycle_time:g} s: the shaper's {shaper.final_time:g} s "
                       f"are {cycles[-1]} cycles, more than the {MAX_HISTORY - 1} a filter "
                       "keeps; choose a longer cycle time")
    amplitudes: dict[int, list[float]] = {}
    for n, a in zip(cycles, shaper.amplitudes):
        amplitudes.setdefault(n, []).append(a)
    delays = tuple(sorted(amplitudes))
    summed = tuple(math.fsum(amplitudes[n]) for n in delays)
    shifts = [abs(n * cycle_time - t) for n, t in zip(cycles, shaper.times)]
    worst = max(range(len(shifts)), key=shifts.__getitem__)
    rounded = Shaper(summed, tuple(n * cycle_time for n in delays), shaper.method,
                     dict(shaper.extra))
    return Rounded(rounded, shaper, float(cycle_time), delays, shifts[worst], worst,
                   len(cycles) - len(delays))


def _identifier(text: str) -> str:
    """A C / Structured Text identifier made from a shaper's method name."""
    name = re.sub(r"\W", "_", text.strip()) or "shaper"
    return name if not name[0].isdigit() else f"s_{name}"


def _number(value: float) -> str:
    """The shortest text that reads back as exactly this double."""
    return repr(float(value))


def _source_lines(rounded: Rounded, source: str) -> list[str]:
    shaper = rounded.shaper
    source = source.replace("*/", "* /").replace("*)", "* )")  # cannot end the comment
    return [
        f"shaper '{shaper.method}' from {source}: {len(shaper.times)} impulses over "
        f"{shaper.final_time:g} s",
        f"controller cycle {rounded.cycle_time:g} s; {rounded.describe()}",
        "y[k] = u0 + sum_i A_i (u[k - n_i] - u0): the reference u shaped cycle by cycle, u0",
        "the reference at rest (set at reset); a step of u becomes the shaper's staircase",
    ]


def c_header(rounded: Rounded, source: str = "cosim") -> str:
    """A self-contained C99 header: the impulse table and a ring-buffer filter (static inline
    functions, so a file that includes it without calling them compiles without warnings) with
    ``<name>_reset(&f, u0)`` (at rest, before the first cycle) and ``y = <name>_step(&f, u)``
    (once per cycle). No allocation: the buffer is part of the filter's struct."""
    name = f"cosim_{_identifier(rounded.shaper.method)}"
    guard = f"{name.upper()}_SHAPER_H"
    n = len(rounded.delays)
    amplitudes = ", ".join(_number(a) for a in rounded.shaper.amplitudes)
    delays = ", ".join(f"{d}u" for d in rounded.delays)
    comment = "\n".join(f" * {line}" for line in _source_lines(rounded, source))
    return f"""/*
{comment}
 * Generated by cosim export.
 */
#ifndef {guard}
#define {guard}

#define {name.upper()}_IMPULSES {n}
#define {name.upper()}_HISTORY {rounded.history}u
#define {name.upper()}_CYCLE_TIME {_number(rounded.cycle_time)}

/* A_i of Eq. 16 and their delays n_i in controller cycles (T_i = n_i * cycle time) */
static const double {name}_amplitudes[{n}] = {{{amplitudes}}};
static const unsigned long {name}_delays[{n}] = {{{delays}}};

typedef struct {{
    double history[{name.upper()}_HISTORY]; /* past references, a ring buffer */
    unsigned long head;                     /* where the present reference is */
    double rest;                            /* u0, the reference at rest */
}} {name}_filter;

/* Start at rest at the reference u0: as if u had been u0 forever. */
static inline void {name}_reset({name}_filter *f, double u0)
{{
    unsigned long k;
    for (k = 0; k < {name.upper()}_HISTORY; ++k)
        f->history[k] = u0;
    f->head = 0;
    f->rest = u0;
}}

/* One controller cycle: the unshaped reference u in, the shaped reference out. */
static inline double {name}_step({name}_filter *f, double u)
{{
    double y = f->rest;
    int i;
    f->head = (f->head + 1u) % {name.upper()}_HISTORY;
    f->history[f->head] = u;
    for (i = 0; i < {name.upper()}_IMPULSES; ++i) {{
        unsigned long past = (f->head + {name.upper()}_HISTORY - {name}_delays[i]) % {name.upper()}_HISTORY;
        y += {name}_amplitudes[i] * (f->history[past] - f->rest);
    }}
    return y;
}}

#endif /* {guard} */
"""


def structured_text(rounded: Rounded, source: str = "cosim") -> str:
    """An IEC 61131-3 Structured Text function block doing what ``c_header``'s filter does:
    call it once per PLC cycle with ``Reference``; ``Shaped`` is the shaped reference. It
    starts at rest at the first call's reference; ``Reset := TRUE`` starts it again there."""
    name = f"FB_Shaper_{_identifier(rounded.shaper.method)}"
    n = len(rounded.delays)
    last = rounded.history - 1
    amplitudes = ", ".join(_number(a) for a in rounded.shaper.amplitudes)
    delays = ", ".join(str(d) for d in rounded.delays)
    comment = "\n".join(f"    {line}" for line in _source_lines(rounded, source))
    return f"""(*
{comment}
    Generated by cosim export.
*)
FUNCTION_BLOCK {name}
VAR_INPUT
    Reference : LREAL;  (* the unshaped reference this cycle *)
    Reset : BOOL;       (* TRUE: start again at rest at this cycle's Reference *)
END_VAR
VAR_OUTPUT
    Shaped : LREAL;     (* the shaped reference this cycle *)
END_VAR
VAR
    Amplitudes : ARRAY[0..{n - 1}] OF LREAL := [{amplitudes}];
    Delays : ARRAY[0..{n - 1}] OF DINT := [{delays}];  (* cycles of {rounded.cycle_time:g} s *)
    History : ARRAY[0..{last}] OF LREAL;  (* past references, a ring buffer *)
    Head : DINT := 0;
    Rest : LREAL := 0.0;
    Started : BOOL := FALSE;
    Past : DINT;
    i : DINT;
END_VAR

IF Reset OR NOT Started THEN
    FOR i := 0 TO {last} DO
        History[i] := Reference;
    END_FOR;
    Head := 0;
    Rest := Reference;
    Started := TRUE;
END_IF;
Head := (Head + 1) MOD {rounded.history};
History[Head] := Reference;
Shaped := Rest;
FOR i := 0 TO {n - 1} DO
    Past := (Head + {rounded.history} - Delays[i]) MOD {rounded.history};
    Shaped := Shaped + Amplitudes[i] * (History[Past] - Rest);
END_FOR;
END_FUNCTION_BLOCK
"""


def table_csv(shaper: Shaper, rounded: Rounded | None = None) -> str:
    """One row per impulse: its amplitude and time, and with a cycle time its delay in cycles."""
    if rounded is None:
        rows = ["impulse,amplitude,time_s"]
        rows += [f"{i + 1},{_number(a)},{_number(t)}"
                 for i, (a, t) in enumerate(zip(shaper.amplitudes, shaper.times))]
    else:
        rows = ["impulse,amplitude,time_s,cycles"]
        rows += [f"{i + 1},{_number(a)},{_number(t)},{d}" for i, (a, t, d) in
                 enumerate(zip(rounded.shaper.amplitudes, rounded.shaper.times, rounded.delays))]
    return "\n".join(rows) + "\n"


def table_json(shaper: Shaper, rounded: Rounded | None = None) -> str:
    """The shaper as one JSON object; with a cycle time also the delays in cycles, the largest
    shift and the original times."""
    document = {"method": shaper.method, "amplitudes": list(shaper.amplitudes),
                "times": list(shaper.times), "sum": shaper.gain}
    if rounded is not None:
        document.update({"method": rounded.shaper.method,
                         "amplitudes": list(rounded.shaper.amplitudes),
                         "times": list(rounded.shaper.times), "sum": rounded.shaper.gain,
                         "cycle_time": rounded.cycle_time, "cycles": list(rounded.delays),
                         "largest_shift": rounded.largest_shift,
                         "original_times": list(shaper.times)})
    return json.dumps(document, indent=1) + "\n"


def export(shaper: Shaper, form: str, cycle_time: float | None = None,
           source: str = "cosim") -> tuple[str, Rounded | None]:
    """The text of ``shaper`` in format ``form`` (one of FORMATS), rounded to ``cycle_time``
    where one is given (C and Structured Text need one: they run once per cycle)."""
    if form not in FORMATS:
        raise BadInput(f"--format must be one of {', '.join(FORMATS)}, not {form!r}")
    if cycle_time is None and form in ("c", "st"):
        raise BadInput(f"--format {form} needs --cycle-time TS: the filter runs once per "
                       "controller cycle of TS seconds")
    rounded = None if cycle_time is None else round_to_cycles(shaper, cycle_time)
    if form == "c":
        return c_header(rounded, source), rounded
    if form == "st":
        return structured_text(rounded, source), rounded
    if form == "csv":
        return table_csv(shaper, rounded), rounded
    return table_json(shaper, rounded), rounded
