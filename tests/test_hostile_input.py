"""Hostile input: every way a user's spec, files, paths and numbers can be wrong or too large,
each refused up front with exit status 2, one line naming what to fix, no traceback, nothing
written, and no FMU run before the refusal.

Most cases run in this process through click's CliRunner (the command line as the user sees
it, without a new interpreter each); the few that need another user or another process run
as subprocesses."""

from __future__ import annotations

import json
import multiprocessing
import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from conftest import OSCILLATOR, ROOT, SPECS, spec_text
from conftest import cosim as run
from small_spec import small_spec

from cosim.common.files import TEXT_LIMIT
from cosim.errors import BadInput
from cosim.spec import workload
from cosim.spec.reader import load_spec
from cosim.study.checkpoint import Checkpoint

SHAPER = "[shaper]\nmethod = 'zv'\namplitudes = [0.5, 0.5]\ntimes = [0.0, 2.0]\n"
NOT_UTF8 = os.fsdecode(b"caf\xe9")  # a Latin-1 name, as the command line passes it to Python


def swap(text, old, new):
    assert old in text, old
    return text.replace(old, new, 1)


def refused(result, *words):
    """Exit 2, one line on stderr naming every one of ``words``, no traceback."""
    assert result.exit_code == 2, (result.exit_code, result.stderr, result.exception)
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr and "internal error" not in result.stderr
    for word in words:
        assert word in lines[0], (word, lines[0])
    return lines[0]


@pytest.fixture
def write(tmp_path):
    def write(text, name="spec.toml"):
        path = tmp_path / name
        path.write_text(text)
        return path
    return write


# -- every numeric key, bounded at load, named with its line -----------------------------------

BIG = "99999999999999999999999"
KEYS = [
    # (old, new, the key the message names, more words it names)
    ("samples = 9", "samples = " + BIG, "uncertainty.samples", ("max_samples",)),
    ("samples = 9", "samples = 10000000", "uncertainty.samples", ("max_samples",)),
    ("samples = 9", "samples = 1", "uncertainty.samples", ("at least 2",)),
    ("samples = 9", "samples = true", "uncertainty.samples", ("boolean",)),
    ("validation_factor = 4", "validation_factor = 1000000000", "uncertainty.validation_factor",
     ("max_samples",)),
    ("validation_factor = 4", "validation_factor = 0", "uncertainty.validation_factor", ()),
    ('sampling = "grid"', 'sampling = "grid"\nseed = -1', "uncertainty.seed", ("at least 0",)),
    ('sampling = "grid"', f'sampling = "grid"\nseed = {2**64}', "uncertainty.seed", ("at most",)),
    ("seed = 1", "seed = -1", "design.seed", ("at least 0",)),
    ("starts = 6", "starts = 1000000000000", "design.starts", ("max_work",)),
    ("starts = 6", "starts = 0", "design.starts", ()),
    ("impulses = 6", "impulses = 100000000000000000000", "filter.impulses", ("at most 1000",)),
    ("impulses = 6", "impulses = 1", "filter.impulses", ()),
    ("initial = 0.0\nfinal = 1.0", "initial = -1e308\nfinal = 1e308", "manoeuvre.final",
     ("larger than a double",)),
    ("final = 1.0", "final = nan", "manoeuvre.final", ("finite",)),
    ("final = 1.0", "final = 0.0", "manoeuvre.final", ("no move",)),
    ("initial = 0.0", "initial = " + "9" * 400, "manoeuvre.initial", ("finite",)),
    ("final_time = 12.0", "final_time = inf", "manoeuvre.final_time", ("finite",)),
    ("final_time = 12.0", "final_time = 1e300", "manoeuvre.final_time", ("at most",)),
    ("final_time = 12.0", "final_time = -12.0", "manoeuvre.final_time", ("positive",)),
    ("amplitude_bounds = [0.0, 1.0]", "amplitude_bounds = [-inf, 1]", "filter.amplitude_bounds",
     ("finite",)),
    ("amplitude_bounds = [0.0, 1.0]", "amplitude_bounds = [0.0, nan]", "filter.amplitude_bounds",
     ("finite",)),
    ("min_spacing = 0.0", "min_spacing = -1.0", "filter.min_spacing", ("negative",)),
    ("min_spacing = 0.0", "min_spacing = inf", "filter.min_spacing", ("finite",)),
    ("tolerance = 1e-10", "tolerance = 0.0", "design.tolerance", ()),
    ("tolerance = 1e-10", "tolerance = nan", "design.tolerance", ("finite",)),
    ("max_iterations = 200", "max_iterations = 0", "design.max_iterations", ()),
    ("max_iterations = 200", "max_iterations = 1000000000000", "design.max_iterations",
     ("at most",)),
    ('energy = "E"', 'energy = "E"\ntolerance = 2.0', "plant.tolerance", ()),
    ("kp = 5.0", "kp = nan", "parameters.kp", ("finite",)),
    ("kp = 5.0", "kp = " + "9" * 400, "parameters.kp", ("finite",)),
    ("range = [0.6, 1.4]", "range = [-1e308, 1e308]", "uncertainty.parameters.k.range",
     ("wider",)),
    ("range = [0.6, 1.4]", "range = [0.6, " + "9" * 400 + "]", "uncertainty.parameters.k.range",
     ("finite",)),
    ("nominal = 1.0", "nominal = nan", "uncertainty.parameters.k.nominal", ("finite",)),
    ("nominal = 1.0", "nominal = 2.0", "uncertainty.parameters.k.nominal", ("outside",)),
    ("nominal = 1.0", 'nominal = 1.0\ndistribution = "normal"\nmean = 1e6\nstd = 0.1',
     "uncertainty.parameters.k.mean", ("std outside",)),
    ("nominal = 1.0", 'nominal = 1.0\ndistribution = "normal"\nstd = 0.0',
     "uncertainty.parameters.k.std", ("positive",)),
    ("nominal = 1.0", 'nominal = 1.0\ndistribution = "normal"\nstd = inf',
     "uncertainty.parameters.k.std", ("finite",)),
    ("nominal = 1.0", "nominal = 1.0\nstd = 0.1", "uncertainty.parameters.k.std",
     ("normal",)),
    ("workers = 2", "workers = 0", "execution.workers", ()),
    ("workers = 2", "workers = 2\ntime_limit = 0", "execution.time_limit", ()),
    ("workers = 2", "workers = 2\ntime_limit = inf", "execution.time_limit", ("finite",)),
    ("workers = 2", "workers = 2\ntime_limit = 1e300", "execution.time_limit", ("at most",)),
    ("workers = 2", "workers = 2\nmax_samples = 0", "execution.max_samples", ()),
    ("workers = 2", "workers = 2\nmax_work = 0", "execution.max_work", ()),
    ("workers = 2", "workers = 2\nmax_memory = -5", "execution.max_memory", ()),
    ("final_time = 12.0", "final_time = 12.0\nsettle_window = 1e300", "manoeuvre.settle_window",
     ("at most",)),
    ("final_time = 12.0", "final_time = 12.0\nsettle_band = 0", "manoeuvre.settle_band", ()),
    ("final_time = 12.0", "final_time = 12.0\ncycle_time = 1e-300", "manoeuvre.cycle_time",
     ("cycles",)),
    ("workers = 2", "workers = 2\nmax_work = 100", "uncertainty.samples",
     ("9 samples x 6 starts x 4 methods x 6 impulses = 1,296", "max_work = 100")),
]


