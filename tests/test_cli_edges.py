"""Rough edges a new user meets on the command line: declared ranges as people write them, a
reader that goes away (``| head``), help in a user's words."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest
from conftest import CRANE, OSCILLATOR, ROOT, cosim

from cosim.cli.group import BROKEN_PIPE, main
from cosim.fmi.plant import Variable


@pytest.mark.parametrize("low, high, text", [
    (0.0, None, "k = 1 [N/m] >= 0"),
    (None, 5.0, "k = 1 [N/m] <= 5"),
    (0.5, 2.0, "k = 1 [N/m] in [0.5, 2]"),
    (None, None, "k = 1 [N/m]"),
])
def test_a_declared_range_reads_as_written(low, high, text):
    variable = Variable("k", 1, "Real", "parameter", "fixed", 1.0, low, high, "N/m")
    assert str(variable) == text


def test_info_shows_ranges_without_a_maximum_as_a_lower_bound():
    result = cosim("info", CRANE)
    assert result.returncode == 0, result.stderr
    assert "m = 8 [kg] >= 0" in result.stdout
    assert "inf" not in result.stdout


def test_a_closed_pipe_ends_the_command_quietly():
    """``cosim linearize FMU | head -0``: the reader is gone before the first line is written
    (linearizing takes a while), so the first write meets a closed pipe."""
    process = subprocess.Popen([sys.executable, "-m", "cosim.cli", "linearize", str(CRANE)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    process.stdout.close()
    stderr = process.stderr.read().decode()
    assert process.wait(timeout=120) == BROKEN_PIPE == 141
    assert stderr == ""  # no "internal error: BrokenPipeError", no "Exception ignored"


def _commands():
    return sorted(main.commands)


@pytest.mark.parametrize("command", [None, *_commands()])
def test_help_speaks_a_users_words(command):
    result = cosim(*([command] if command else []), "--help")
    assert result.returncode == 0, result.stderr
    text = result.stdout.lower()
    assert "contract" not in text and "../shared" not in text
    assert "usage: " in text


def test_the_readme_quotes_the_design_times_bench_measured():
    """The Quick start's times are bench/design.py's latest figures on two cores, rounded."""
    results = (ROOT / "bench" / "RESULTS.md").read_text(encoding="utf-8")
    latest = results[results.index("## Latest figures"):results.index("## Machine")]
    wall = {name: float(seconds) for name, seconds in
            re.findall(r"^\| (oscillator|crane) \(\d methods\) \| \*\*([\d.]+) s", latest, re.M)}
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    quick = readme[readme.index("## Quick start"):readme.index("## Commands")]
    assert f"crane: {wall['crane']:.0f} s\non two idle cores" in quick
    assert f"(the oscillator: {wall['oscillator']:.0f} s;" in quick
    assert "`bench/design.py`" in quick and "about a\nminute" not in quick


# -- every failure a user meets is one line: BadInput (2) or SimulationFailed (1) ----------------

@pytest.fixture(scope="session")
def lying_fmu(tmp_path_factory):
    """The oscillator behind a model description that declares an output (value reference 99)
    its binary does not have."""
    from faulty import faulty_fmu

    return faulty_fmu("FaultyVariable", tmp_path_factory.mktemp("lying"))


def test_a_variable_the_binary_rejects_fails_linearizing_naming_the_sample_and_the_log(
        lying_fmu):
    result = cosim("linearize", lying_fmu, "--set", "k=0.7")
    assert result.returncode == 1, result.stderr
    assert result.stderr.strip() == (
        "cosim: error: FaultyVariable.fmu failed while cosim linearized it (fmi2GetReal failed "
        "with status 3 (error).) with k = 0.7; the FMU said: [Error] fmi2GetReal: unknown value "
        "reference 99")


def test_an_unexpected_exception_is_one_line_that_is_no_internal_error(monkeypatch):
    """The last resort, for faults in cosim itself: said so in one line (exit 1), and what the
    system refused said in its own words."""
    import errno

    import cosim.cli.group as group
    from cosim.errors import BadInput, SimulationFailed

    def broken(fmu, interface=None):
        raise KeyError("x")

    monkeypatch.setattr(group, "_open", broken)
    result = cosim("info", "any.fmu")
    assert result.returncode == 1
    assert result.stderr == ("cosim: error: cosim stopped on an unexpected KeyError ('x'), a "
                             "fault in cosim rather than in its input; set COSIM_DEBUG=1 to see "
                             "where, and please report it\n")
    full = group.last_resort(OSError(errno.ENOSPC, "No space left on device", "out/r.json"))
    assert isinstance(full, SimulationFailed) and str(full).startswith(
        "cannot write out/r.json: the disk is full")
    gone = group.last_resort(FileNotFoundError(errno.ENOENT, "No such file or directory", "f"))
    assert isinstance(gone, SimulationFailed) and str(gone) == "f: No such file or directory"
    assert isinstance(group.last_resort(RecursionError()), BadInput)
    assert isinstance(group.last_resort(MemoryError()), SimulationFailed)


def test_no_test_expects_an_internal_error():
    """No message of cosim's speaks of an "internal" kind of error; a test may name the words
    only to assert that they are absent."""
    words = "internal" + " error"  # not spelt out here, so that this file passes its own test
    for path in (ROOT / "cosim").rglob("*.py"):
        assert words not in path.read_text(encoding="utf-8"), path
    for path in (ROOT / "tests").glob("*.py"):
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if words in line:
                assert "not in" in line or line.lstrip().startswith("#") or "# no" in line, \
                    f"{path.name}:{number}: {line.strip()}"


# -- rough edges ---------------------------------------------------------------------------------

def test_evaluate_rows_of_two_files_of_one_name_are_told_apart():
    from cosim.cli.design import distinct_labels

    assert distinct_labels(["out/oscillator/shaper-modal.toml", "out/crane/shaper-modal.toml",
                            "zv.toml", "zv.toml"]) == [
        "oscillator/shaper-modal.toml", "crane/shaper-modal.toml", "zv.toml", "zv.toml"]
    assert distinct_labels(["a/x/s.toml", "b/x/s.toml"]) == ["a/x/s.toml", "b/x/s.toml"]


def test_linearize_mentions_m_and_k_only_with_an_energy_output():
    bare = cosim("linearize", OSCILLATOR)
    assert bare.returncode == 0, bare.stderr
    assert "M and K" not in bare.stdout and "the frequency the mode rings at" in bare.stdout
    energy = cosim("linearize", OSCILLATOR, "--energy", "E")
    assert energy.returncode == 0, energy.stderr
    assert "cosim modes shows the frequencies of M and K alone" in energy.stdout
    assert "M and K over x1, x2, x3" in energy.stdout


def test_table_entries_leave_out_zero_impulses_and_neighbours_of_fewer_are_not_blended(tmp_path):
    """An entry whose optimizer left an impulse at zero amplitude is kept without it (as a
    designed shaper file is), read back so, and not blended with a neighbour of six."""
    from cosim.lookup.tables import LookupTable, TableEntry, lookup, read_table, write_table
    from cosim.shapers.filter import Shaper

    five = Shaper((0.2, 0.3, 0.0, 0.3, 0.2), (0.0, 1.0, 2.0, 3.0, 4.0), "modal")
    four = five.without_negligible()
    assert four.amplitudes == (0.2, 0.3, 0.3, 0.2) and four.times == (0.0, 1.0, 3.0, 4.0)
    full = Shaper((0.2, 0.3, 0.1, 0.2, 0.2), (0.0, 1.5, 3.0, 4.5, 6.0), "modal")
    table = LookupTable("spec.toml", "plant.fmu", ("modal",), (4.0, 6.0), (1.0,), 0.0, 5,
                        (0.0, 1.0), 0.0, (TableEntry(4.0, 1.0, "modal", four, 1e-3),
                                          TableEntry(6.0, 1.0, "modal", full, 1e-3)))
    path = tmp_path / "t.toml"
    write_table(table, path)
    back = read_table(path)
    assert back.entries[0].shaper == four and back.entries[1].shaper == full
    shaper, how = lookup(back, 5.0)
    assert shaper == four
    assert how.startswith("nearest") and "different numbers of impulses (4 and 5)" in how
