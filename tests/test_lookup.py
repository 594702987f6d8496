"""Lookup tables over manoeuvres (paper Sect. 2): a small real table on the oscillator, its file,
``lookup`` on and between grid points, and the ``table`` and ``lookup`` commands."""

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim.cli.table import parse_range
from cosim.common.progress import Quiet
from cosim.errors import BadInput
from cosim.lookup.tables import (
    AMPLITUDE_TOLERANCE,
    LookupTable,
    TableEntry,
    design_table,
    lookup,
    read_table,
    write_table,
)
from cosim.shapers.filter import Shaper, read_shaper
from cosim.spec.reader import load_spec

ROOT = Path(__file__).resolve().parents[1]
# the module's table (the `built` fixture) is built once: its tests on one xdist worker
pytestmark = pytest.mark.xdist_group("lookup-table")

# The commands as the user runs them; added to the group here until cosim.cli registers them.
SHIM = ("import sys; from cosim.cli import main; "
        "from cosim.cli.table import table_command, lookup_command; "
        "[main.add_command(c) for c in (table_command, lookup_command) "
        "if c.name not in main.commands]; main()")


def cosim(*args, cwd=None):
    return subprocess.run([sys.executable, "-c", SHIM, *map(str, args)], capture_output=True,
                          text=True, cwd=cwd, timeout=120, check=False)


def invoke(*args):
    """A command in this process (click's CliRunner) on a small group with cosim's error
    handling (cosim.cli.group.Group: one line on stderr, the documented exit status)."""
    from click.testing import CliRunner

    from cosim.cli.group import Group
    from cosim.cli.table import lookup_command, table_command

    return CliRunner().invoke(Group("cosim", commands=[table_command, lookup_command]),
                              [str(a) for a in args])


def assert_one_line_error(result, pattern):
    status = getattr(result, "returncode", getattr(result, "exit_code", None))
    assert status == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr
    assert pattern in lines[0], lines[0]


def small_spec(folder: Path) -> Path:
    text = (ROOT / "specs" / "oscillator.toml").read_text()
    text = text.replace('"../fmus/', f'"{ROOT}/fmus/')
    text = text.replace("samples = 9", "samples = 4").replace("starts = 6", "starts = 2")
    text = text.replace("max_iterations = 200", "max_iterations = 20")
    text = text.replace('methods = ["energy", "modal", "observability", "direct"]',
                        'methods = ["modal"]')
    text = "\n".join(line for line in text.splitlines() if not line.startswith("baselines"))
    path = folder / "small.toml"
    path.write_text(text + "\n")
    return path


class Recorded(Quiet):
    """Phases that record each phase's total and how far each step took it."""

    def __init__(self):
        super().__init__()
        self.phases = []  # [name, total, done, steps past the total]

    def phase(self, name, total, unit="step"):
        self.phases.append([name, total, 0, 0])

    def step(self, note=None, count=1):
        record = self.phases[-1]
        record[2] += count
        record[3] += record[2] > record[1]

    def finish(self, note=None):
        self.phases[-1][2] = max(self.phases[-1][2], self.phases[-1][1])


PROGRESS = Recorded()  # the table's in ``built``


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """The table over T = 10, 11, 12 s and d = 0.5, 1, and the unshaped step's worst modal cost
    at T = 12 s, d = 1 on the same design samples."""
    from cosim.robust.sampling import design_samples
    from cosim.study.session import Session

    folder = tmp_path_factory.mktemp("lookup")
    spec = load_spec(small_spec(folder))
    table = design_table(spec, parse_range("10:12:3", "T"), parse_range("0.5:1:2", "d"),
                         workers=2, progress=PROGRESS)
    with Session(spec, workers=1) as session:
        samples = session.sample_set("design", design_samples(spec))
        step = session.evaluate([("step", "baseline", Shaper.step())], samples, ("modal",))
    step_worst = float(np.max(samples.samples.weights * step["step"].costs["modal"]))
    path = folder / "table.toml"
    write_table(table, path)
    return spec, table, step_worst, path