@pytest.mark.parametrize("old, new, key, words", KEYS, ids=[k[2] + ":" + k[1][-24:] for k in KEYS])
def test_every_numeric_key_is_bounded_at_load(tmp_path, write, old, new, key, words):
    spec = write(swap(spec_text(), old, new))
    out = tmp_path / "out"
    line = refused(run("design", spec, "--out", out), str(spec), key, *words)
    assert re.search(r"\(line \d+\)", line), line
    assert not out.exists()


def test_the_limits_are_raised_in_execution(write):
    """A grid of 400 x 400 design samples is refused by default and loads with max_samples
    raised: the limit is the user's to set, as the message says."""
    text = spec_text().replace("samples = 9", "samples = 400").replace("validation_factor = 4",
                                                                       "validation_factor = 1")
    text = swap(text, "nominal = 1.0", "nominal = 1.0\n[uncertainty.parameters.kd]\n"
                "range = [0.05, 0.15]").replace("kd = 0.1\n", "")
    with pytest.raises(BadInput, match=r"160,000 design samples .* max_samples = 100,000"):
        load_spec(write(text))
    raised = text.replace("workers = 2", "workers = 2\nmax_samples = 200000\nmax_work = 100000000")
    assert load_spec(write(raised)).max_samples == 200_000


def test_a_normal_mean_outside_the_range_but_in_reach_gives_finite_weights(write):
    """The weights are relative densities (Eq. 18's remark), summed as logarithms: a mean 5 std
    beyond the range still weights its near edge 1 and the far edge exp(-(z_far^2-z_near^2)/2)."""
    from cosim.robust.sampling import design_samples

    text = swap(spec_text(), "nominal = 1.0", 'nominal = 1.0\ndistribution = "normal"\n'
                "mean = 1.9\nstd = 0.1")
    weights = design_samples(load_spec(write(text))).weights
    assert weights[-1] == 1.0
    z_near, z_far = (1.9 - 1.4) / 0.1, (1.9 - 0.6) / 0.1
    assert weights[0] == pytest.approx(2.718281828459045 ** (-(z_far**2 - z_near**2) / 2), rel=1e-9)


