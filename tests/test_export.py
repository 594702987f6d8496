"""Shapers for machine controllers (cosim.shapers.export, ``cosim export``): rounding to cycles, the C
filters compiled once with the system compiler (-Werror, all in one unit) against cosim's own
staircase (cosim.shapers.filter, Eq. 16) and to the bit at the final level, the Structured Text
function block parsed by blark and run line for line against the C (a step, the first scan, resets
to given positions, in LREAL and REAL), names that cannot collide, no folders in the files, and
the command's bad input."""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, SPECS, cosim

from cosim.shapers.export import MAX_HISTORY, c_header, round_to_cycles, structured_text
from cosim.shapers.filter import Shaper, read_shaper

PAPER_MODAL = SPECS / "paper" / "table1-modal.toml"
AGREEMENT = 1e-12  # what the brief asks; doubles summing six terms of O(1) err ~1e-16

# a designed-looking shaper whose times are not on any cycle
ODD = Shaper((0.21, 0.13, 0.3, 0.11, 0.06, 0.19), (0.0, 1.2345, 2.71828, 3.14159, 4.4444, 6.0),
             "modal")

CRANE_MODAL = Shaper(  # a crane design's modal shaper, as `cosim design` wrote it
    (0.10396859780843666, 0.25526209372528313, 0.1985005011006707, 0.17307905265588336,
     0.1974951319204468, 0.07169462278927946),
    (0.0, 0.8472190022269483, 1.7045440648114816, 4.282137829092628, 5.144728464440483, 6.0),
    "modal")
OSCILLATOR_MODAL = Shaper(  # and an oscillator design's
    (0.20295476962802916, 0.11293443336200029, 0.3021335040235953, 0.10854874803540042,
     0.0756516252789136, 0.19777691967206126),
    (0.0, 3.177763547056719, 5.760515402050756, 7.471395177818868, 9.285660180648446, 12.0),
    "modal")
SHORT = Shaper((0.3, 0.35, 0.25), (0.0, 0.5, 1.0), "short")  # sums to 0.9: ends at 90 %
PAPER_FILES = sorted((SPECS / "paper").glob("table*.toml"))
COMPILER = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]

# One C unit with every filter the tests run: stdin lines "s U" (a cycle: print step(U)) or
# "r U0" (reset(U0), then a cycle at rest: print step(U0)); argv[1] says which filter.
DRIVER_HEAD = "#include <stdio.h>\n#include <stdlib.h>\n"
DRIVER_MAIN = r"""
int main(int argc, char **argv)
{
    char op;
    double u, y = 0.0;
    int which = argc > 1 ? atoi(argv[1]) : 0;
    while (scanf(" %c %lf", &op, &u) == 2) {
        switch (which) {
CASES
        }
        printf("%.17g\n", y);
    }
    return 0;
}
"""
CASE = ("        case {i}: if (op == 'r') {name}_reset(&f{i}, u); y = {name}_step(&f{i}, u); "
        "break;\n")


def compile_unit(folder: Path, source: str, name: str, link: bool = True):
    if COMPILER is None:
        pytest.skip("no C compiler")
    (folder / f"{name}.c").write_text(source)
    out = folder / (name if link else f"{name}.o")
    return subprocess.run([COMPILER, *FLAGS, *([] if link else ["-c"]), "-o", str(out),
                           str(folder / f"{name}.c")], capture_output=True, text=True), out


