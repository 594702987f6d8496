"""Faulty FMUs, crashed and hung workers, interrupted designs: the exit status, the message,
nothing half-written, nothing left behind."""

import json
import os
import re
import signal
import subprocess
import sys
import time

import pytest
from conftest import ROOT, cosim_process, spec_text
from faulty import faulty_fmu
from small_spec import small_spec


def faulty_spec(fmu, limit=60):
    """The faulty FMUs misbehave for k > 1.2: here at the design sample k = 1.4."""
    return small_spec(fmu, low=0.8, high=1.4, methods=("direct",), starts=2, iterations=10,
                      spacing=0.0, time_limit=limit, settle_window=6.0)




@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return tmp_path_factory.mktemp("faulty-fmus")


def spec_for(tmp_path, fmus, name, limit=60):
    fmu = faulty_fmu(name, fmus) if name.startswith("Faulty") else ROOT / "fmus" / f"{name}.fmu"
    path = tmp_path / f"{name}.toml"
    path.write_text(faulty_spec(fmu, limit))
    return path


def cosim(*args, tmp=None, timeout=300):
    """The command line in a subprocess (its workers' stderr is the command's, the process's
    own exit), with a private temporary folder to inspect after."""
    env = dict(os.environ)
    if tmp is not None:
        env["TMPDIR"] = str(tmp)
    return cosim_process(*args, env=env, timeout=timeout)


def last_line(result):
    lines = [line for line in result.stderr.strip().splitlines() if line.startswith("cosim:")]
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr
    return lines[0]


def private_tmp(tmp_path):
    folder = tmp_path / "tmp"
    folder.mkdir()
    return folder


def assert_nothing_left(folder):
    left = [p.name for p in folder.iterdir() if p.name.startswith(("cosim-fmu-", "cosim-workers-"))]
    assert left == []


@pytest.mark.parametrize("name, message", [
    ("FaultyError", r"FaultyError.fmu failed \(fmi2DoStep failed with status 3 \(error\)\.\) with "
                    r"kp = 5, kd = 0.1, k = 1.4; the FMU said: \[Error\] spring broke: k = 1.4 > 1.2"),
    ("FaultyNaN", r"FaultyNaN.fmu returned non-finite values for x1, .* with kp = 5, kd = 0.1, k = 1.4"),
    # a Co-Simulation-only FMU's modes are identified first, where these two strike
    ("FaultyCrash", r"the FMU crashed its worker process while identifying its modes at k = 1.4 "
                    r"\(twice; the worker was replaced"),
    ("FaultyHang", r"did not return within the time limit of 2 s while identifying its modes at "
                   r"k = 1.4; its worker was stopped"),
])
def test_a_failing_sample_stops_the_design_with_status_1(tmp_path, fmus, name, message):
    import re

    spec = spec_for(tmp_path, fmus, name, limit=2)
    tmp = private_tmp(tmp_path)
    out = tmp_path / "out"
    started = time.monotonic()
    result = cosim("design", spec, "--out", out, tmp=tmp)
    assert result.returncode == 1, result.stderr[-2000:]
    assert re.search(message, last_line(result)), last_line(result)
    assert not (out / "results.json").exists() and not (out / "report.html").exists()
    assert not list(out.glob("shaper-*.toml")) and not list(out.glob("*.tmp"))
    assert_nothing_left(tmp)
    if name == "FaultyHang":  # the time limit ended it, not the test's timeout
        assert time.monotonic() - started < 60


@pytest.mark.parametrize("name", ["FaultyError", "FaultyNaN"])
def test_failed_samples_can_be_skipped_and_are_listed(tmp_path, fmus, name):
    spec = spec_for(tmp_path, fmus, name)
    out = tmp_path / "out"
    result = cosim("design", spec, "--out", out, "--skip-failed-samples")
    assert result.returncode == 0, result.stderr[-2000:]
    results = json.loads((out / "results.json").read_text())
    assert results["samples"] == {"design": 3, "validation": 5}  # k = 1.4; k = 1.3 and 1.4
    dropped = [n for n in results["notes"] if n.startswith("dropped")]
    assert [n.split(":")[0] for n in dropped] == [
        "dropped design sample k = 1.4", "dropped validation sample k = 1.3",
        "dropped validation sample k = 1.4"]
    report = (out / "report.html").read_text()
    assert "dropped design sample k = 1.4" in report
    # the search for the worst case between the samples stays where the FMU runs (k <= 1.2):
    # points it tried beyond are left out and said so, never counted
    left = [n for n in results["notes"] if n.startswith("the search for the worst case")]
    for note in left:
        k = float(re.search(r"left out k = ([\d.]+)", note).group(1))
        assert k > 1.2, note
    for entry in results["shapers"]:
        for quantity in ("residual", "performance"):
            assert entry["validation"][quantity]["worst_parameters"]["k"] <= 1.2
    # the spec may say so as well
    text = spec.read_text().replace("[execution]", "[execution]\nskip_failed_samples = true")
    spec.write_text(text)
    again = cosim("design", spec, "--out", tmp_path / "again")
    assert again.returncode == 0, again.stderr[-2000:]