# -- work estimated before it starts -----------------------------------------------------------

def test_too_many_workers_are_capped_to_the_work(tmp_path):
    """workers = 100000 for a 4-sample design with 1 start of 1 method: no more processes than
    the largest batch of tasks (the 7 validation samples it linearizes) or the CPUs."""
    from cosim.study.session import Session

    path = tmp_path / "s.toml"
    path.write_text(small_spec(OSCILLATOR, methods=("modal",), starts=1).replace(
        "[execution]", "[execution]\nworkers = 100000"))
    spec = load_spec(path)
    assert spec.workers == 100_000
    with Session(spec) as session:
        assert session.capacity == workload.useful_workers(100_000, 7) <= 7
        assert "not the 100000 asked for" in session.notes[0]
        assert 1 <= len(multiprocessing.active_children()) <= session.capacity


def test_memory_is_estimated_before_any_worker_starts(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(small_spec(OSCILLATOR).replace("[execution]", "[execution]\nmax_memory = 1"))
    # raise the samples until they do not fit in 1 MiB: 7 shapers x 13 values + the models
    text = path.read_text().replace("samples = 4", "samples = 2000")
    path.write_text(text)
    out = tmp_path / "out"
    refused(run("design", path, "--out", out), "[execution] max_memory", "MiB")
    assert not out.exists()


@pytest.mark.parametrize("args, words", [
    (("--samples", "2000000000"), ("--samples 2000000000", "max_samples")),
    (("--samples", "1"), ("--samples must be at least 2",)),
])
def test_evaluate_samples_are_bounded(tmp_path, write, args, words):
    shaper = write(SHAPER, "s.toml")
    refused(run("evaluate", write(spec_text()), shaper, *args), *words)


@pytest.mark.parametrize("args, words", [
    (("--final-time", "6:12:1000000000"), ("--final-time", "at most 1,000")),
    (("--final-time", "6:12:4", "--distance", "1:2:1000000000000"), ("--distance", "at most")),
    (("--final-time", "1:100:1000", "--distance", "1:2:1000"), ("max_work",)),
    (("--final-time", "6:1e300:3"), ("--final-time", "at most")),
    (("--final-time", "6:12:nan"), ("--final-time", "COUNT")),
    (("--final-time", "nan"), ("--final-time", "finite")),
])
def test_table_ranges_are_bounded(tmp_path, write, args, words):
    output = tmp_path / "t.toml"
    refused(run("table", write(spec_text()), *args, "-o", output), *words)
    assert not output.exists()


@pytest.mark.parametrize("args, words", [
    (("simulate", OSCILLATOR, "--final", "nan"), ("--final", "finite")),
    (("simulate", OSCILLATOR, "--stop-time", "inf"), ("--stop-time", "finite")),
    (("simulate", OSCILLATOR, "--stop-time", "1e300"), ("--stop-time", "at most")),
    (("shaper", "zv", "--frequency", "nan"), ("--frequency", "finite")),
    (("shaper", "zv", "--frequency", "1e308"), ("--frequency", "between")),
    (("shaper", "zv", "--frequency", "1", "--damping", "inf"), ("--damping", "finite")),
])
def test_command_line_numbers_are_finite_and_bounded(args, words):
    refused(run(*args), *words)


@pytest.mark.parametrize("args, words", [
    (("linearize", OSCILLATOR, "--referance", "0"), ("No such option", "--referance", "--help")),
    (("design",), ("Missing argument", "SPEC.toml")),
    (("design", "s.toml", "--workers", "0"), ("--workers", "0 is not in the range")),
    (("simulate", OSCILLATOR, "--points", "1e9"), ("--points", "not a valid integer")),
    (("desing", "s.toml"), ("No such command", "desing")),
])
def test_usage_errors_are_one_line_too(args, words):
    refused(run(*args), *words)


# -- every file argument: /dev/zero, a folder, a FIFO, too large, not UTF-8, unreadable ---------

def _spec_file(tmp_path, write):
    return write(spec_text(), "good.toml")


def _shaper_file(tmp_path, write):
    return write(SHAPER, "good-shaper.toml")


# (command line with FILE where the hostile file goes, what the message calls it)
FILE_ARGUMENTS = {
    "design SPEC": (lambda f, spec, shaper, out: ("design", f, "--out", out), "spec"),
    "evaluate SPEC": (lambda f, spec, shaper, out: ("evaluate", f, shaper), "spec"),
    "evaluate SHAPER": (lambda f, spec, shaper, out: ("evaluate", spec, f), "shaper"),
    "simulate --shaper": (lambda f, spec, shaper, out: ("simulate", OSCILLATOR, "--shaper", f),
                          "shaper"),
    "table SPEC": (lambda f, spec, shaper, out: ("table", f, "--final-time", "6", "-o",
                                                 out / "t.toml"), "spec"),
    "lookup TABLE": (lambda f, spec, shaper, out: ("lookup", f, "--final-time", "6"), "table"),
    "export SHAPER": (lambda f, spec, shaper, out: ("export", f, "--format", "csv", "-o",
                                                    out / "x.csv"), "shaper"),
}


def _hostile(kind, tmp_path):
    if kind == "/dev/zero":
        return Path("/dev/zero"), "not a regular file"
    if kind == "folder":
        folder = tmp_path / "a-folder.toml"
        folder.mkdir()
        return folder, "is a folder"
    if kind == "fifo":
        fifo = tmp_path / "fifo.toml"
        os.mkfifo(fifo)
        return fifo, "not a regular file"
    if kind == "too large":
        large = tmp_path / "large.toml"
        with open(large, "wb") as stream:
            stream.truncate(TEXT_LIMIT + 1)  # sparse: nothing is written to disk
        return large, "too large"
    if kind == "not UTF-8 text":
        binary = tmp_path / "binary.toml"
        binary.write_bytes(b"[shaper]\nmethod = '\xff'\n")
        return binary, "not UTF-8"
    if kind == "not UTF-8 path":
        return tmp_path / NOT_UTF8, "not UTF-8"
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["/dev/zero", "folder", "fifo", "too large", "not UTF-8 text",
                                  "not UTF-8 path"])