@pytest.fixture(scope="session")
def filters(tmp_path_factory):
    """Every header the tests run, written by ``cosim export`` (defaults and --name), in one
    driver compiled once with -Werror: ``filters.run(key, ops)``, ``filters.rounded[key]``."""
    folder = tmp_path_factory.mktemp("c-filters")
    exports = {}  # key: (shaper file, cycle time, --name or None)
    for path in PAPER_FILES:
        exports[path.stem] = (path, 0.01, None)  # default names: table1_modal_paper_modal, ...
    for key, shaper, ts in (("odd", ODD, 0.004), ("short", SHORT, 0.01),
                            ("crane", CRANE_MODAL, 0.002), ("oscillator", OSCILLATOR_MODAL, 0.002)):
        # the crane's and the oscillator's files share a name, as two designs' folders do
        (folder / key).mkdir()
        shaper_file = folder / key / ("shaper-modal.toml" if key in ("crane", "oscillator")
                                      else f"{key}.toml")
        shaper.write(shaper_file)
        exports[key] = (shaper_file, ts, key)
    headers, names, rounded = {}, {}, {}
    for key, (shaper_file, ts, name) in exports.items():
        header = folder / f"{key}.h"
        result = cosim("export", shaper_file, "--format", "c", "--cycle-time", ts, "-o", header,
                       *(("--name", name) if name else ()))
        assert result.returncode == 0, result.stderr
        headers[key] = header.read_text()
        names[key] = re.search(r"\} (\w+)_filter;", headers[key]).group(1)
        rounded[key] = round_to_cycles(read_shaper(shaper_file), ts)
    keys = list(exports)
    source = DRIVER_HEAD + "".join(f'#include "{key}.h"\n' for key in keys)
    source += "".join(f"static {names[k]}_filter f{i};\n" for i, k in enumerate(keys))
    source += DRIVER_MAIN.replace("CASES", "".join(CASE.format(i=i, name=names[k])
                                                   for i, k in enumerate(keys)))
    result, program = compile_unit(folder, source, "driver")
    assert result.returncode == 0, result.stderr

    class Filters:
        def run(self, key, ops):
            """The filter's output for each ("s" | "r", value)."""
            text = "\n".join(f"{op} {u:.17g}" for op, u in ops)
            done = subprocess.run([str(program), str(keys.index(key))], input=text,
                                  capture_output=True, text=True, check=True)
            return np.array([float(line) for line in done.stdout.split()])

    found = Filters()
    found.folder, found.headers, found.names, found.rounded = folder, headers, names, rounded
    return found


def from_rest(reference, rest=None) -> list[tuple[str, float]]:
    """The C calls of a controller: reset at ``rest`` (default the first value), one step each."""
    first = reference[0] if rest is None else rest
    return [("r", first)] + [("s", u) for u in reference[1:]]


def staircase(shaper: Shaper, reference: np.ndarray, cycle_time: float) -> np.ndarray:
    """cosim's own shaped reference for any sampled reference: at rest at ``reference[0]``,
    each change of the reference shaped as a step (Shaper.reference) and superposed."""
    shaped = np.full(len(reference), reference[0])
    changes = np.diff(reference, prepend=reference[0])
    for k in np.flatnonzero(changes):
        # time since the change as whole cycles times the cycle, as the rounded times are
        since = np.arange(len(reference) - k) * cycle_time
        shaped[k:] += shaper.reference(since, 0.0, changes[k])
    return shaped


def test_rounding_keeps_the_sum_and_states_the_largest_shift():
    ts = 0.01
    rounded = round_to_cycles(ODD, ts)
    assert rounded.delays == (0, 123, 272, 314, 444, 600)
    shifts = [abs(n * ts - t) for n, t in zip(rounded.delays, ODD.times)]
    assert rounded.largest_shift == pytest.approx(max(shifts), abs=1e-15)
    assert rounded.largest_shift == pytest.approx(1.2345 - 1.23, abs=1e-12)
    assert rounded.largest_shift <= ts / 2
    assert rounded.shaper.gain == pytest.approx(ODD.gain, abs=1e-15)
    assert rounded.shaper.amplitudes == ODD.amplitudes and rounded.merged == 0
    assert "largest shift 0.0045 s (impulse 2 of 6)" in rounded.describe()
    # two impulses on one cycle become one, their amplitudes added: the sum is kept
    close = Shaper((0.5, 0.2, 0.3), (0.0, 0.004, 1.0))
    merged = round_to_cycles(close, 0.01)
    assert merged.shaper.amplitudes == pytest.approx((0.7, 0.3), abs=1e-15)
    assert merged.delays == (0, 100) and merged.merged == 1
    assert math.fsum(merged.shaper.amplitudes) == pytest.approx(1.0, abs=1e-15)
    # a shaper already on the cycle moves nowhere
    paper = round_to_cycles(read_shaper(PAPER_MODAL), 0.01)
    assert paper.largest_shift < 1e-12 and "no shift" in paper.describe()


