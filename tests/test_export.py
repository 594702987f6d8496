"""Shapers for machine controllers (cosim.shapers.export, ``cosim export``): rounding to cycles, the C
filter compiled with the system compiler against cosim's own staircase (cosim.shapers.filter, Eq. 16),
the Structured Text function block run line for line against the C, and the command's bad
input."""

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

DRIVER = r"""
#include <stdio.h>
#include "shaper.h"
static NAME_filter f;  /* static: the filter needs no allocation, not even on the stack */
int main(void)
{
    double u;
    int first = 1;
    while (scanf("%lf", &u) == 1) {
        if (first) { NAME_reset(&f, u); first = 0; }
        printf("%.17g\n", NAME_step(&f, u));
    }
    return 0;
}
"""


def compile_filter(folder: Path, rounded) -> Path:
    compiler = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if compiler is None:
        pytest.skip("no C compiler")
    header = c_header(rounded, "test")
    name = re.search(r"typedef struct \{.*?\} (\w+)_filter;", header, re.S).group(1)
    (folder / "shaper.h").write_text(header)
    (folder / "driver.c").write_text(DRIVER.replace("NAME", name))
    program = folder / "driver"
    flags = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]
    result = subprocess.run([compiler, *flags, "-o", str(program), str(folder / "driver.c")],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    # included by a file that calls nothing of it (a controller's other units): no warnings
    (folder / "other.c").write_text('#include "shaper.h"\nint other(void) { return 1; }\n')
    result = subprocess.run([compiler, *flags, "-c", "-o", str(folder / "other.o"),
                             str(folder / "other.c")], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    return program


def run_filter(program: Path, reference: np.ndarray) -> np.ndarray:
    result = subprocess.run([str(program)], input="\n".join(f"{u:.17g}" for u in reference),
                            capture_output=True, text=True, check=True)
    return np.array([float(line) for line in result.stdout.split()])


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


@pytest.mark.parametrize("shaper, ts", [(read_shaper(PAPER_MODAL), 0.01), (ODD, 0.004)])
def test_the_compiled_c_filter_gives_cosims_staircase(tmp_path, shaper, ts):
    rounded = round_to_cycles(shaper, ts)
    program = compile_filter(tmp_path, rounded)
    cycles = rounded.delays[-1] + 400
    # a unit step from rest at 0: the staircase of Eq. 16 itself
    step = np.ones(cycles)
    step[0] = 0.0
    expected = staircase(rounded.shaper, step, ts)
    got = run_filter(program, step)
    assert np.max(np.abs(got - expected)) <= AGREEMENT
    assert got[-1] == pytest.approx(rounded.shaper.gain, abs=1e-15)  # the move, whole: G(0)
    print(f"C filter vs staircase, unit step: {np.max(np.abs(got - expected)):.3g}")
    # an arbitrary reference from rest at 0.3: ramps, holds, steps down and noise
    rng = np.random.default_rng(11)
    t = np.arange(cycles) * ts
    arbitrary = 0.3 + 0.8 * np.clip(t / 2.0, 0, 1) - 0.5 * (t > 4.5) + 0.05 * np.sin(3 * t)
    arbitrary += rng.normal(0.0, 0.01, cycles) * (t > 1.0)
    expected = staircase(rounded.shaper, arbitrary, ts)
    got = run_filter(program, arbitrary)
    print(f"C filter vs staircase, arbitrary: {np.max(np.abs(got - expected)):.3g}")
    assert np.max(np.abs(got - expected)) <= AGREEMENT


def st_to_python(text: str) -> str:
    """The function block's body as Python, statement for statement (the subset cosim writes:
    assignments, IF, FOR, MOD, AND/OR/NOT), its declarations as variables with their
    initial values."""
    declarations = re.findall(r"^\s+(\w+) : ([^;]+?)(?: := ([^;]+))?;", text, re.M)
    lines = []
    for name, kind, value in declarations:
        array = re.match(r"ARRAY\[0\.\.(\d+)\] OF (\w+)", kind)
        if value:
            lines.append(f"{name} = {value.replace('TRUE', 'True').replace('FALSE', 'False')}")
        elif array:
            lines.append(f"{name} = [0.0] * {int(array.group(1)) + 1}")
        else:
            lines.append(f"{name} = 0")
    body = text[text.rindex("END_VAR") + len("END_VAR"):text.index("END_FUNCTION_BLOCK")]
    depth = 0
    for statement in body.strip().splitlines():
        s = statement.strip()
        if s in ("END_IF;", "END_FOR;"):
            depth -= 1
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


def run_structured_text(text: str, reference: np.ndarray) -> np.ndarray:
    """Call the function block once per cycle with ``Reference``, as a PLC would."""
    source = st_to_python(text)
    state: dict = {}
    lines = source.splitlines()
    split = next(i for i, line in enumerate(lines) if line.startswith("if "))
    exec("\n".join(lines[:split]), {}, state)  # the declarations, once
    body = compile("\n".join(lines[split:]), "function block", "exec")
    out = []
    for u in reference:
        state.update(Reference=float(u), Reset=False)
        exec(body, {"range": range}, state)
        out.append(state["Shaped"])
    return np.array(out)


def test_the_structured_text_block_computes_what_the_c_filter_does(tmp_path):
    ts = 0.004
    rounded = round_to_cycles(ODD, ts)
    text = structured_text(rounded, "test")
    header = c_header(rounded, "test")
    # structure: one function block, the C's tables, a history of the C's length
    assert text.count("FUNCTION_BLOCK ") == 1 and text.rstrip().endswith("END_FUNCTION_BLOCK")
    tables = {name: re.search(rf"{name} : ARRAY\[0\.\.(\d+)\] OF \w+ := \[(.*?)\];", text)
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
    # behaviour: run line for line, the same outputs as the compiled C to 1e-12
    program = compile_filter(tmp_path, rounded)
    rng = np.random.default_rng(3)
    reference = np.concatenate([[0.2], np.cumsum(rng.normal(0, 0.1, rounded.history + 300))])
    c_out = run_filter(program, reference)
    st_out = run_structured_text(text, reference)
    print(f"Structured Text vs C: {np.max(np.abs(st_out - c_out)):.3g}")
    assert np.max(np.abs(st_out - c_out)) <= AGREEMENT


def test_export_writes_each_format(tmp_path):
    header = tmp_path / "modal.h"
    result = cosim("export", PAPER_MODAL, "--format", "c", "--cycle-time", "0.01", "-o", header)
    assert result.returncode == 0, result.stderr
    assert "_step(" in header.read_text() and "no shift" in result.stderr
    st = cosim("export", PAPER_MODAL, "--format", "st", "--cycle-time", "0.002")
    assert st.returncode == 0 and "FUNCTION_BLOCK FB_Shaper_paper_modal" in st.stdout
    assert "Delays : ARRAY[0..5] OF DINT := [0, 1620, 2935, 4040, 4955, 6000]" in st.stdout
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