@pytest.mark.parametrize("argument", list(FILE_ARGUMENTS))
def test_every_file_argument_refuses_what_is_no_file(tmp_path, write, argument, kind):
    hostile, words = _hostile(kind, tmp_path)
    make, _ = FILE_ARGUMENTS[argument]
    out = tmp_path / "out"
    out.mkdir()
    args = make(hostile, _spec_file(tmp_path, write), _shaper_file(tmp_path, write), out)
    refused(run(*args), words)
    assert not any(out.iterdir())


@pytest.mark.parametrize("kind", ["/dev/zero", "folder", "fifo", "not UTF-8 path"])
def test_an_fmu_argument_refuses_what_is_no_file(tmp_path, kind):
    hostile, _ = _hostile(kind, tmp_path)
    refused(run("info", hostile))


@pytest.mark.parametrize("kind", ["/dev/zero", "folder", "fifo"])
def test_the_spec_s_fmu_refuses_what_is_no_file(tmp_path, write, kind):
    hostile, _ = _hostile(kind, tmp_path)
    text = swap(spec_text(), f'"{ROOT}/fmus/ThreeMassOscillator.fmu"', f'"{hostile}"')
    refused(run("design", write(text), "--out", tmp_path / "out"), "plant.fmu",
            "not a regular file")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("kind", ["/dev/zero", "folder", "fifo"])
def test_a_baseline_in_the_spec_refuses_what_is_no_file(tmp_path, write, kind):
    hostile, words = _hostile(kind, tmp_path)
    text = swap(spec_text(), f'"{SPECS}/paper/table1-energy.toml"', f'"{hostile}"')
    assert str(hostile) in text
    refused(run("design", write(text), "--out", tmp_path / "out"), "design.baselines", words)


def _without_root_reading():
    """For root, which reads any file whatever its permissions: drop the two capabilities that
    let it (CAP_DAC_OVERRIDE and CAP_DAC_READ_SEARCH) from the child's bounding set before it
    runs, so that the file's permission bits bind it as they bind any user."""
    if os.geteuid() != 0:
        return None
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    PR_CAPBSET_DROP, CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH = 24, 1, 2

    def drop():
        for capability in (CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH):
            if libc.prctl(PR_CAPBSET_DROP, capability, 0, 0, 0) != 0:
                raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP)")
    return drop


@pytest.fixture
def open_folder():
    """A folder anyone may enter (pytest's own are private to their owner)."""
    import shutil
    import tempfile

    folder = Path(tempfile.mkdtemp(prefix="cosim-test-"))
    folder.chmod(0o755)
    yield folder
    shutil.rmtree(folder)