def test_every_entry_ends_at_its_final_time_with_unit_gain(built):
    _, table, _, _ = built
    assert table.final_times == (10.0, 11.0, 12.0) and table.distances == (0.5, 1.0)
    assert table.methods == ("modal",) and len(table.entries) == 6
    for e in table.entries:
        assert len(e.shaper.times) == 6
        assert e.shaper.times[0] == 0.0 and e.shaper.final_time == e.final_time
        assert e.shaper.gain == pytest.approx(1.0, abs=1e-12)
        assert 0 < e.worst_cost < np.inf


def test_the_design_beats_the_unshaped_step(built):
    _, table, step_worst, _ = built
    # 20 SLSQP iterations from 2 starts already leave over 100 times less than the step
    assert table.entry(12.0, 1.0, "modal").worst_cost < step_worst / 100


def test_the_cost_scales_with_the_square_of_the_move(built):
    """The oscillator is linear: the final state's distance from its target scales with d, so
    the modal cost of Eq. 28 scales with d**2, and the design problem, whose objective is the
    worst cost over the step's (scale d**2 too), is the same for every d. The two designs then
    follow the same iterates up to the integrator's rounding (relative 1e-8); seen: shapers
    within 1e-7, cost ratios 0.25 within 1e-9 relative. Each entry's worst residual after T
    scales with d, as y - y_f does."""
    _, table, _, _ = built
    for T in table.final_times:
        half, whole = table.entry(T, 0.5, "modal"), table.entry(T, 1.0, "modal")
        np.testing.assert_allclose(half.shaper.amplitudes, whole.shaper.amplitudes, atol=1e-5)
        np.testing.assert_allclose(half.shaper.times, whole.shaper.times, atol=1e-5 * T)
        assert half.worst_cost / whole.worst_cost == pytest.approx(0.25, rel=1e-5)
        # the worst residual after T (peak |y - y_f|, validation samples) scales with d itself
        assert half.residual / whole.residual == pytest.approx(0.5, rel=1e-4)


def test_the_table_file_round_trips(built, tmp_path):
    _, table, _, path = built
    assert read_table(path) == table
    again = tmp_path / "again.toml"
    write_table(read_table(path), again)
    assert again.read_text() == path.read_text()
    text = path.read_text()
    assert text.startswith("[table]\n") and text.count("[[entry]]") == 6


def test_lookup_at_a_grid_point_is_the_entry(built):
    _, table, _, _ = built
    for e in table.entries:
        shaper, how = lookup(table, e.final_time, e.distance)
        assert shaper == e.shaper and how.startswith("exact")


def test_lookup_between_grid_points(built):
    _, table, _, _ = built
    shaper, how = lookup(table, 11.5, 0.75, "modal")
    corners = [table.entry(T, d, "modal") for T in (11.0, 12.0) for d in (0.5, 1.0)]
    if how.startswith("interpolated"):
        assert shaper.final_time == pytest.approx(11.5, abs=1e-12)
        assert shaper.gain == pytest.approx(1.0, abs=1e-12)
        amplitudes = np.array([c.shaper.amplitudes for c in corners])
        assert np.all(shaper.amplitudes >= amplitudes.min(axis=0) - 1e-12)
        assert np.all(shaper.amplitudes <= amplitudes.max(axis=0) + 1e-12)
    else:  # the latest entry not after T, unscaled
        assert how.startswith("nearest") and shaper in (corners[0].shaper, corners[1].shaper)


def test_lookup_outside_the_table_names_its_range(built):
    _, table, _, _ = built
    with pytest.raises(BadInput,
                       match=r"final time 9 s lies outside the table's range \(10 to 12 s\)"):
        lookup(table, 9.0, 1.0)
    with pytest.raises(BadInput, match="final time 12.5 s lies outside"):
        lookup(table, 12.5, 1.0)
    with pytest.raises(BadInput, match=r"distance 2 lies outside the table's range \(0.5 to 1\)"):
        lookup(table, 11.0, 2.0)
    with pytest.raises(BadInput, match="several distances"):
        lookup(table, 11.0)
    with pytest.raises(BadInput, match="no method 'energy'"):
        lookup(table, 11.0, 1.0, "energy")