# two whole designs, byte for byte: minutes
@pytest.mark.slow
def test_a_failing_reset_means_fresh_instances_and_the_same_result(tmp_path, fmus):
    good = cosim("design", spec_for(tmp_path, fmus, "ThreeMassOscillator"), "--out",
                 tmp_path / "good")
    bad = cosim("design", spec_for(tmp_path, fmus, "FaultyReset"), "--out", tmp_path / "reset")
    assert good.returncode == 0 and bad.returncode == 0, bad.stderr[-2000:]
    assert "fmi2Reset failed; using a fresh instance for every run" in bad.stderr
    # one warning per worker process, not one per run
    assert bad.stderr.count("fmi2Reset failed") <= 2, bad.stderr
    good_shaper = (tmp_path / "good" / "shaper-direct.toml").read_text().split("[design]")[0]
    bad_shaper = (tmp_path / "reset" / "shaper-direct.toml").read_text().split("[design]")[0]
    assert good_shaper == bad_shaper


def _interrupt(tmp_path, spec, out, signum, tmp):
    env = dict(os.environ, TMPDIR=str(tmp))
    process = subprocess.Popen([sys.executable, "-m", "cosim.cli", "design", str(spec), "--out",
                                str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True, env=env)
    checkpoint = out / "checkpoint.json"
    deadline = time.monotonic() + 120
    while not checkpoint.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert checkpoint.exists(), "no start finished in two minutes"
    process.send_signal(signum)
    _, stderr = process.communicate(timeout=60)
    return process.returncode, stderr


@pytest.fixture(scope="module")
def whole_design(tmp_path_factory):
    """A reduced oscillator design done whole, once for the module: (its spec, its folder).
    The interrupted designs are of this spec and write beside it, so that their shaper files
    name it by the same relative path as this one's.

    Two methods of two starts each (and direct's start from the modal design): the claim, that a
    design resumed from its checkpoint ends with the shapers of one never interrupted, needs a
    start finished before the signal (the checkpoint holds it) and starts still to run after
    it (the resumed design runs them); more starts would check nothing more."""
    folder = tmp_path_factory.mktemp("resumable")
    text = spec_text("oscillator")
    text = text.replace('methods = ["energy", "modal", "observability", "direct"]',
                        'methods = ["modal", "direct"]').replace("max_iterations = 200",
                                                                 "max_iterations = 20")
    text = text.replace("starts = 6", "starts = 2").replace("baselines = [", "# baselines = [")
    spec = folder / "oscillator.toml"
    spec.write_text(text)
    whole = cosim("design", spec, "--out", folder / "whole")
    assert whole.returncode == 0, whole.stderr[-2000:]
    return spec, folder / "whole"


# a reduced oscillator design interrupted and resumed (beside the module's whole one, on its
# xdist worker): a minute each
@pytest.mark.slow
@pytest.mark.timeout(1200)
@pytest.mark.xdist_group("resumed-designs")
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_design_resumes_to_the_same_shapers(tmp_path, whole_design, signum):
    spec, whole = whole_design
    tmp = private_tmp(tmp_path)
    out = spec.parent / f"out-{signum}"
    status, stderr = _interrupt(tmp_path, spec, out, signum, tmp)
    assert status == 130, stderr[-2000:]
    assert "interrupted;" in stderr and "--resume" in stderr and "Traceback" not in stderr
    saved = json.loads((out / "checkpoint.json").read_text())["starts"]
    assert saved, "the checkpoint holds the finished starts"
    assert not (out / "results.json").exists() and not list(out.glob("*.tmp"))
    assert_nothing_left(tmp)
    resumed = cosim("design", spec, "--out", out, "--resume")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    for method in ("modal", "direct"):
        assert ((out / f"shaper-{method}.toml").read_text()
                == (whole / f"shaper-{method}.toml").read_text())
    assert not (out / "checkpoint.json").exists()


def test_resume_refuses_a_checkpoint_of_another_spec(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(faulty_spec(ROOT / "fmus" / "ThreeMassOscillator.fmu"))
    out = tmp_path / "out"
    out.mkdir()
    (out / "checkpoint.json").write_text(json.dumps({"digest": "0" * 64, "starts": {}}))
    result = cosim("design", spec, "--out", out, "--resume")
    assert result.returncode == 2
    assert "belongs to another spec or FMU" in last_line(result)
    missing = cosim("design", spec, "--out", tmp_path / "none", "--resume")
    assert missing.returncode == 2 and "no checkpoint" in last_line(missing)


def test_no_temporary_folder_is_left_after_normal_and_error_exits(tmp_path):
    tmp = private_tmp(tmp_path)
    spec = tmp_path / "s.toml"
    spec.write_text(faulty_spec(ROOT / "fmus" / "ThreeMassOscillator.fmu"))
    ok = cosim("design", spec, "--out", tmp_path / "out", tmp=tmp)
    assert ok.returncode == 0, ok.stderr[-2000:]
    bad = cosim("simulate", ROOT / "fmus" / "ThreeMassOscillator.fmu", "--set", "m3=0", tmp=tmp)
    assert bad.returncode == 2
    assert_nothing_left(tmp)


# -- the FMU kept out of cosim: output, memory, process groups, signals, the time limit ------

SHAPER = ROOT / "specs" / "paper" / "table1-modal.toml"


def evaluate_spec(tmp_path, fmus, name, high, limit=60, extra=""):
    """A spec over a faulty FMU for ``cosim evaluate``, k from 0.8 to ``high``."""
    fmu = faulty_fmu(name, fmus) if name.startswith("Faulty") else ROOT / "fmus" / f"{name}.fmu"
    path = tmp_path / f"{name}.toml"
    text = small_spec(fmu, low=0.8, high=high, methods=("direct",), time_limit=limit,
                      settle_window=6.0)
    path.write_text(text.replace("[execution]\n", f"[execution]\n{extra}"))
    return path


def test_what_the_fmu_prints_never_reaches_cosims_output(tmp_path, fmus):
    spec = evaluate_spec(tmp_path, fmus, "FaultyPrint", high=1.1)
    result = cosim("evaluate", spec, SHAPER, "--samples", "2", "--json")
    assert result.returncode == 0, result.stderr[-2000:]
    # the FMU's own words (its name appears in cosim's interface sentence, not from the FMU)
    for words in ("FaultyPrint chatter", "FaultyPrint stderr"):
        assert words not in result.stdout and words not in result.stderr
    evaluation = json.loads(result.stdout)  # the whole of stdout is the one JSON object
    assert list(evaluation["shapers"]) and result.stderr.strip() == ""


def test_a_crash_names_the_sample_and_quotes_the_fmus_last_output(tmp_path, fmus):
    spec = evaluate_spec(tmp_path, fmus, "FaultyPrint", high=1.4)
    result = cosim("evaluate", spec, SHAPER, "--samples", "2", "--json")
    assert result.returncode == 1 and result.stdout == ""
    line = last_line(result)
    assert "crashed its worker process while identifying its modes at k = 1.4" in line
    # its last words (flushed to stdout) and the line before them (on stderr)
    assert line.endswith("the FMU's last output: FaultyPrint stderr at t = 0 / "
                         "FaultyPrint last words: k = 1.4 is too stiff"), line
    assert len(result.stderr.strip().splitlines()) == 1


def test_a_leaking_fmu_is_stopped_at_the_memory_bound_naming_the_sample(tmp_path, fmus):
    # a warm worker holds about 140 MiB; the FMU's runs at k = 1.4 pass 200 within a task
    spec = evaluate_spec(tmp_path, fmus, "FaultyLeak", high=1.4, extra="max_worker_memory = 200\n")
    started = time.monotonic()
    result = cosim("evaluate", spec, SHAPER, "--samples", "2")
    assert result.returncode == 1, result.stderr[-2000:]
    line = last_line(result)
    import re

    found = re.search(r"FaultyLeak.fmu used ([\d,]+) MiB in its worker process while identifying "
                      r"its modes at k = 1.4, more than \[execution\] max_worker_memory = 200 "
                      r"MiB; the worker was stopped", line)
    assert found, line
    # seen within the watchdog's look (every 50 ms) past the bound
    assert 200 < int(found.group(1).replace(",", "")) < 2000
    assert time.monotonic() - started < 120


def test_the_memory_bound_is_read_and_checked(tmp_path, fmus):
    from cosim.errors import BadInput
    from cosim.runtime.status import MEMORY_SHARE, default_worker_memory, machine_memory
    from cosim.spec.reader import load_spec

    spec = evaluate_spec(tmp_path, fmus, "ThreeMassOscillator", high=1.4,
                         extra="max_worker_memory = 400\n")
    assert load_spec(spec).max_worker_memory == 400
    spec.write_text(spec.read_text().replace("max_worker_memory = 400\n", ""))
    assert load_spec(spec).max_worker_memory is None  # the machine's, at the pool
    assert default_worker_memory(2) == int(MEMORY_SHARE * machine_memory() / 2) >> 20
    spec.write_text(spec.read_text().replace("[execution]\n", "[execution]\nmax_worker_memory = 8\n"))
    with pytest.raises(BadInput, match=r"execution.max_worker_memory \(line \d+\): must be at "
                                       r"least 64"):
        load_spec(spec)


def _hold(mebibytes_below_bound):
    """In a worker: hold memory up to a little below its bound (past the recycling mark)."""
    from cosim.runtime.status import WORKER_STATUS, resident_memory

    global HELD
    HELD = b"\1" * max(0, WORKER_STATUS.memory - resident_memory() - (mebibytes_below_bound << 20))
    return os.getpid()


def _warm():
    return os.getpid(), all(name in sys.modules for name in ("control", "scipy.signal", "fmpy"))


def test_a_worker_past_the_recycling_mark_is_replaced_between_tasks():
    from cosim.runtime.executors import WorkerPool

    with WorkerPool(1, max_memory=1024) as pool:
        [(first, warm)] = pool.run_tasks([(_warm, ())])
        assert warm  # imported before its first task: no time limit counts them
        assert pool.run_tasks([(_warm, ())])[0][0] == first  # kept while below the mark
        assert pool.run_tasks([(_hold, (100,))]) == [first]  # 924 MiB: past 75% of the bound
        [(second, warm)] = pool.run_tasks([(_warm, ())])
        assert second != first and warm


def _pids(folder):
    return [int(p.name) for p in folder.iterdir() if p.name.isdigit()]


def test_helpers_the_fmu_forks_end_with_the_command(tmp_path, fmus):
    from test_lifetime import running

    spec = evaluate_spec(tmp_path, fmus, "FaultyFork", high=1.4)
    pids = tmp_path / "pids"
    pids.mkdir()
    env = dict(os.environ, COSIM_TEST_PID_DIR=str(pids))
    result = cosim_process("evaluate", spec, SHAPER, "--samples", "2", env=env, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    helpers = _pids(pids)
    assert helpers, "the FMU forked no helper"
    deadline = time.monotonic() + 10
    while any(running(p) for p in helpers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(running(p) for p in helpers)


def _hung_worker(tmp):
    """The pid of the worker whose status says it runs at k = 1.4, once there is one."""
    from cosim.runtime.status import read_status

    for path in tmp.glob("cosim-workers-*/worker-*"):
        status = read_status(path)
        if status and status.get("state") == "running" and "k = 1.4" in status.get("what", ""):
            return int(path.name.split("-")[1])
    return None


@pytest.mark.parametrize("interrupts", [1, 2])
def test_ctrl_c_ends_a_hung_fmu_that_ignores_sigterm_within_seconds(tmp_path, fmus, interrupts):
    from test_lifetime import running

    spec = evaluate_spec(tmp_path, fmus, "FaultyStubborn", high=1.4, limit=600)
    tmp = private_tmp(tmp_path)
    env = dict(os.environ, TMPDIR=str(tmp))
    process = subprocess.Popen([sys.executable, "-m", "cosim.cli", "evaluate", str(spec),
                                str(SHAPER), "--samples", "2"], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, env=env)
    try:
        deadline = time.monotonic() + 240
        while (worker := _hung_worker(tmp)) is None:
            assert process.poll() is None and time.monotonic() < deadline, process.poll()
            time.sleep(0.1)
        time.sleep(0.5)  # well inside fmi2DoStep, SIGTERM ignored
        process.send_signal(signal.SIGINT)
        interrupted = time.monotonic()
        for _ in range(interrupts - 1):  # again, while it cleans up
            time.sleep(0.05)
            process.send_signal(signal.SIGINT)
        _, stderr = process.communicate(timeout=30)
        took = time.monotonic() - interrupted
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    print(f"{interrupts} Ctrl-C: exit after {took:.2f} s")
    assert process.returncode == 130, stderr
    assert stderr.strip() == "cosim: interrupted", stderr
    assert took < 2.5, took
    assert not running(worker)
    assert_nothing_left(tmp)


def test_a_healthy_fmu_meets_a_short_time_limit_cosims_imports_not_counted(tmp_path, fmus):
    """The bundled oscillator linearizes in milliseconds; the workers import python-control
    (seconds on a loaded machine) before any clock starts."""
    spec = tmp_path / "oscillator.toml"
    spec.write_text(small_spec(ROOT / "fmus" / "ThreeMassOscillator.fmu", time_limit=5))
    result = cosim("evaluate", spec, SHAPER, "--samples", "2", "--json")
    assert result.returncode == 0, result.stderr[-2000:]
    assert json.loads(result.stdout)["shapers"]