@pytest.mark.parametrize("what", ["spec", "shaper", "table"])
def test_a_file_without_read_permission_is_refused(open_folder, what):
    locked = open_folder / f"locked-{what}.toml"
    locked.write_text(SHAPER if what == "shaper" else "x = 1\n")
    locked.chmod(0)
    args = {"spec": ["evaluate", locked, locked], "shaper": ["simulate", OSCILLATOR, "--shaper",
                                                             locked],
            "table": ["lookup", locked, "--final-time", "6"]}[what]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "tests")])}
    try:
        result = subprocess.run([sys.executable, "-m", "cosim.cli", *map(str, args)],
                                capture_output=True, text=True, timeout=60, env=env, cwd="/",
                                preexec_fn=_without_root_reading())
    except subprocess.SubprocessError:
        pytest.skip("root's capability to read any file cannot be dropped here")
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert "permission denied" in lines[0] and str(locked) in lines[0], lines[0]


def test_a_spec_in_a_folder_whose_name_is_not_utf8_is_refused_up_front(tmp_path):
    folder = os.path.join(os.fsencode(tmp_path), b"caf\xe9")
    os.mkdir(folder)
    with open(os.path.join(folder, b"spec.toml"), "w") as stream:
        stream.write(spec_text())
    result = run("design", "spec.toml", "--out", tmp_path / "out", cwd=folder)
    refused(result, "caf\\xe9", "not UTF-8")
    assert os.listdir(folder) == [b"spec.toml"] and not (tmp_path / "out").exists()


# -- output paths checked before any work ------------------------------------------------------

@pytest.fixture(scope="module")
def read_only_folder(tmp_path_factory):
    """A read-only mount (root may mount a tmpfs read-only; skipped where it may not)."""
    folder = tmp_path_factory.mktemp("read-only")
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(folder)],
                             capture_output=True)
    if mounted.returncode:
        pytest.skip("cannot mount a read-only file system here")
    yield folder
    subprocess.run(["umount", str(folder)], check=True)


OUTPUTS = {
    "design --out": lambda spec, shaper, where: ("design", spec, "--out", where / "x"),
    "table -o": lambda spec, shaper, where: ("table", spec, "--final-time", "6", "-o",
                                             where / "x.toml"),
    "lookup -o": lambda spec, shaper, where: ("lookup", shaper, "--final-time", "6", "-o",
                                              where / "x.toml"),
    "shaper -o": lambda spec, shaper, where: ("shaper", "zv", "--frequency", "1", "-o",
                                              where / "x.toml"),
    "simulate --csv": lambda spec, shaper, where: ("simulate", OSCILLATOR, "--csv",
                                                   where / "x.csv"),
    "simulate --plot": lambda spec, shaper, where: ("simulate", OSCILLATOR, "--plot",
                                                    where / "x.png"),
    "export -o": lambda spec, shaper, where: ("export", shaper, "--format", "csv", "-o",
                                              where / "x.csv"),
}


@pytest.mark.parametrize("where", ["/proc", "/sys", "read-only mount"])
@pytest.mark.parametrize("output", list(OUTPUTS))
def test_outputs_are_checked_for_writability_first(request, tmp_path, write, output, where):
    folder = request.getfixturevalue("read_only_folder") if where == "read-only mount" \
        else Path(where)
    args = OUTPUTS[output](write(spec_text()), write(SHAPER, "s.toml"), folder)
    refused(run(*args), "cannot write in", str(folder))


def test_an_output_path_that_is_not_utf8_is_refused(tmp_path, write):
    refused(run("shaper", "zv", "--frequency", "1", "-o", tmp_path / (NOT_UTF8 + ".toml")),
            "not UTF-8")
    assert list(tmp_path.iterdir()) == []


def test_out_that_is_a_file_is_refused(tmp_path, write):
    target = write("keep me", "taken")
    refused(run("design", write(spec_text()), "--out", target), "not a folder")
    assert target.read_text() == "keep me"


# -- what the --out folder already holds -------------------------------------------------------

@pytest.mark.parametrize("content, words", [
    ("[1, 2, 3]", ("results.json", "JSON list")),
    ("", ("results.json", "not a results file")),
    ('{"spec": NaN}', ("results.json", "NaN")),
])
def test_a_results_file_that_is_not_cosims_is_refused(tmp_path, write, content, words):
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.json").write_text(content)
    refused(run("design", write(spec_text()), "--out", out), *words)
    assert (out / "results.json").read_text() == content