def synthetic(second: Shaper) -> LookupTable:
    first = Shaper((0.25, 0.5, 0.25), (0.0, 2.0, 4.0), "modal")
    return LookupTable("spec.toml", "plant.fmu", ("modal",), (4.0, 6.0), (1.0,), 0.0, 3,
                       (0.0, 1.0), 0.0, (TableEntry(4.0, 1.0, "modal", first, 1e-3),
                                         TableEntry(6.0, 1.0, "modal", second, 1e-3)))


def test_neighbours_of_one_structure_are_interpolated():
    table = synthetic(Shaper((0.27, 0.46, 0.27), (0.0, 3.3, 6.0), "modal"))
    shaper, how = lookup(table, 5.0)
    assert how.startswith("interpolated")
    # halfway: normalised times (0.5 + 0.55) / 2 = 0.525 of T = 5, amplitudes averaged
    np.testing.assert_allclose(shaper.times, (0.0, 2.625, 5.0), rtol=1e-12)
    np.testing.assert_allclose(shaper.amplitudes, (0.26, 0.48, 0.26), rtol=1e-12)


def test_neighbours_of_different_structure_give_the_earlier_entry_unscaled():
    moved = synthetic(Shaper((0.25, 0.5, 0.25), (0.0, 4.0, 6.0), "modal"))  # tau 0.5 -> 0.667
    shaper, how = lookup(moved, 5.5)
    assert shaper == moved.entries[0].shaper  # designed for T = 4, ends there
    assert how.startswith("nearest") and "ends 1.5 s before" in how and "not scaled" in how
    reweighted = synthetic(Shaper((0.25 + 2 * AMPLITUDE_TOLERANCE, 0.5 - 2 * AMPLITUDE_TOLERANCE,
                                   0.25), (0.0, 3.0, 6.0), "modal"))
    assert lookup(reweighted, 5.9)[1].startswith("nearest")


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace("[table]", "[tabel]"), "no [table] header"),
    (lambda t: t.replace("[[entry]]", "[[entry]", 1), "not valid TOML"),
    (lambda t: t.replace("final_time = 12.0\n", "final_time = 13.0\n", 1),
     "not a point of the grid"),
    (lambda t: t.replace('method = "modal"', 'method = "energy"', 1), "not among [table] methods"),
    (lambda t: t[: t.rindex("[[entry]]")], "no entry for final_time 12, distance 1, modal"),
    (lambda t: t.replace("amplitudes = [\n", "amplitudes = [\n    0.0,\n", 1).replace(
        "times = [\n    0.0,\n", "times = [\n    0.0,\n    0.001,\n", 1),
     "7 impulses, not the table's 6"),
    (lambda t: t.replace("amplitudes = [\n    0.", "amplitudes = [\n    1.", 1),
     "amplitudes sum to 2, not 1"),
    (lambda t: t.replace("amplitudes = [\n", "amplitudes = [\n    0.0,\n", 1),
     "invalid shaper: 'amplitudes' has 7 values but 'times' has 6"),
])
def test_a_malformed_table_file_is_bad_input(built, tmp_path, edit, message):
    _, _, _, path = built
    bad = tmp_path / "bad.toml"
    bad.write_text(edit(path.read_text()))
    with pytest.raises(BadInput, match="bad.toml: .*" + re.escape(message)):
        read_table(bad)


def test_ranges():
    assert parse_range("6:12:7", "--final-time") == [6, 7, 8, 9, 10, 11, 12]
    assert parse_range("0.5:1:2", "--distance") == [0.5, 1.0]
    assert parse_range("11", "--final-time") == [11.0]
    for text in ("6:12", "a:12:3", "6:12:x", "6:12:0", "6:12:1", "6:6:3", "6:inf:3"):
        with pytest.raises(BadInput, match=f"--final-time '{text}'"):
            parse_range(text, "--final-time")


