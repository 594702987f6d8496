"""Per-sample evaluation cost, side by side on the same FMU and shaper.

For each bundled plant (the paper's Table 1 modal shaper on the oscillator, k over 9 samples in
[0.6, 1.4]; Table 3's modal shaper on the crane, ratio over 9 samples in [2, 8]) this times

  naive    fmpy.simulate_fmu once per sample (extracts, parses, instantiates every time)
  bare     a low-level fmpy loop: one FMU2Slave instantiated once; per run reset,
           setupExperiment, parameters, init, one doStep per impulse interval, getReal
  runner   cosim.evaluation.runner.Runner in this process
  eval-1   cosim.evaluation.runner.Evaluator on a 1-process executor (make_executor(1))
  eval-2   Evaluator on make_executor(2), chunks=2
  ctrl-1/2 a control: pure-Python work as long as one batch, on the 1-worker pool and split
           over the 2-worker pool: what two processes can gain on this shared machine right now

in interleaved rounds (the order rotates each round) so that the machine's noise hits all alike.
The candidates are the paper's shaper and perturbed copies of it (times jittered, amplitudes
renormalised), every candidate at every sample, as an optimizer's batch; naive runs only the
paper's shaper at the samples (it is 2-3 orders of magnitude slower). Before any timing every
method's final states are checked against each other (1e-6).

Reports per-run times (medians over rounds) and the ratios of each round's side-by-side times
(medians over rounds) against the issue's targets; the 2-worker speed-up also over the "clean"
rounds only, those whose control gained at least 1.8x (other people's jobs took no core). It
measures; it does not gate: the exit
status is 0 even when a target is MISSED.

    python bench/evaluate.py [--quick] [--rounds N] [--candidates N] [--profile]
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import pstats
import statistics
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if not os.environ.get("PYTHONPATH"):  # else the cosim PYTHONPATH names (a before/after run)
    sys.path.insert(0, str(ROOT))

from cosim.evaluation.runner import Evaluator, Runner, RunSetup  # noqa: E402
from cosim.runtime.executors import make_executor  # noqa: E402
from cosim.shapers.filter import Shaper, read_shaper  # noqa: E402

CASES = [
    # name, spec, shaper file
    ("oscillator", ROOT / "specs/oscillator.toml", ROOT / "specs/paper/table1-modal.toml"),
    ("crane", ROOT / "specs/crane.toml", ROOT / "specs/paper/table3-modal.toml"),
]
TOLERANCE_CHECK = 1e-6
TARGET_NAIVE = 100.0  # naive / cosim(1 worker) at least
TARGET_BARE = 1.5  # cosim(1 worker) / bare at most
TARGET_SPEEDUP = 1.7  # cosim(1) / cosim(2) at least
CLEAN_CONTROL = 1.8  # a round whose control gains this much on 2 workers had two free cores


class Case:
    """One plant: its FMU, fixed parameters, samples, shaper and candidates."""

    def __init__(self, name: str, spec_path: Path, shaper_path: Path, candidates: int):
        spec = tomllib.loads(spec_path.read_text())
        self.name = name
        self.spec_path = spec_path
        self.fmu = (spec_path.parent / spec["plant"]["fmu"]).resolve()
        self.base = {k: float(v) for k, v in spec.get("parameters", {}).items()}
        (self.uncertain, table), = spec["uncertainty"]["parameters"].items()
        low, high = table["range"]
        n = int(spec["uncertainty"]["samples"])
        self.samples = [{self.uncertain: float(v)} for v in np.linspace(low, high, n)]
        self.initial = float(spec["manoeuvre"]["initial"])
        self.final = float(spec["manoeuvre"]["final"])
        self.stop_time = float(spec["manoeuvre"]["final_time"])
        self.shaper = read_shaper(shaper_path)
        self.shaper_file = shaper_path.relative_to(ROOT)
        self.candidates = [self.shaper] + perturbed(self.shaper, candidates - 1, seed=1)
        self.stop_times = [self.stop_time] * len(self.candidates)


def perturbed(shaper: Shaper, n: int, seed: int) -> list[Shaper]:
    """``n`` shapers near ``shaper``: inner times jittered by up to 2 %, amplitudes by up to 10 %
    and renormalised to sum to one; first and last times kept (the manoeuvre's 0 and T)."""
    rng = np.random.default_rng(seed)
    times = np.array(shaper.times)
    amplitudes = np.array(shaper.amplitudes)
    span = times[-1] - times[0]
    out = []
    for _ in range(n):
        t = times.copy()
        t[1:-1] += rng.uniform(-0.02, 0.02, len(t) - 2) * span
        t = np.sort(t)
        a = amplitudes * rng.uniform(0.9, 1.1, len(amplitudes))
        out.append(Shaper(tuple(a / a.sum()), tuple(t), method="perturbed"))
    return out


# -- (a) naive: fmpy.simulate_fmu per sample ---------------------------------------------------


def output_interval(times, stop_time: float) -> float:
    """The largest of 0.1, 0.05, 0.01, ... that every switching time and the stop time are
    integer multiples of (so the fixed output grid hits them)."""
    for interval in (0.1, 0.05, 0.02, 0.01, 0.005, 0.002, 0.001, 0.0005, 0.0001):
        if all(abs(t / interval - round(t / interval)) < 1e-7 for t in (*times, stop_time)):
            return interval
    return 1e-4


def staircase(shaper: Shaper, stop_time: float, initial: float, final: float) -> np.ndarray:
    """The shaped reference as fmpy's input: a structured array (time, r), a jump as two rows at
    one time."""
    rows = [(0.0, float(shaper.reference(0.0, initial, final)))]
    for t in shaper.times:
        if 0.0 < t <= stop_time:
            rows.append((t, float(shaper.reference(np.nextafter(t, -1), initial, final))))
            rows.append((t, float(shaper.reference(t, initial, final))))
    if rows[-1][0] < stop_time:
        rows.append((stop_time, rows[-1][1]))
    return np.array(rows, dtype=[("time", float), ("r", float)])


class Naive:
    def __init__(self, case: Case, states: list[str]):
        import fmpy

        self.fmpy = fmpy
        self.case = case
        self.states = states
        self.input = staircase(case.shaper, case.stop_time, case.initial, case.final)
        self.interval = output_interval(case.shaper.times, case.stop_time)

    def run(self) -> np.ndarray:
        """values[sample, state] for the paper's shaper."""
        case = self.case
        values = np.empty((len(case.samples), len(self.states)))
        for j, sample in enumerate(case.samples):
            result = self.fmpy.simulate_fmu(
                str(case.fmu),
                start_time=0.0,
                stop_time=case.stop_time,
                start_values={**case.base, **sample},
                input=self.input,
                output=self.states,
                output_interval=self.interval,
            )
            values[j] = [result[n][-1] for n in self.states]
        return values


# -- (b) bare: one FMU2Slave, one doStep per impulse interval ----------------------------------


class Bare:
    def __init__(self, case: Case):
        import shutil
        import tempfile

        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        self.case = case
        self.directory = tempfile.mkdtemp(prefix="bench-bare-")
        self._rmtree = shutil.rmtree
        extract(str(case.fmu), self.directory)
        md = read_model_description(self.directory)
        vr = {v.name: v.valueReference for v in md.modelVariables}
        self.states = [d.variable.derivative.name for d in md.derivatives]
        self.state_vrs = [vr[n] for n in self.states]
        self.input_vr = vr["r"]
        self.vr = vr
        self.tolerance = float(md.defaultExperiment.tolerance)
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.directory,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bare")
        self.fmu.instantiate()
        self.instantiated = True

    def run(self, shapers: list[Shaper]) -> np.ndarray:
        """values[shaper, sample, state]."""
        case, fmu = self.case, self.fmu
        initial, final, stop = case.initial, case.final, case.stop_time
        input_vr = [self.input_vr]
        base_vrs = [self.vr[n] for n in case.base]
        base_values = list(case.base.values())
        # precomputed per shaper: the communication points and the input on each interval
        plans = []
        for s in shapers:
            points = [t for t in s.times if 0.0 < t < stop] + [stop]
            levels = np.cumsum(s.amplitudes)
            # the input on [points[i-1], points[i]): levels up to and including that time
            r = [initial + (final - initial) * levels[np.searchsorted(s.times, p, side="right") - 1]
                 for p in [0.0] + points[:-1]]
            plans.append((points, [float(x) for x in r]))
        out = np.empty((len(shapers), len(case.samples), len(self.states)))
        for c, (points, r) in enumerate(plans):
            for j, sample in enumerate(case.samples):
                fmu.reset()
                fmu.setupExperiment(tolerance=self.tolerance, startTime=0.0, stopTime=stop)
                fmu.setReal(base_vrs + [self.vr[k] for k in sample] + input_vr,
                            base_values + list(sample.values()) + [initial])
                fmu.enterInitializationMode()
                fmu.exitInitializationMode()
                t = 0.0
                for point, level in zip(points, r):
                    fmu.setReal(input_vr, [level])
                    fmu.doStep(t, point - t)
                    t = point
                out[c, j] = fmu.getReal(self.state_vrs)
        return out

    def close(self) -> None:
        try:
            self.fmu.terminate()
            self.fmu.freeInstance()
        finally:
            self._rmtree(self.directory, ignore_errors=True)


# -- the machine's own parallel headroom ---------------------------------------------------------


def busy(n: int) -> int:
    """Pure-Python work with no I/O: the control for what two worker processes can gain on this
    machine at this moment (other people's jobs take cores too)."""
    total = 0
    for i in range(n):
        total += i * i % 7
    return total


def calibrate(seconds: float) -> int:
    n = 200_000
    while True:
        t0 = time.perf_counter()
        busy(n)
        elapsed = time.perf_counter() - t0
        if elapsed > 0.02:
            return max(1000, int(n * seconds / elapsed))
        n *= 4


# -- the benchmark -----------------------------------------------------------------------------


def verdict(ok: bool) -> str:
    return "met" if ok else "MISSED"


def bench_case(case: Case, rounds: int, profile: bool) -> dict:
    print(f"\n== {case.name}: {case.fmu.name}, shaper {case.shaper_file}, "
          f"{case.uncertain} over {len(case.samples)} samples in "
          f"[{case.samples[0][case.uncertain]:g}, {case.samples[-1][case.uncertain]:g}], "
          f"{len(case.candidates)} candidates x {len(case.samples)} samples = "
          f"{len(case.candidates) * len(case.samples)} runs per call")
    setup = RunSetup.from_file(case.fmu, parameters=case.base, initial=case.initial,
                               final=case.final)
    runner = Runner(setup, case.fmu)
    nstates = len(runner.states)
    bare = Bare(case)
    assert bare.states == runner.states, (bare.states, runner.states)
    naive = Naive(case, runner.states)
    print(f"naive: simulate_fmu with output_interval {naive.interval:g} s "
          f"({round(case.stop_time / naive.interval)} output steps per run)")
    ex1, _ = make_executor(1)
    ex2, capacity = make_executor(2)
    try:
        eval1 = Evaluator(setup, ex1, chunks=1)
        eval2 = Evaluator(setup, ex2, chunks=capacity)
        args = (case.candidates, case.samples, case.stop_times)

        # -- the same final states from every method (and warm-up of both pools) --
        v_bare = bare.run(case.candidates)
        v_runner = runner.final_values(*args)[:, :, :nstates]
        v_eval1 = eval1.final_values(*args)[:, :, :nstates]
        v_eval2 = eval2.final_values(*args)[:, :, :nstates]
        v_naive = naive.run()
        diffs = {
            "bare vs runner (all candidates)": np.max(np.abs(v_bare - v_runner)),
            "eval-1 vs runner (all candidates)": np.max(np.abs(v_eval1 - v_runner)),
            "eval-2 vs runner (all candidates)": np.max(np.abs(v_eval2 - v_runner)),
            "naive vs runner (paper's shaper)": np.max(np.abs(v_naive - v_runner[0])),
        }
        agree = all(d <= TOLERANCE_CHECK for d in diffs.values())
        for label, d in diffs.items():
            print(f"  check {label:36s} max |diff| = {d:.2e}  "
                  f"{'ok' if d <= TOLERANCE_CHECK else 'DIFFERENT'}")
        if not agree:
            print("  MISSED: the methods do not agree to 1e-6; timings below compare unlike runs")

        n_batch = len(case.candidates) * len(case.samples)
        n_naive = len(case.samples)
        t0 = time.perf_counter()
        runner.final_values(*args)
        work = calibrate(time.perf_counter() - t0)  # as much pure-Python work as one batch
        ex1.submit(busy, 1000).result()
        [f.result() for f in [ex2.submit(busy, 1000) for _ in range(2)]]
        methods = {
            "naive": (naive.run, n_naive),
            "bare": (lambda: bare.run(case.candidates), n_batch),
            "runner": (lambda: runner.final_values(*args), n_batch),
            "eval-1": (lambda: eval1.final_values(*args), n_batch),
            "eval-2": (lambda: eval2.final_values(*args), n_batch),
            # controls: the same pure-Python work on 1 worker, and split over 2 workers
            "ctrl-1": (lambda: ex1.submit(busy, work).result(), n_batch),
            "ctrl-2": (lambda: [f.result() for f in
                                [ex2.submit(busy, work // 2) for _ in range(2)]], n_batch),
        }
        load_before = os.getloadavg()
        per_run = {name: [] for name in methods}
        names = list(methods)
        for k in range(rounds):
            order = names[k % len(names):] + names[: k % len(names)]
            for name in order:
                fn, n = methods[name]
                t0 = time.perf_counter()
                fn()
                per_run[name].append((time.perf_counter() - t0) / n)
            print(f"  round {k + 1}/{rounds}: " + "  ".join(
                f"{name} {per_run[name][-1] * 1e3:.3f}" for name in names)
                + f" ms/run; eval-1/eval-2 {per_run['eval-1'][-1] / per_run['eval-2'][-1]:.2f}x"
                f" control {per_run['ctrl-1'][-1] / per_run['ctrl-2'][-1]:.2f}x", flush=True)

        def ratio(a, b):  # median over rounds of the side-by-side ratio a/b
            return statistics.median(x / y for x, y in zip(per_run[a], per_run[b]))

        med = {name: statistics.median(v) for name, v in per_run.items()}
        # rounds in which two processes really had two cores: the control split over two
        # workers ran at least CLEAN_CONTROL times faster than on one
        clean = [k for k in range(rounds)
                 if per_run["ctrl-1"][k] / per_run["ctrl-2"][k] >= CLEAN_CONTROL]

        def clean_ratio(a, b):
            if not clean:
                return None
            return statistics.median(per_run[a][k] / per_run[b][k] for k in clean)

        result = {
            "case": case.name,
            "per_run_ms": {k: v * 1e3 for k, v in med.items()},
            "rounds": rounds,
            "naive/eval-1": ratio("naive", "eval-1"),
            "naive/runner": ratio("naive", "runner"),
            "eval-1/bare": ratio("eval-1", "bare"),
            "runner/bare": ratio("runner", "bare"),
            "eval-1/eval-2": ratio("eval-1", "eval-2"),
            "runner/eval-2": ratio("runner", "eval-2"),
            "ctrl-1/ctrl-2": ratio("ctrl-1", "ctrl-2"),
            "clean_rounds": len(clean),
            "eval-1/eval-2 clean": clean_ratio("eval-1", "eval-2"),
            "load": (load_before, os.getloadavg()),
            "agree": agree,
            "max_diff": max(diffs.values()),
        }
        print(f"\n  per run (median of {rounds} rounds):")
        for name in names:
            lo, hi = min(per_run[name]) * 1e3, max(per_run[name]) * 1e3
            print(f"    {name:7s} {med[name] * 1e3:9.3f} ms   (rounds: {lo:.3f} .. {hi:.3f})")
        print("  ratios (median over rounds of side-by-side ratios):")
        r = result
        print(f"    naive / cosim(1 worker, eval-1)  {r['naive/eval-1']:8.1f}x  target >= "
              f"{TARGET_NAIVE:g}x  {verdict(r['naive/eval-1'] >= TARGET_NAIVE)}"
              f"   (in-process runner: {r['naive/runner']:.1f}x)")
        print(f"    cosim(1 worker, eval-1) / bare   {r['eval-1/bare']:8.2f}x  target <= "
              f"{TARGET_BARE:g}x  {verdict(r['eval-1/bare'] <= TARGET_BARE)}"
              f"   (in-process runner: {r['runner/bare']:.2f}x "
              f"{verdict(r['runner/bare'] <= TARGET_BARE)})")
        print(f"    cosim(1) / cosim(2) speed-up     {r['eval-1/eval-2']:8.2f}x  target >= "
              f"{TARGET_SPEEDUP:g}x  {verdict(r['eval-1/eval-2'] >= TARGET_SPEEDUP)}"
              f"   (runner / eval-2: {r['runner/eval-2']:.2f}x)")
        print(f"    control: pure-Python work, 1 worker / split over 2 workers "
              f"{r['ctrl-1/ctrl-2']:.2f}x  (what 2 processes could gain on this machine now; "
              f"load average {r['load'][0][0]:.2f} before, {r['load'][1][0]:.2f} after)")
        if clean:
            c = r["eval-1/eval-2 clean"]
            print(f"    cosim(1) / cosim(2) in the {len(clean)} of {rounds} rounds whose control "
                  f"reached {CLEAN_CONTROL:g}x: {c:.2f}x  {verdict(c >= TARGET_SPEEDUP)}")
        else:
            print(f"    no round's control reached {CLEAN_CONTROL:g}x: the machine never had two "
                  "free cores during this case")
        if r["ctrl-1/ctrl-2"] < TARGET_SPEEDUP:
            print("    note: the control itself falls short of the speed-up target: other work "
                  "held a core, so the 2-worker figure says more about the machine than cosim")

        if profile:
            for label, fn in (("bare", methods["bare"][0]), ("runner", methods["runner"][0])):
                profiler = cProfile.Profile()
                profiler.enable()
                fn()
                profiler.disable()
                stream = io.StringIO()
                pstats.Stats(profiler, stream=stream).sort_stats("tottime").print_stats(14)
                print(f"\n  profile of one {label} batch (by own time):")
                print("\n".join("    " + line for line in stream.getvalue().splitlines()[:40]))
        return result
    finally:
        ex1.shutdown()
        ex2.shutdown()
        runner.close()
        bare.close()


# -- (c) the command: evaluate_shapers (cosim evaluate's pipeline) against bare loops -----------


def bare_with_window(bare: Bare, shaper: Shaper, samples, windows) -> float:
    """Seconds for the bare loop over ``samples``: each run to T, then, where ``windows`` gives
    one, on over the sample's window with one doStep and one getReal of the states and output
    per communication point (the co-simulated work of cosim's window)."""
    case, fmu = bare.case, bare.fmu
    stop = case.stop_time
    points = [t for t in shaper.times if 0.0 < t < stop] + [stop]
    levels = np.cumsum(shaper.amplitudes)
    r = [case.initial + (case.final - case.initial)
         * levels[np.searchsorted(shaper.times, p, side="right") - 1] for p in [0.0] + points[:-1]]
    base_vrs = [bare.vr[n] for n in case.base]
    read = bare.state_vrs + [bare.vr["y"]]
    start = time.perf_counter()
    for j, sample in enumerate(samples):
        fmu.reset()
        fmu.setupExperiment(tolerance=bare.tolerance, startTime=0.0)
        fmu.setReal(base_vrs + [bare.vr[k] for k in sample] + [bare.input_vr],
                    list(case.base.values()) + list(sample.values()) + [case.initial])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        t = 0.0
        for point, level in zip(points, r):
            fmu.setReal([bare.input_vr], [float(level)])
            fmu.doStep(t, point - t)
            t = point
        fmu.getReal(read)
        if windows is not None:
            w = windows[j]
            h = w.duration / w.intervals
            for _ in range(w.intervals):
                fmu.doStep(t, h)
                t += h
                fmu.getReal(read)
    return time.perf_counter() - start


def bench_command(case: Case, count: int, rounds: int) -> dict:
    """``evaluate_shapers`` of the case's shaper over ``count`` validation samples on one worker
    (what ``cosim evaluate SPEC SHAPER --samples N --workers 1`` runs, session and worker start
    included), with and without the residual, against the bare loop doing the same runs (to T,
    and to T and over each sample's window), in interleaved rounds."""
    import inspect

    from cosim.robust.sampling import validation_samples
    from cosim.spec.reader import load_spec
    from cosim.study.evaluate import evaluate_shapers
    from cosim.study.session import Session

    spec = load_spec(case.spec_path)
    samples = validation_samples(spec, count)
    points = [dict(zip(samples.names, map(float, row))) for row in samples.values]
    with Session(spec, 1, need_modes=False) as session:  # the windows, to give the bare loop
        windows = session.windows(samples)
    has_option = "residual" in inspect.signature(evaluate_shapers).parameters
    bare = Bare(case)
    labelled = [(str(case.shaper_file), case.shaper)]
    times: dict[str, list[float]] = {}
    try:
        methods = ["bare to T", "bare with window", "cosim", "cosim --no-residual"]
        for r in range(rounds):
            for name in methods[r % 4:] + methods[:r % 4]:
                if name == "bare to T":
                    elapsed = bare_with_window(bare, case.shaper, points, None)
                elif name == "bare with window":
                    elapsed = bare_with_window(bare, case.shaper, points, windows)
                else:
                    if name.endswith("residual") and not has_option:
                        continue
                    extra = {"residual": False} if name.endswith("residual") else {}
                    start = time.perf_counter()
                    evaluate_shapers(spec, labelled, count, workers=1, **extra)
                    elapsed = time.perf_counter() - start
                times.setdefault(name, []).append(elapsed)
    finally:
        bare.close()
    ms = {k: 1e3 * statistics.median(v) / count for k, v in times.items()}
    row = {"case": case.name, "count": count, "per_sample_ms": ms,
           "cosim/bare with window": statistics.median(
               a / b for a, b in zip(times["cosim"], times["bare with window"]))}
    if "cosim --no-residual" in times:
        row["no-residual/bare to T"] = statistics.median(
            a / b for a, b in zip(times["cosim --no-residual"], times["bare to T"]))
    print(f"  {case.name}: {count} samples, per sample " + ", ".join(
        f"{k} {v:.3f} ms" for k, v in ms.items()))
    print(f"    cosim / bare with window {row['cosim/bare with window']:.2f}x "
          f"[{verdict(row['cosim/bare with window'] <= TARGET_BARE)}]"
          + (f"; --no-residual / bare to T {row['no-residual/bare to T']:.2f}x "
             f"[{verdict(row['no-residual/bare to T'] <= TARGET_BARE)}]"
             if "no-residual/bare to T" in row else "; (no --no-residual in this tree)"))
    return row


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="2 rounds of 10 candidates")
    parser.add_argument("--rounds", type=int, help="timing rounds (default 9, quick 2)")
    parser.add_argument("--candidates", type=int, help="shapers per call (default 50, quick 10)")
    parser.add_argument("--profile", action="store_true", help="cProfile one bare and one runner batch")
    parser.add_argument("--case", choices=[c[0] for c in CASES], action="append")
    parser.add_argument("--command", type=int, metavar="N", help="instead: cosim evaluate's "
                        "pipeline over N samples against bare loops with the same work")
    options = parser.parse_args(argv)
    if options.command:
        print(f"bench/evaluate.py --command {options.command}: {os.popen('uptime').read().strip()}")
        for name, spec, shaper in CASES:
            if not options.case or name in options.case:
                bench_command(Case(name, spec, shaper, 1), options.command, options.rounds or 3)
        print(f"  {os.popen('uptime').read().strip()}")
        return 0
    rounds = options.rounds or (2 if options.quick else 9)
    candidates = options.candidates or (10 if options.quick else 50)
    import platform

    import fmpy

    print(f"bench/evaluate.py: python {platform.python_version()}, fmpy {fmpy.__version__}, "
          f"{__import__('os').cpu_count()} CPUs, {rounds} rounds, {candidates} candidates")
    results = []
    for name, spec, shaper in CASES:
        if options.case and name not in options.case:
            continue
        results.append(bench_case(Case(name, spec, shaper, candidates), rounds, options.profile))
    print("\nsummary")
    print(f"  {'plant':11s} {'naive ms':>9s} {'bare ms':>8s} {'runner':>8s} {'eval-1':>8s} "
          f"{'eval-2':>8s} | {'naive/c1':>9s} {'c1/bare':>8s} {'c1/c2':>6s} {'ctrl':>6s}")
    for r in results:
        p = r["per_run_ms"]
        print(f"  {r['case']:11s} {p['naive']:9.3f} {p['bare']:8.4f} {p['runner']:8.4f} "
              f"{p['eval-1']:8.4f} {p['eval-2']:8.4f} | {r['naive/eval-1']:8.1f}x "
              f"{r['eval-1/bare']:7.2f}x {r['eval-1/eval-2']:5.2f}x {r['ctrl-1/ctrl-2']:5.2f}x  "
              f"[{verdict(r['naive/eval-1'] >= TARGET_NAIVE)}, "
              f"{verdict(r['eval-1/bare'] <= TARGET_BARE)}, "
              f"{verdict(r['eval-1/eval-2'] >= TARGET_SPEEDUP)}]"
              + ("" if r["agree"] else "  (methods DISAGREE)"))
        c = r["eval-1/eval-2 clean"]
        print(f"  {'':11s} 2-worker speed-up in the {r['clean_rounds']}/{r['rounds']} rounds with "
              f"two free cores (control >= {CLEAN_CONTROL:g}x): "
              + (f"{c:.2f}x [{verdict(c >= TARGET_SPEEDUP)}]" if c is not None else "none"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