@pytest.mark.parametrize("kind", ["fifo", "folder"])
def test_a_results_file_that_is_no_file_is_refused(tmp_path, write, kind):
    out = tmp_path / "out"
    out.mkdir()
    target = out / "results.json"
    os.mkfifo(target) if kind == "fifo" else target.mkdir()
    refused(run("design", write(spec_text()), "--out", out), "results.json")


def test_another_specs_interrupted_design_keeps_its_checkpoint(tmp_path, write):
    """Data loss in the issue: a second spec's design into a folder holding another spec's
    interrupted run must not go on (and end by removing its checkpoint)."""
    first = load_spec(write(spec_text(), "first.toml"))
    out = tmp_path / "out"
    out.mkdir()
    saved = json.dumps({"digest": Checkpoint.digest_of(first), "spec": str(first.path),
                        "starts": {}})
    (out / "checkpoint.json").write_text(saved)
    second = write(spec_text("crane"), "second.toml")
    line = refused(run("design", second, "--out", out), "interrupted design", str(first.path),
                   "--force")
    assert "checkpoint.json" in line
    assert (out / "checkpoint.json").read_text() == saved
    assert sorted(p.name for p in out.iterdir()) == ["checkpoint.json"]


def _checkpoint(spec, starts):
    return json.dumps({"digest": Checkpoint.digest_of(spec), "spec": str(spec.path),
                       "starts": starts})


GOOD_START = {"start": "random 1", "method": "modal", "amplitudes": [0.5, 0.5],
              "times": [0.0, 12.0], "worst": 0.1, "costs": [0.1, 0.05], "success": True,
              "message": "ok", "nit": 3, "nfev": 9, "runs": 0}


@pytest.mark.parametrize("entry, words", [
    ({}, ("is empty",)),
    ({**GOOD_START, "worst": "NaN"}, ("NaN",)),
    ({k: v for k, v in GOOD_START.items() if k != "times"}, ("lacks 'times'",)),
    ({**GOOD_START, "amplitudes": [0.5, 1e400]}, ("NaN", "Infinity")),
    ({**GOOD_START, "times": [12.0, 0.0]}, ("ascending",)),
])
def test_a_checkpoint_entry_that_is_no_finished_start_is_refused(tmp_path, write, entry, words):
    spec_path = write(spec_text())
    out = tmp_path / "out"
    out.mkdir()
    text = _checkpoint(load_spec(spec_path), {"design/modal/random 1": entry})
    text = text.replace("1e+400", "Infinity").replace('"NaN"', "NaN")
    (out / "checkpoint.json").write_text(text)
    line = refused(run("design", spec_path, "--out", out, "--resume"), "checkpoint.json")
    assert any(word in line for word in words), line
    assert (out / "checkpoint.json").read_text() == text


def test_sigterm_before_any_start_finished_does_not_advise_resume(tmp_path, write, monkeypatch):
    """The interruption arrives (as KeyboardInterrupt, which SIGTERM becomes) while the first
    starts run: nothing is saved, so --resume is not advised, and --resume then says why."""
    import cosim.study.run

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(cosim.study.run, "run_study", interrupted)
    spec = write(spec_text())
    out = tmp_path / "out"
    result = run("design", spec, "--out", out)
    assert result.exit_code == 130
    assert "--resume" not in result.stderr and "nothing was saved" in result.stderr
    assert not (out / "checkpoint.json").exists()
    refused(run("design", spec, "--out", out, "--resume"), "no checkpoint",
            "until a start has finished")


# -- archives ----------------------------------------------------------------------------------

def test_an_fmu_with_an_entry_named_dot_slash_opens(tmp_path):
    """``./`` names the extraction folder itself: harmless, so the FMU is used as it is."""
    fmu = tmp_path / "dot.fmu"
    with zipfile.ZipFile(OSCILLATOR) as source, zipfile.ZipFile(fmu, "w") as target:
        target.writestr(zipfile.ZipInfo("./"), b"")
        for entry in source.infolist():
            target.writestr(entry, source.read(entry))
    result = run("info", fmu)
    assert result.exit_code == 0, result.stderr
    assert "ThreeMassOscillator" in result.stdout


def test_an_fmu_entry_climbing_out_is_refused(tmp_path):
    fmu = tmp_path / "climb.fmu"
    with zipfile.ZipFile(fmu, "w") as target:
        target.writestr("modelDescription.xml", "<fmiModelDescription/>")
        target.writestr("../evil", "x")
    refused(run("info", fmu), "outside the extraction folder")


