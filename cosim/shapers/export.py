"""A shaper for a machine controller: its impulse times rounded to whole controller cycles, and
the filter as source a controller runs once per cycle (a C header, an IEC 61131-3 Structured
Text function block) or as a table (CSV, JSON).

The filter is Eq. 16 in discrete time on deviations from the reference at rest ``u0``:

    y[k] = u0 + sum_i A_i (u[k - n_i] - u0),    n_i = T_i / Ts cycles,

which turns a step of ``u`` into cosim's staircase (cosim.shapers.filter) and any other reference into
the superposition of the staircases of its steps. The filters compute it as

    y[k] = u[k] - (1 - G) (u[k] - u0) - sum_i A_i (u[k] - u[k - n_i]),    G = sum_i A_i,

the same sum arranged so that a reference held still gives terms of exactly zero: with G = 1
(up to UNIT_GAIN, the term then left out) the output *is* the held reference, to the bit. The
past references live in a ring buffer of ``n_max + 1`` values, allocated once (statically),
never per cycle.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import struct
import unicodedata
from dataclasses import dataclass
from pathlib import PurePath

from cosim.errors import BadInput
from cosim.shapers.filter import Shaper

__all__ = ["FORMATS", "MAX_HISTORY", "REAL_TYPES", "Rounded", "UNIT_GAIN", "c_header",
           "check_name", "default_name", "export", "round_to_cycles", "structured_text",
           "table_csv", "table_json"]

FORMATS = ("c", "st", "csv", "json")
REAL_TYPES = ("LREAL", "REAL")  # what a Structured Text block computes in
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


# Words an IEC 61131-3 function block may not be named (3rd edition and TwinCAT's additions);
# a name built by cosim always starts with FB_, so only a chosen --name can hit one.
_ST_KEYWORDS = frozenset("""
    ABSTRACT ACTION AND ARRAY AT BOOL BY BYTE CASE CLASS CONFIGURATION CONSTANT DATE DINT DO
    DT DWORD ELSE ELSIF END_ACTION END_CASE END_CLASS END_CONFIGURATION END_FOR END_FUNCTION
    END_FUNCTION_BLOCK END_IF END_INTERFACE END_METHOD END_PROGRAM END_PROPERTY END_REPEAT
    END_RESOURCE END_STEP END_STRUCT END_TRANSITION END_TYPE END_VAR END_WHILE EXIT EXTENDS
    FALSE FINAL FOR FROM FUNCTION FUNCTION_BLOCK IF IMPLEMENTS INT INTERFACE INTERNAL LDATE
    LDT LINT LREAL LTIME LTOD LWORD METHOD MOD NOT OF ON OR OVERLAP POINTER PRIORITY PRIVATE
    PROGRAM PROPERTY PROTECTED PUBLIC READ_ONLY READ_WRITE REAL REF REFERENCE REF_TO REPEAT
    RESOURCE RETAIN RETURN SINT STEP STRING STRUCT SUPER TASK THEN THIS TIME TO TOD
    TRANSITION TRUE TYPE UDINT UINT ULINT UNION UNTIL USINT VAR VAR_ACCESS VAR_CONFIG
    VAR_EXTERNAL VAR_GLOBAL VAR_INPUT VAR_INST VAR_IN_OUT VAR_OUTPUT VAR_STAT VAR_TEMP WHILE
    WITH WORD WSTRING XOR