@pytest.mark.parametrize("key", ["table1-modal", "odd", "short"])
def test_the_compiled_c_filter_gives_cosims_staircase(filters, key):
    rounded, ts = filters.rounded[key], filters.rounded[key].cycle_time
    cycles = rounded.delays[-1] + 400
    # a unit step from rest at 0: the staircase of Eq. 16 itself
    step = np.ones(cycles)
    step[0] = 0.0
    expected = staircase(rounded.shaper, step, ts)
    got = filters.run(key, from_rest(step))
    print(f"{key}: C filter vs staircase, unit step: {np.max(np.abs(got - expected)):.3g}")
    assert np.max(np.abs(got - expected)) <= AGREEMENT
    assert got[-1] == pytest.approx(rounded.shaper.gain, abs=1e-15)  # the move, whole: G(0)
    # an arbitrary reference from rest at 0.3: ramps, holds, steps down and noise
    rng = np.random.default_rng(11)
    t = np.arange(cycles) * ts
    arbitrary = 0.3 + 0.8 * np.clip(t / 2.0, 0, 1) - 0.5 * (t > 4.5) + 0.05 * np.sin(3 * t)
    arbitrary += rng.normal(0.0, 0.01, cycles) * (t > 1.0)
    expected = staircase(rounded.shaper, arbitrary, ts)
    got = filters.run(key, from_rest(arbitrary))
    print(f"{key}: C filter vs staircase, arbitrary: {np.max(np.abs(got - expected)):.3g}")
    assert np.max(np.abs(got - expected)) <= AGREEMENT


@pytest.mark.parametrize("key", [path.stem for path in PAPER_FILES] + ["odd", "crane"])
def test_the_final_level_is_the_reference_exactly(filters, key):
    """Once the last impulse is out, the output is the held reference itself, to the bit, for
    the paper's shapers, whose amplitudes sum to one in doubles only up to their last bit."""
    rounded = filters.rounded[key]
    assert abs(rounded.shaper.gain - 1.0) <= 3e-16  # one up to rounding
    after = rounded.delays[-1]
    for rest, target in ((0.0, 1.25), (0.0, -1.25), (0.3, 1.25), (2.0, -1.25), (-7.5, 1e3)):
        got = filters.run(key, from_rest([rest] + [target] * (after + 50)))
        assert got[0] == rest
        assert np.all(got[after + 1:] == target), (rest, target, got[after + 1:after + 4])


def test_a_shaper_that_does_not_sum_to_one_ends_at_its_gain(filters):
    rounded = filters.rounded["short"]
    assert "SHORT_SHORTFALL" in filters.headers["short"]
    got = filters.run("short", from_rest([0.4] + [1.4] * (rounded.delays[-1] + 10)))
    assert got[-1] == pytest.approx(0.4 + rounded.shaper.gain * 1.0, abs=1e-15)
    assert rounded.shaper.gain == pytest.approx(0.9, abs=1e-15)


def st_to_python(text: str) -> str:
    """The function block's body as Python, statement for statement (the subset cosim writes:
    assignments, IF/ELSE, FOR, MOD, AND/OR/NOT), its declarations as variables with their
    initial values; REAL as numpy's float32 (single precision, rounded after each operation as
    IEC REAL is), LREAL as Python's float (a double), DINT as int."""
    text = re.sub(r"\(\*.*?\*\)", "", text, flags=re.S)  # comments
    declarations = re.findall(r"^\s+(\w+) : ([^;]+?)(?: := ([^;]+))?;", text, re.M)
    lines = []
    for name, kind, value in declarations:
        array = re.match(r"ARRAY\[0\.\.(\d+)\] OF (\w+)", kind)
        base = array.group(2) if array else kind
        cast = {"REAL": "float32", "LREAL": "float", "DINT": "int", "BOOL": "bool"}[base]
        value = value.replace("TRUE", "True").replace("FALSE", "False")
        if array:
            size = int(array.group(1)) + 1
            lines.append(f"{name} = [{cast}(v) for v in {value}]" if value else
                         f"{name} = [{cast}(0)] * {size}")
        else:
            lines.append(f"{name} = {cast}({value or 0})")
    body = text[text.rindex("END_VAR") + len("END_VAR"):text.index("END_FUNCTION_BLOCK")]
    depth = 0
    for statement in body.strip().splitlines():
        s = statement.strip()
        if s in ("END_IF;", "END_FOR;"):
            depth -= 1
            continue
        if s == "ELSE":
            lines.append("    " * (depth - 1) + "else:")
            continue
        s = s.replace(":=", "=").replace(" MOD ", " % ").replace("NOT ", "not ")
        s = s.replace(" OR ", " or ").replace(" AND ", " and ").replace("TRUE", "True")
        s = s.replace("FALSE", "False")
        loop = re.match(r"FOR (\w+) = (.+) TO (.+) DO$", s)
        if loop:
            lines.append("    " * depth + f"for {loop[1]} in range({loop[2]}, ({loop[3]}) + 1):")
            depth += 1
        elif s.startswith("IF ") and s.endswith(" THEN"):
            lines.append("    " * depth + f"if {s[3:-5]}:")
            depth += 1
        else:
            lines.append("    " * depth + s.rstrip(";"))
    assert depth == 0
    return "\n".join(lines)