def test_fewer_methods_remove_the_dropped_methods_shaper_files(tmp_path):
    """Data loss in the issue, the other way round: re-running with fewer methods must not
    leave the dropped methods' shaper files beside results that no longer list them. (One
    small design, a few seconds: the only case here that runs the FMU.)"""
    spec = tmp_path / "s.toml"
    spec.write_text(small_spec(OSCILLATOR, methods=("direct",), starts=1, iterations=3))
    out = tmp_path / "out"
    out.mkdir()
    listed = {"spec": str(spec.resolve()), "designs": {"modal": {}, "direct": {}}}
    (out / "results.json").write_text(json.dumps(listed))
    for method in ("modal", "direct"):
        (out / f"shaper-{method}.toml").write_text(SHAPER)
    (out / "notes.txt").write_text("the user's own")
    result = run("design", spec, "--out", out)
    assert result.exit_code == 0, result.stderr
    results = json.loads((out / "results.json").read_text())
    assert list(results["designs"]) == ["direct"]
    assert not (out / "shaper-modal.toml").exists()
    assert (out / "shaper-direct.toml").read_text() != SHAPER
    assert (out / "notes.txt").read_text() == "the user's own"


# -- output folders: one design at a time, links, full disks -----------------------------------

def test_a_second_design_into_a_locked_folder_is_refused_at_start(tmp_path, write):
    """Two designs into one --out: the second is refused before any work, naming the first's
    pid; the first's files are untouched."""
    from cosim.common.files import LOCK_FILE, FolderLock

    out = tmp_path / "out"
    with FolderLock(out, "the first design"):
        (out / "checkpoint.json").write_text("the first design's")
        line = refused(run("design", write(spec_text()), "--out", out), f"--out {out}",
                       f"pid {os.getpid()}", "choose another folder")
        assert "another cosim command" in line
        assert (out / "checkpoint.json").read_text() == "the first design's"
    assert not (out / LOCK_FILE).exists()


def test_out_a_dangling_link_is_refused_before_any_work(tmp_path, write):
    out = tmp_path / "out"
    out.symlink_to(tmp_path / "nowhere")
    refused(run("design", write(spec_text()), "--out", out), f"--out {out}", "symbolic link",
            "does not exist")
    assert out.is_symlink() and not (tmp_path / "nowhere").exists()


def test_out_a_link_loop_is_refused_before_any_work(tmp_path, write):
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    refused(run("design", write(spec_text()), "--out", tmp_path / "a" / "out"), "symbolic link")


def test_a_full_disk_ends_the_design_in_one_line_and_keeps_the_checkpoint(tiny_disk, write,
                                                                          monkeypatch):
    """The design itself is replaced (one finished start put in the checkpoint, as a design
    does), the results are written by cosim's own writer onto a real full file system. --out's
    missing parents are made."""
    import cosim.cli.design
    import cosim.report.outputs
    import cosim.study.run
    from cosim.common.files import write_atomically
    from cosim.robust.minimax import StartResult
    from cosim.shapers.filter import Shaper

    def design(spec, checkpoint, **options):
        shaper = Shaper([1 / 6] * 6, [0.0, 2.0, 4.0, 6.0, 8.0, 12.0], "modal")
        checkpoint.put("design/modal/random 1", StartResult("random 1", shaper, 0.1,
                                                            [0.1], True, "ok", 3, 9, 0))
        return "a study"

    def write_design(study, out, bar):
        write_atomically(out / "results.json", "x" * 300_000)

    monkeypatch.setattr(cosim.study.run, "run_study", design)
    monkeypatch.setattr(cosim.report.outputs, "write_design", write_design)
    out = tiny_disk / "a" / "b" / "c"
    result = run("design", write(spec_text()), "--out", out)
    assert result.exit_code == 1, (result.stderr, result.exception)
    assert result.stderr.strip() == (f"cosim: error: cannot write {out}/results.json: the disk "
                                     "is full (No space left on device); free some space, or "
                                     "choose another folder")
    assert sorted(p.name for p in out.iterdir()) == ["checkpoint.json"]
    saved = json.loads((out / "checkpoint.json").read_text())
    assert list(saved["starts"]) == ["design/modal/random 1"]


# -- files nested thousands deep, links in a loop ---------------------------------------------

DEEP_TOML = "x = " + "[" * 3000 + "]" * 3000 + "\n"


@pytest.mark.parametrize("argument", ["spec", "shaper"])
def test_toml_nested_thousands_deep_is_refused(tmp_path, write, argument):
    deep = write(DEEP_TOML, "deep.toml")
    args = (("design", deep, "--out", tmp_path / "out") if argument == "spec" else
            ("evaluate", write(spec_text()), deep))
    refused(run(*args), str(deep), "nested too deeply", f"{argument} file")
    assert not (tmp_path / "out").exists()