""".split())

# An identifier both C and IEC 61131-3 take: an ASCII letter, then letters or digits, single
# underscores between them (C reserves leading and double underscores, IEC forbids them).
_IDENTIFIER = re.compile(r"[A-Za-z](?:_?[A-Za-z0-9])*")

# A shaper whose amplitudes sum to one this closely is a rest-to-rest shaper written in
# doubles: its filter ends exactly at the reference (the sum's last bits are rounding).
UNIT_GAIN = 1e-12


def _identifier(text: str) -> str:
    """``text`` as an identifier C and IEC 61131-3 both take: accents dropped, every run of
    other characters one underscore, none at either end; "" if nothing is left."""
    ascii_text = unicodedata.normalize("NFKD", text).encode("ascii", "ignore").decode()
    return re.sub(r"[^A-Za-z0-9]+", "_", ascii_text).strip("_")


def default_name(source: str, method: str) -> str:
    """The name a filter gets when none is chosen: the shaper file's stem and the method (the
    method once if the stem already ends with it), as an identifier."""
    stem = _identifier(PurePath(source).stem) if source else ""
    kind = _identifier(method)
    name = stem if kind and stem.lower().endswith(kind.lower()) else \
        "_".join(part for part in (stem, kind) if part)
    name = name or "shaper"
    return name if name[0].isalpha() else f"shaper_{name}"


def check_name(name: str, form: str = "c") -> str:
    """``name`` if a filter may be named so (``--name``); BadInput saying what to type if not."""
    if not _IDENTIFIER.fullmatch(name):
        suggestion = _identifier(name)
        hint = f" (say {suggestion!r})" if suggestion and suggestion[0].isalpha() else ""
        raise BadInput(f"--name {name!r} is not an identifier: use ASCII letters, digits and "
                       f"single underscores between them, starting with a letter{hint}")
    if form == "st" and name.upper() in _ST_KEYWORDS:
        raise BadInput(f"--name {name!r} is an IEC 61131-3 keyword: choose another name for "
                       "the function block, e.g. FB_" + name)
    return name


def _number(value: float) -> str:
    """The shortest text that reads back as exactly this double."""
    return repr(float(value))


def _single(value: float) -> float:
    """``value`` rounded to the nearest single-precision float (IEC REAL, C float)."""
    return struct.unpack("f", struct.pack("f", value))[0]


def _st_number(value: float, real: str = "LREAL") -> str:
    """An IEC 61131-3 real literal (digits, a point, digits, maybe an exponent) that reads back
    as exactly this value in ``real``: the shortest such text."""
    if real == "REAL":
        single = _single(value)
        text = next(t for t in (f"{single:.{p}g}" for p in range(1, 10))
                    if _single(float(t)) == single)
    else:
        text = repr(float(value))
    mantissa, e, exponent = text.partition("e")
    if "." not in mantissa:
        mantissa += ".0"
    return mantissa + (f"E{int(exponent)}" if e else "")


def _shortfall(rounded: Rounded) -> float:
    """1 - G(0): what the filter's final level lacks of the reference's move; 0 (exactly) for a
    rest-to-rest shaper, whose filter then ends exactly at the reference."""
    missing = 1.0 - rounded.shaper.gain
    return 0.0 if abs(missing) <= UNIT_GAIN else missing


def _comment_text(text: str) -> str:
    """``text`` safe inside a C and a Structured Text comment: ASCII (accents dropped, other
    characters as escapes, for controllers' tools that read Latin-1), on one line, unable to
    open or close a comment (C warns at a nested opening, TwinCAT nests them)."""
    text = "".join(c for c in unicodedata.normalize("NFKD", text) if not unicodedata.combining(c))
    text = "".join(c if c.isprintable() else " " for c in text)
    text = text.encode("ascii", "backslashreplace").decode()
    while any(mark in text for mark in ("/*", "*/", "(*", "*)")):
        for mark in ("/*", "*/", "(*", "*)"):
            text = text.replace(mark, " ".join(mark))
    return text


def _source_lines(rounded: Rounded, source: str) -> list[str]:
    shaper = rounded.shaper
    # the file's name only: the folders are the building machine's business
    source = _comment_text(PurePath(source).name if source else "cosim")
    method = _comment_text(shaper.method)
    lines = [
        f"shaper '{method}' from {source}: {len(shaper.times)} impulses over "
        f"{shaper.final_time:g} s",
        f"controller cycle {rounded.cycle_time:g} s; {rounded.describe()}",
        "Eq. 16 cycle by cycle: y[k] = u0 + sum_i A_i (u[k - n_i] - u0), u0 the reference at rest,",
    ]
    if _shortfall(rounded) == 0.0:
        lines += ["computed as y[k] = u[k] - sum_i A_i (u[k] - u[k - n_i]), the same as the amplitudes",
                  "sum to one: once u holds, y equals it exactly"]
    else:
        lines += ["computed as y[k] = u[k] - (1 - G)(u[k] - u0) - sum_i A_i (u[k] - u[k - n_i]),",
                  f"G = sum_i A_i = {_number(shaper.gain)}: once u holds, y = u0 + G (u - u0)"]
    return lines


def _digest(rounded: Rounded) -> str:
    """Eight hex digits that tell two filters' tables apart."""
    tables = json.dumps([rounded.shaper.amplitudes, rounded.delays, rounded.cycle_time])
    return hashlib.sha256(tables.encode()).hexdigest()[:8]


def c_header(rounded: Rounded, source: str = "cosim", name: str | None = None) -> str:
    """A self-contained C99 header: the impulse table and a ring-buffer filter (static inline
    functions, so a file that includes it without calling them compiles without warnings) with
    ``<name>_reset(&f, u0)`` (at rest at u0, before the first cycle) and
    ``y = <name>_step(&f, u)`` (once per cycle). No allocation: the buffer is part of the
    filter's struct. Every identifier and the include guard start with ``name`` (default: the
    shaper file's stem and method); a unit that includes two different filters of one name
    fails to compile, saying so, instead of dropping the second."""
    name = check_name(name) if name is not None else default_name(source, rounded.shaper.method)
    big = name.upper()
    guard = f"{big}_SHAPER_H"
    n = len(rounded.delays)
    amplitudes = ", ".join(_number(a) for a in rounded.shaper.amplitudes)
    delays = ", ".join(f"{d}u" for d in rounded.delays)
    comment = "\n".join(f" * {line}" for line in _source_lines(rounded, source))
    digest = _digest(rounded)
    shortfall = _shortfall(rounded)
    if shortfall == 0.0:
        start = "double y = u;  /* the reference, less what is still pending: */"
        gain_line = ""
    else:
        start = f"double y = u - {big}_SHORTFALL * (u - f->rest);"
        gain_line = (f"#define {big}_SHORTFALL {_number(shortfall)}  "
                     "/* 1 - sum of the amplitudes */\n")
    return f"""/*
{comment}
 * Generated by cosim export.
 */
#ifndef {guard}
#define {guard}
#define {big}_DIGEST 0x{digest}UL /* tells this filter's tables from another's */

#define {big}_IMPULSES {n}
#define {big}_HISTORY {rounded.history}u
#define {big}_CYCLE_TIME {_number(rounded.cycle_time)}
{gain_line}
/* A_i of Eq. 16 and their delays n_i in controller cycles (T_i = n_i * cycle time) */
static const double {name}_amplitudes[{n}] = {{{amplitudes}}};
static const unsigned long {name}_delays[{n}] = {{{delays}}};

typedef struct {{
    double history[{big}_HISTORY]; /* past references, a ring buffer */
    unsigned long head; /* where the present reference is */
    double rest;        /* u0, the reference at rest */
}} {name}_filter;

/* Start at rest at the reference u0: as if u had been u0 forever. */
static inline void {name}_reset({name}_filter *f, double u0)
{{
    unsigned long k;
    for (k = 0; k < {big}_HISTORY; ++k)
        f->history[k] = u0;
    f->head = 0;
    f->rest = u0;
}}

/* One controller cycle: the unshaped reference u in, the shaped reference out. */
static inline double {name}_step({name}_filter *f, double u)
{{
    {start}
    int i;
    f->head = (f->head + 1u) % {big}_HISTORY;
    f->history[f->head] = u;
    for (i = 0; i < {big}_IMPULSES; ++i) {{
        unsigned long past = (f->head + {big}_HISTORY - {name}_delays[i]) % {big}_HISTORY;
        y -= {name}_amplitudes[i] * (u - f->history[past]);
    }}
    return y;
}}

#elif {big}_DIGEST != 0x{digest}UL
#error "two different shapers' filters are both named {name}: export one with another --name"
#endif /* {guard} */
"""


def structured_text(rounded: Rounded, source: str = "cosim", name: str | None = None,
                    real: str = "LREAL") -> str:
    """An IEC 61131-3 Structured Text function block doing what ``c_header``'s filter does,
    called once per PLC cycle: ``Setpoint`` in, ``Shaped`` out. On the first scan and on a
    rising edge of ``Reset`` it rests at ``ResetTo`` (the C filter's ``reset(&f, ResetTo)``
    followed by ``step(&f, ResetTo)``): ``Shaped`` and the whole history are ``ResetTo``, no
    step; from the next scan on it shapes ``Setpoint`` (``step(&f, Setpoint)``). The tables are
    constants. ``name`` is the block's name (default ``FB_Shaper_`` and the method); ``real``
    the type of its numbers, LREAL (as the C filter's doubles) or REAL (single precision, for
    PLCs without LREAL: the tables rounded to it, the final level still exact)."""
    if real not in REAL_TYPES:
        raise BadInput(f"--st-type must be one of {', '.join(REAL_TYPES)}, not {real!r}")
    if name is None:
        name = f"FB_Shaper_{_identifier(rounded.shaper.method) or 'shaper'}"
    else:
        check_name(name, "st")
    n = len(rounded.delays)
    size = rounded.history
    last = size - 1
    amplitudes = ", ".join(_st_number(a, real) for a in rounded.shaper.amplitudes)
    delays = ", ".join(str(d) for d in rounded.delays)
    lines = _source_lines(rounded, source)
    if real == "REAL":
        lines.append("in REAL (single precision): the amplitudes rounded to it, the final level "
                     "still exact")
    comment = "\n".join(f"    {line}" for line in lines)
    pad = " " * (len("LREAL") - len(real))
    shortfall = _shortfall(rounded)
    if shortfall == 0.0:
        constant = rest = keep = ""
        start = "Shaped := Input;  (* the setpoint, less what is still pending: *)"
    else:
        constant = (f"    Shortfall : {real} := {_st_number(shortfall, real)};  "
                    "(* 1 - sum of the amplitudes *)\n")
        rest = f"    Rest : {real} := 0.0;  (* the setpoint at rest *)\n"
        keep = "    Rest := ResetTo;\n"
        start = "Shaped := Input - Shortfall * (Input - Rest);"
    return f"""(*
{comment}
    Generated by cosim export.
*)
FUNCTION_BLOCK {name}
VAR_INPUT
    Setpoint : {real};{pad}       (* the unshaped setpoint this cycle *)
    ResetTo : {real} := 0.0;{pad} (* where the filter rests: on the first scan and at a reset *)
    Reset : BOOL := FALSE;  (* rising edge: Shaped and the whole history := ResetTo *)
END_VAR
VAR_OUTPUT
    Shaped : {real};{pad}         (* the shaped setpoint this cycle *)
END_VAR
VAR CONSTANT
    Amplitudes : ARRAY[0..{n - 1}] OF {real} := [{amplitudes}];
    Delays : ARRAY[0..{n - 1}] OF DINT := [{delays}];  (* cycles of {rounded.cycle_time:g} s *)
{constant}END_VAR
VAR
    History : ARRAY[0..{last}] OF {real};  (* past setpoints, a ring buffer *)
    Head : DINT := 0;
{rest}    Started : BOOL := FALSE;
    ResetBefore : BOOL := FALSE;
    Input : {real} := 0.0;
    Past : DINT := 0;
    i : DINT := 0;
END_VAR

IF NOT Started OR (Reset AND NOT ResetBefore) THEN
    FOR i := 0 TO {last} DO
        History[i] := ResetTo;
    END_FOR;
    Head := 0;
{keep}    Started := TRUE;
    Input := ResetTo;
ELSE
    Input := Setpoint;
END_IF;
ResetBefore := Reset;
Head := (Head + 1) MOD {size};
History[Head] := Input;
{start}
FOR i := 0 TO {n - 1} DO
    Past := (Head + {size} - Delays[i]) MOD {size};
    Shaped := Shaped - Amplitudes[i] * (Input - History[Past]);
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
           source: str = "cosim", name: str | None = None,
           real: str = "LREAL") -> tuple[str, Rounded | None]:
    """The text of ``shaper`` in format ``form`` (one of FORMATS), rounded to ``cycle_time``
    where one is given (C and Structured Text need one: they run once per cycle). ``source``
    is the shaper file (its name goes into the comments, its folders do not); ``name`` names
    the C filter's identifiers or the function block; ``real`` is the block's number type."""
    if form not in FORMATS:
        raise BadInput(f"--format must be one of {', '.join(FORMATS)}, not {form!r}")
    if cycle_time is None and form in ("c", "st"):
        raise BadInput(f"--format {form} needs --cycle-time TS: the filter runs once per "
                       "controller cycle of TS seconds")
    if name is not None and form not in ("c", "st"):
        raise BadInput(f"--name names a filter's identifiers: it goes with --format c or st, "
                       f"not {form}")
    if name is not None:
        check_name(name, form)
    if real != "LREAL" and form != "st":
        raise BadInput(f"--st-type is the Structured Text block's number type: it goes with "
                       f"--format st, not {form}")
    rounded = None if cycle_time is None else round_to_cycles(shaper, cycle_time)
    if form == "c":
        return c_header(rounded, source, name), rounded
    if form == "st":
        return structured_text(rounded, source, name, real), rounded
    if form == "csv":
        return table_csv(shaper, rounded), rounded
    return table_json(shaper, rounded), rounded