def run_structured_text(text: str, scans) -> np.ndarray:
    """Call the function block once per scan, as a PLC would, with the inputs of each scan
    (a dict of Setpoint, ResetTo, Reset; an input not given keeps its last value, as an
    unwired one keeps its initial value); Shaped of each scan."""
    source = st_to_python(text)
    state: dict = {}
    lines = source.splitlines()
    split = next(i for i, line in enumerate(lines) if line.startswith("if "))
    names = {"float32": np.float32, "float": float, "int": int, "bool": bool}
    exec("\n".join(lines[:split]), dict(names), state)  # the declarations, once
    body = compile("\n".join(lines[split:]), "function block", "exec")
    out = []
    for inputs in scans:
        state.update({name: type(state[name])(v) for name, v in inputs.items()})
        exec(body, {"range": range}, state)
        out.append(state["Shaped"])
    return np.array(out, dtype=float)


def test_the_structured_text_block_has_the_c_filters_tables(filters):
    rounded = filters.rounded["odd"]
    text = structured_text(rounded, "odd.toml")
    header = filters.headers["odd"]
    # structure: one function block, the C's tables as constants, a history of the C's length
    assert text.count("FUNCTION_BLOCK ") == 1 and text.rstrip().endswith("END_FUNCTION_BLOCK")
    constants = re.search(r"VAR CONSTANT\n(.*?)END_VAR", text, re.S).group(1)
    tables = {name: re.search(rf"{name} : ARRAY\[0\.\.(\d+)\] OF \w+ := \[(.*?)\];", constants)
              for name in ("Amplitudes", "Delays")}
    c_amplitudes = re.search(r"_amplitudes\[\d+\] = \{(.*?)\};", header).group(1)
    c_delays = re.search(r"_delays\[\d+\] = \{(.*?)\};", header).group(1).replace("u", "")
    assert [float(v) for v in tables["Amplitudes"].group(2).split(",")] == \
        [float(v) for v in c_amplitudes.split(",")]
    assert [int(v) for v in tables["Delays"].group(2).split(",")] == \
        [int(v) for v in c_delays.split(",")]
    history = int(re.search(r"_HISTORY (\d+)u", header).group(1))
    assert f"History : ARRAY[0..{history - 1}] OF LREAL" in text
    assert text.count(f"MOD {history}") == 2
    inputs = re.search(r"VAR_INPUT\n(.*?)END_VAR", text, re.S).group(1)
    assert re.findall(r"^\s+(\w+) : (\w+)", inputs, re.M) == \
        [("Setpoint", "LREAL"), ("ResetTo", "LREAL"), ("Reset", "BOOL")]
    assert re.findall(r"^\s+(\w+) : (\w+)", re.search(r"VAR_OUTPUT\n(.*?)END_VAR", text,
                                                      re.S).group(1), re.M) == [("Shaped", "LREAL")]