def test_a_results_file_nested_100k_deep_is_refused(tmp_path, write):
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.json").write_text("[" * 100_000)
    refused(run("design", write(spec_text()), "--out", out), "results.json", "nested too deeply",
            "--force")


def test_a_spec_that_is_a_link_loop_is_refused(tmp_path):
    (tmp_path / "a.toml").symlink_to(tmp_path / "b.toml")
    (tmp_path / "b.toml").symlink_to(tmp_path / "a.toml")
    for args in (("design", tmp_path / "a.toml", "--out", tmp_path / "out"),
                 ("evaluate", tmp_path / "a.toml", tmp_path / "b.toml")):
        refused(run(*args), f"{tmp_path}/a.toml", "loop of symbolic links")


# -- a hand-edited checkpoint against the spec ------------------------------------------------

SIX = {**GOOD_START, "amplitudes": [1 / 6] * 6, "times": [0.0, 2.0, 4.0, 6.0, 8.0, 12.0]}


@pytest.mark.parametrize("entry, words", [
    (GOOD_START, ("has 2 impulses", "filter.impulses asks for 6")),
    ({**SIX, "times": [0.0, 2.0, 4.0, 6.0, 8.0, 13.0]}, ("outside [0, 12] s",)),
    ({**SIX, "amplitudes": [1.5, -0.5, 0.0, 0.0, 0.0, 0.0]}, ("amplitude_bounds [0, 1]",)),
    ({**SIX, "method": "zvd"}, ("method 'zvd'", "design.methods")),
])
def test_resume_checks_every_saved_start_against_the_spec(tmp_path, write, entry, words):
    spec_path = write(spec_text())
    out = tmp_path / "out"
    out.mkdir()
    good = {"design/modal/random 2": SIX}
    text = _checkpoint(load_spec(spec_path), {**good, "design/modal/random 1": entry})
    (out / "checkpoint.json").write_text(text)
    refused(run("design", spec_path, "--out", out, "--resume"), "checkpoint.json",
            "start 'design/modal/random 1'", "start afresh without --resume", *words)
    assert (out / "checkpoint.json").read_text() == text


# -- the temporary folder ----------------------------------------------------------------------

def test_no_writable_temporary_folder_is_refused_and_nothing_lands_in_the_working_folder():
    """In a mount namespace of the child's own (root may make one; skipped where it may not),
    /tmp and /var/tmp are read-only, TMPDIR unset and the working folder writable (a tmpfs on
    /mnt): Python's tempfile falls back to the working folder; cosim refuses, saying to set
    TMPDIR, and leaves the folder as it was."""
    for where in (ROOT, Path(sys.executable)):
        if any(Path(where).absolute().is_relative_to(t) for t in ("/tmp", "/var/tmp")):
            pytest.skip(f"{where} is under the temporary folders this test covers up")
    env = {k: v for k, v in os.environ.items() if k not in ("TMPDIR", "TEMP", "TMP")}
    env["PYTHONPATH"] = str(ROOT)
    script = ("mount -t tmpfs -o ro,size=4k tmpfs /tmp && mount -t tmpfs -o ro,size=4k tmpfs "
              "/var/tmp && mount -t tmpfs -o size=64k tmpfs /mnt && cd /mnt || exit 99\n"
              f"{sys.executable} -m cosim.cli info {OSCILLATOR}\nstatus=$?\n"
              'echo "left in the working folder: [$(ls -A)]"\nexit $status')
    try:
        result = subprocess.run(["unshare", "--mount", "--propagation", "private", "sh", "-c",
                                 script], capture_output=True, text=True, env=env, timeout=120)
    except (OSError, subprocess.SubprocessError):
        result = None
    if result is None or result.returncode == 99 or "unshare:" in result.stderr:
        pytest.skip("cannot make a mount namespace here")
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert lines[0] == ("cosim: error: no usable temporary folder (none of $TMPDIR, /tmp, "
                        "/var/tmp can be written, and cosim does not use the working folder "
                        "/mnt instead); set TMPDIR to a writable folder"), lines[0]
    assert result.stdout.strip() == "left in the working folder: []"


# -- an output that is no energy ---------------------------------------------------------------

def test_an_energy_output_that_is_no_energy_is_refused_before_any_work(tmp_path, write):
    """energy = "y" (a position: its Hessian has no rates block): refused naming the file and
    the key, before any progress bar, not with the eigensolver's words after it."""
    spec = write(swap(spec_text(), 'energy = "E"', 'energy = "y"'))
    line = refused(run("design", spec, "--out", tmp_path / "out"), str(spec), "plant.energy",
                   "'y' is not an energy", "mass matrix")
    assert "leading minor" not in line
    assert not (tmp_path / "out").exists()