def test_the_commands(built, tmp_path):
    spec, table, _, path = built
    out = tmp_path / "one.toml"
    result = cosim("table", spec.path, "--final-time", "12", "--distance", "1", "-o", out)
    assert result.returncode == 0, result.stderr
    assert f"wrote {out}" in result.stdout
    one = read_table(out)
    assert one.final_times == (12.0,) and one.distances == (1.0,)
    # the same manoeuvre, seed and starts as the grid's entry: the same design
    assert one.entries[0] == table.entry(12.0, 1.0, "modal")

    shaper_file = tmp_path / "s.toml"
    result = cosim("lookup", path, "--final-time", "11", "--distance", "1", "-o", shaper_file)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("exact")
    assert read_shaper(shaper_file).amplitudes == table.entry(11.0, 1.0, "modal").shaper.amplitudes
    result = cosim("lookup", path, "--final-time", "11.5", "--distance", "0.75")
    assert result.returncode == 0, result.stderr
    assert result.stdout.split(":")[0] in ("interpolated", "nearest")
    assert "Shaper 'modal', 6 impulses" in result.stdout


def test_the_commands_refuse_bad_input_in_one_line(built, tmp_path):
    spec, _, _, path = built
    malformed = tmp_path / "malformed.toml"
    malformed.write_text("[table]\nspec = 3\n")
    cases = [
        (("table", spec.path, "--final-time", "6:12"), "expected START:STOP:COUNT"),
        (("table", spec.path, "--final-time", "6:12:0"), "COUNT must be at least 1"),
        (("table", spec.path, "--final-time", "-1"), "--final-time: must be positive, not -1"),
        (("table", spec.path, "--final-time", "0:2:3"), "must be positive, not 0"),
        (("table", spec.path, "--final-time", "12", "--distance", "0"), "a distance of 0"),
        (("table", spec.path, "--final-time", "12", "--method", "modl"), "unknown method 'modl'"),
        (("lookup", path, "--final-time", "0"), "--final-time must be positive, not 0"),
        (("lookup", path, "--final-time", "soon"), "'soon' is not a number"),
        (("lookup", malformed, "--final-time", "11"), "[table] spec must be a string"),
        (("lookup", tmp_path / "none.toml", "--final-time", "11"), "table file not found"),
        (("lookup", path, "--final-time", "14", "--distance", "1"),
         "final time 14 s lies outside the table's range (10 to 12 s)"),
    ]
    for args, message in cases:
        assert_one_line_error(invoke(*args), message)
    # and in a process of its own, as a user runs them
    assert_one_line_error(cosim(*cases[1][0]), cases[1][1])
    assert_one_line_error(cosim(*cases[-1][0]), cases[-1][1])


def test_the_progress_totals_are_known_up_front(built):
    """cosim table's bar: every phase's total is given as it begins and never outgrown: 3 final
    times x 2 distances, each 1 method x 2 starts and, for each of the two exchange rounds, its
    validation costs and one start per design; then one step per distance for the residuals
    after T."""
    (name, total, done, past), residuals = PROGRESS.phases
    assert (name, total) == ("designing", 3 * 2 * (2 + 2 * (1 + 1)))
    assert done == total and past == 0
    assert residuals == ["residuals after T", 2, 2, 0]


def test_the_entry_at_the_specs_own_manoeuvre_is_the_design(built):
    """The entry at the spec's T = 12 s and d = 1 is the shaper cosim design makes of the spec
    (cosim.study.run.run_study: the same starts, superposition, exchange rounds and worst cases
    between the validation samples), to the last bit: the table runs the design's pipeline. (The
    spec's min_spacing = 0 is raised to the table's floor of 1e-9 T for both.)"""
    import dataclasses

    from cosim.lookup.tables import SPACING_FLOOR
    from cosim.study.run import run_study

    spec, table, _, _ = built
    assert (spec.final_time, spec.final - spec.initial) == (12.0, 1.0)
    study = run_study(dataclasses.replace(spec, min_spacing=max(spec.min_spacing,
                                                                SPACING_FLOOR * 12.0)), workers=2)
    designed = study.designs["modal"]
    entry = table.entry(12.0, 1.0, "modal")
    assert entry.shaper.amplitudes == designed.shaper.amplitudes
    assert entry.shaper.times == designed.shaper.times
    assert entry.worst_cost == designed.worst