@pytest.mark.parametrize("key", ["odd", "short", "table1-energy"])
def test_the_structured_text_block_computes_what_the_c_filter_does(filters, key):
    """The block, run scan by scan, against the compiled C: a unit step from the first scan, a
    first scan at rest at ResetTo while the setpoint is elsewhere, and a reset mid-move to a
    position of its own. Each ST scan is C's step(Setpoint), a rest is reset(ResetTo) and
    step(ResetTo)."""
    rounded = filters.rounded[key]
    text = structured_text(rounded, f"{key}.toml")
    n = rounded.history + 200
    worst = 0.0
    # a unit step; ResetTo not wired (0.0): the first scan rests at 0, then the move to 1
    st = run_structured_text(text, [{"Setpoint": 0.0 if k == 0 else 1.0} for k in range(n)])
    c = filters.run(key, [("r", 0.0)] + [("s", 1.0)] * (n - 1))
    worst = max(worst, np.max(np.abs(st - c)))
    assert st[0] == 0.0 and st[-1] == pytest.approx(rounded.shaper.gain, abs=1e-15)
    # the first scan: the setpoint is 1.0 already, the machine at 0.4 (ResetTo): Shaped starts
    # at 0.4, no step, and moves to 1.0 shaped
    st = run_structured_text(text, [{"Setpoint": 1.0, "ResetTo": 0.4}] * n)
    c = filters.run(key, [("r", 0.4)] + [("s", 1.0)] * (n - 1))
    worst = max(worst, np.max(np.abs(st - c)))
    assert st[0] == 0.4
    move = staircase(rounded.shaper, np.r_[0.4, np.ones(n - 1)], rounded.cycle_time)
    assert np.max(np.abs(st - move)) <= AGREEMENT
    # a reset mid-move to -0.7, Reset held TRUE for 30 scans (one rest, at the rising edge),
    # then a second reset to 2.5; the setpoint a random walk throughout
    rng = np.random.default_rng(5)
    setpoint = np.cumsum(rng.normal(0.0, 0.1, 3 * n))
    edges = {n // 2: -0.7, 2 * n: 2.5}
    reset = np.zeros(3 * n, bool)
    for k in edges:
        reset[k:k + 30] = True
    scans, ops, rest_to = [], [], 0.0
    for k in range(3 * n):
        rest_to = edges.get(k, rest_to)
        scans.append({"Setpoint": setpoint[k], "ResetTo": rest_to, "Reset": reset[k]})
        ops.append(("r", rest_to) if k == 0 or k in edges else ("s", setpoint[k]))
    st = run_structured_text(text, scans)
    c = filters.run(key, ops)
    worst = max(worst, np.max(np.abs(st - c)))
    for (k, at), end in zip(edges.items(), [*list(edges)[1:], 3 * n]):
        assert st[k] == at  # no step: the output is the position reset to
        # from there on cosim's staircases of the setpoint's changes, from rest at ResetTo
        after = staircase(rounded.shaper, np.r_[at, setpoint[k + 1:end]], rounded.cycle_time)
        assert np.max(np.abs(st[k:end] - after)) <= AGREEMENT * max(1.0, np.max(np.abs(after)))
    print(f"{key}: Structured Text vs C, largest difference {worst:.3g}")
    assert worst <= 1e-15


@pytest.mark.parametrize("key", ["table1-energy", "short"])
def test_a_real_block_computes_in_single_precision(filters, key):
    """--st-type REAL: the C filter's numbers to single precision (about 1e-7 of the move), the
    rest at ResetTo and the final level still exact (of numbers a REAL holds)."""
    rounded = filters.rounded[key]
    text = structured_text(rounded, f"{key}.toml", real="REAL")
    assert "LREAL" not in text
    assert f"Amplitudes : ARRAY[0..{len(rounded.delays) - 1}] OF REAL := [" in text
    n = rounded.history + 100
    st = run_structured_text(text, [{"Setpoint": -1.25, "ResetTo": 0.5}] * n)
    c = filters.run(key, [("r", 0.5)] + [("s", -1.25)] * (n - 1))
    print(f"{key}: REAL block vs C, largest difference {np.max(np.abs(st - c)):.3g}")
    single = float(np.finfo(np.float32).eps)  # 1.2e-7: a REAL's relative rounding
    assert np.max(np.abs(st - c)) <= 8 * single * 1.75  # a few roundings of the 1.75 move
    assert st[0] == 0.5
    if key != "short":
        assert np.all(st[rounded.delays[-1] + 1:] == -1.25)
    else:
        assert st[-1] == pytest.approx(c[-1], abs=4 * single)


def test_two_headers_in_one_unit_keep_their_own_filters(filters):
    """The crane's and the oscillator's modal shapers (files of one name, one method), exported
    with --name crane and --name oscillator, in one unit compiled with -Werror (the session's
    driver): each filter gives its own staircase."""
    assert filters.names["crane"] == "crane" and filters.names["oscillator"] == "oscillator"
    for key in ("crane", "oscillator"):
        header = filters.headers[key]
        assert f"#ifndef {key.upper()}_SHAPER_H" in header
        declared = set(re.findall(r"\b(\w+_(?:filter|reset|step|amplitudes|delays))\b", header))
        assert declared == {f"{key}_{what}" for what in
                            ("filter", "reset", "step", "amplitudes", "delays")}
        assert set(re.findall(r"#define (\w+)", header)) == {
            f"{key.upper()}_{what}" for what in
            ("SHAPER_H", "DIGEST", "IMPULSES", "HISTORY", "CYCLE_TIME")}
        rounded = filters.rounded[key]
        step = np.r_[0.0, np.full(rounded.delays[-1] + 100, 1.25)]
        got = filters.run(key, from_rest(step))
        expected = staircase(rounded.shaper, step, rounded.cycle_time)
        assert np.max(np.abs(got - expected)) <= AGREEMENT
        assert got[-1] == 1.25
    crane, oscillator = (filters.rounded[k].delays for k in ("crane", "oscillator"))
    assert crane[-1] == 3000 and oscillator[-1] == 6000  # 6 s and 12 s of 2 ms cycles


def test_one_name_for_two_filters_fails_to_compile_and_says_why(filters, tmp_path):
    folder = filters.folder
    # the same header twice (two includes of one file): the guard, no error
    source = '#include "crane.h"\n#include "crane.h"\nint main(void) { return 0; }\n'
    (tmp_path / "crane.h").write_text(filters.headers["crane"])
    result, _ = compile_unit(tmp_path, source, "twice")
    assert result.returncode == 0, result.stderr
    # both designs' shaper-modal.toml by their default name: one name, two filters
    defaults = []
    for key in ("crane", "oscillator"):
        result = cosim("export", folder / key / "shaper-modal.toml", "--format", "c",
                       "--cycle-time", "0.002", "-o", tmp_path / f"{key}-default.h")
        assert result.returncode == 0, result.stderr
        defaults.append((tmp_path / f"{key}-default.h").read_text())
    assert all("} shaper_modal_filter;" in text for text in defaults)
    source = '#include "crane-default.h"\n#include "oscillator-default.h"\nint f(void);\n'
    result, _ = compile_unit(tmp_path, source, "clash", link=False)
    assert result.returncode != 0
    assert "two different shapers' filters are both named shaper_modal: export one with " \
           "another --name" in result.stderr


def test_comments_and_numbers_are_safe_for_a_controllers_tools(tmp_path):
    """A method or file name that would open or close a comment, or is not ASCII, cannot break
    the file (C with -Werror warns at a nested /*; TwinCAT nests comments); a tiny amplitude is
    a real literal with a point."""
    hostile = Shaper((1e-9, 0.5 - 1e-9, 0.5), (0.0, 0.5, 1.0), "a*/b/*c(*d*)中 ü")
    rounded = round_to_cycles(hostile, 0.01)
    header = c_header(rounded, "/home/someone/(*x*)/y*/z.toml", "hostile")
    block = structured_text(rounded, "/home/someone/w/y*/z.toml")
    for text in (header, block):
        assert text.isascii() and "/home" not in text and "someone" not in text
        assert "shaper 'a* /b/ *c( *d* )\\u4e2d u' from z.toml" in text
    assert "[1.0E-9, 0.499999999, 0.5]" in block
    (tmp_path / "hostile.h").write_text(header)
    result, _ = compile_unit(tmp_path, '#include "hostile.h"\nint f(void);\n', "hostile",
                             link=False)
    assert result.returncode == 0, result.stderr
    assert len(re.findall(r"\(\*", block)) == len(re.findall(r"\*\)", block))


def test_names_are_identifiers_c_and_iec_take():
    from cosim.shapers.export import default_name

    weird = Shaper((0.5, 0.5), (0.0, 1.0), "modal-v2 ü")
    rounded = round_to_cycles(weird, 0.01)
    assert "FUNCTION_BLOCK FB_Shaper_modal_v2_u\n" in structured_text(rounded, "x.toml")
    assert "} Uber_2_A_modal_v2_u_filter;" in c_header(rounded, "Über_2 Ä--.toml")
    assert default_name("/x/crane/shaper-modal.toml", "modal") == "shaper_modal"
    assert default_name("table1-modal.toml", "paper-modal") == "table1_modal_paper_modal"
    assert default_name("2024.toml", "zv") == "shaper_2024_zv"
    assert default_name("__.toml", "∞") == "shaper"
    assert "} mine_filter;" in c_header(rounded, "x.toml", "mine")
    assert "FUNCTION_BLOCK FB_Mine\n" in structured_text(rounded, "x.toml", "FB_Mine")
    identifier = re.compile(r"[A-Za-z](?:_?[A-Za-z0-9])*")
    for method in ("modal-v2 ü", "_x_", "9 lives", "a__b", "ÄÖÜ"):
        block = structured_text(round_to_cycles(Shaper((1.0,), (0.0,), method), 0.01))
        assert identifier.fullmatch(re.search(r"FUNCTION_BLOCK (\S+)", block).group(1)), method


def test_blark_parses_the_structured_text():
    """blark (a TwinCAT grammar) parses the blocks cosim writes: one of unit gain and one in
    REAL that keeps a shortfall, of an odd method name; the grammar is strict enough to refuse the
    keyword REFERENCE as an input's name."""
    from blark.parse import parse_source_code

    plain = structured_text(round_to_cycles(ODD, 0.004), "odd.toml")
    odd_name = structured_text(round_to_cycles(Shaper(SHORT.amplitudes, SHORT.times,
                                                      "modal-v2 ü (*x*) */"), 0.01),
                               "(*short*).toml", real="REAL")
    result = parse_source_code(plain + "\n" + odd_name, fn="shapers.st")
    assert result.exception is None, result.exception
    blocks = [child for child in result.tree.iter_subtrees_topdown()
              if child.data == "function_block_type_declaration"]
    assert len(blocks) == 2
    keyword = parse_source_code(plain.replace("Setpoint", "Reference"), fn="reference.st")
    assert keyword.exception is not None


def test_exported_files_name_the_shaper_file_not_its_folders(tmp_path):
    folder = tmp_path / "designs" / "crane"
    folder.mkdir(parents=True)
    shaper_file = folder / "shaper-modal.toml"
    CRANE_MODAL.write(shaper_file)
    for form, suffix in (("c", "h"), ("st", "st"), ("csv", "csv"), ("json", "json")):
        out = tmp_path / f"out.{suffix}"
        result = cosim("export", shaper_file, "--format", form, "--cycle-time", "0.002",
                       "-o", out)
        assert result.returncode == 0, result.stderr
        text = out.read_text()
        assert str(tmp_path) not in text and "designs" not in text, form
        assert not re.search(r"/[\w.-]+/", text), form  # no path of folders at all
        if form in ("c", "st"):
            assert "from shaper-modal.toml:" in text


def test_export_writes_each_format(tmp_path):
    header = tmp_path / "modal.h"
    result = cosim("export", PAPER_MODAL, "--format", "c", "--cycle-time", "0.01", "-o", header)
    assert result.returncode == 0, result.stderr
    assert "table1_modal_paper_modal_step(" in header.read_text()
    assert "no shift" in result.stderr
    st = cosim("export", PAPER_MODAL, "--format", "st", "--cycle-time", "0.002")
    assert st.returncode == 0 and "FUNCTION_BLOCK FB_Shaper_paper_modal" in st.stdout
    assert "Delays : ARRAY[0..5] OF DINT := [0, 1620, 2935, 4040, 4955, 6000]" in st.stdout
    named = cosim("export", PAPER_MODAL, "--format", "st", "--cycle-time", "0.002",
                  "--name", "FB_Table1")
    assert named.returncode == 0 and "FUNCTION_BLOCK FB_Table1\n" in named.stdout
    rows = cosim("export", PAPER_MODAL, "--format", "csv").stdout.splitlines()
    assert rows[0] == "impulse,amplitude,time_s" and rows[3] == "3,0.33,5.87"
    shaper_file = tmp_path / "odd.toml"
    ODD.write(shaper_file)
    document = json.loads(cosim("export", shaper_file, "--format", "json", "--cycle-time",
                                "0.01").stdout)
    assert document["cycles"] == [0, 123, 272, 314, 444, 600]
    assert document["largest_shift"] == pytest.approx(0.0045, abs=1e-12)
    assert document["sum"] == pytest.approx(1.0, abs=1e-15)
    assert document["original_times"] == list(ODD.times)


@pytest.mark.parametrize("args, message", [
    (("--format", "c"), "--format c needs --cycle-time TS"),
    (("--format", "st", "--cycle-time", "abc"), "--cycle-time: 'abc' is not a number"),
    (("--format", "c", "--cycle-time", "-0.01"), "--cycle-time must be a positive number"),
    (("--format", "c", "--cycle-time", "0"), "--cycle-time must be a positive number"),
    (("--format", "c", "--cycle-time", "1e-6"), f"more than the {MAX_HISTORY - 1} a filter keeps"),
    (("--format", "c", "--cycle-time", "0.01", "-o", "{tmp}/x.txt"), "expected a file ending in .h"),
    (("--format", "json", "-o", "{tmp}/nowhere/x.json"), "does not exist"),
    (("--format", "pdf"), "Invalid value for '--format'"),
    (("--format", "c", "--cycle-time", "0.01", "--name", "modal-v2 ü"),
     "--name 'modal-v2 ü' is not an identifier: use ASCII letters, digits and single "
     "underscores between them, starting with a letter (say 'modal_v2_u')"),
    (("--format", "c", "--cycle-time", "0.01", "--name", "a__b"), "is not an identifier"),
    (("--format", "c", "--cycle-time", "0.01", "--name", "_crane"), "is not an identifier"),
    (("--format", "st", "--cycle-time", "0.01", "--name", "9lives"), "is not an identifier"),
    (("--format", "st", "--cycle-time", "0.01", "--name", "Reference"),
     "--name 'Reference' is an IEC 61131-3 keyword"),
    (("--format", "c", "--cycle-time", "0.01", "--st-type", "REAL"),
     "--st-type is the Structured Text block's number type: it goes with --format st, not c"),
    (("--format", "st", "--cycle-time", "0.01", "--st-type", "SINGLE"),
     "Invalid value for '--st-type'"),
    (("--format", "csv", "--name", "crane"), "--name names a filter's identifiers: it goes "
     "with --format c or st, not csv"),
])
def test_bad_export_input_is_one_line_and_status_2(tmp_path, args, message):
    result = cosim("export", PAPER_MODAL, *(a.format(tmp=tmp_path) for a in args))
    assert result.returncode == 2, result.stderr
    assert message in result.stderr and "Traceback" not in result.stderr
    assert not list(tmp_path.iterdir())
    missing = cosim("export", tmp_path / "none.toml", "--format", "csv")
    assert missing.returncode == 2 and "shaper file not found" in missing.stderr


def test_evaluate_at_a_cycle_time_is_the_rounded_shaper(tmp_path):
    """``evaluate --cycle-time`` gives exactly the numbers of the exported, rounded shaper."""
    spec = ROOT / "specs" / "oscillator.toml"
    shaper_file = tmp_path / "odd.toml"
    Shaper(ODD.amplitudes, tuple(2 * t for t in ODD.times), "odd").write(shaper_file)
    exported = json.loads(cosim("export", shaper_file, "--format", "json", "--cycle-time",
                                "0.05").stdout)
    rounded_file = tmp_path / "rounded.toml"
    Shaper(exported["amplitudes"], exported["times"], "odd").write(rounded_file)
    at_cycle = cosim("evaluate", spec, shaper_file, "--cycle-time", "0.05", "--samples", "3",
                     "--json", "--workers", "1")
    assert at_cycle.returncode == 0, at_cycle.stderr
    plain = cosim("evaluate", spec, rounded_file, "--samples", "3", "--json", "--workers", "1")
    [a], [b] = json.loads(at_cycle.stdout)["shapers"], json.loads(plain.stdout)["shapers"]
    assert [s["performance"] for s in a["samples"]] == [s["performance"] for s in b["samples"]]
    assert a["largest_shift"] == pytest.approx(exported["largest_shift"], abs=1e-15)
    assert a["times"] == exported["times"]
    printed = cosim("evaluate", spec, shaper_file, "--cycle-time", "0", "--samples", "3")
    assert printed.returncode == 2 and "--cycle-time must be a positive" in printed.stderr


@pytest.mark.parametrize("value, message", [
    ("-0.01", "must be a positive number of seconds"),
    ("20.0", "no longer than the final time 12 s"),
    ("1e-6", "more than the 999999 an exported filter keeps"),
    ('"fast"', "must be a number"),
])
def test_a_bad_cycle_time_in_the_spec_names_the_key(tmp_path, value, message):
    from cosim.errors import BadInput
    from cosim.spec.reader import load_spec

    text = (ROOT / "specs" / "oscillator.toml").read_text()
    text = text.replace("final_time = 12.0", f"final_time = 12.0\ncycle_time = {value}")
    text = text.replace('fmu = "../fmus/', f'fmu = "{ROOT.as_posix()}/fmus/')
    text = text.replace('baselines = ["paper/', f'baselines = ["{ROOT.as_posix()}/specs/paper/')
    text = text.replace('"paper/table1', f'"{ROOT.as_posix()}/specs/paper/table1')
    path = tmp_path / "spec.toml"
    path.write_text(text)
    with pytest.raises(BadInput, match="manoeuvre.cycle_time") as error:
        load_spec(path)
    assert message in str(error.value)
