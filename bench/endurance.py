"""Endurance: many consecutive runs on ONE Plant of each bundled FMU with the
resident memory growing by less than 50 MB, and no temporary folder of cosim's left behind.

  1. 10,000 shaped runs (the paper's modal shaper, and perturbed copies, over the spec's
     uncertain parameter) on one Plant per FMU, resident memory (/proc/self/statm) sampled every
     1,000 runs; then 2,000 run_family calls (a base and its finite-difference neighbours, as the
     optimizer makes them) on the same Plant, sampled every 200 calls.
  2. No per-process extraction folder (/tmp/cosim-fmu-*) is left after plant.close(), nor after
     a subprocess that opens a Plant exits normally, exits with an error (raises after
     opening), and is interrupted with SIGINT (and, for information, SIGTERM); the FMU's
     shared copy in /tmp/cosim-fmus-<uid>/ is kept for the next process by design.

It measures; it does not gate: the exit status is 0 even when a target is MISSED.

    python bench/endurance.py [--quick] [--runs N] [--families N]
"""

from __future__ import annotations

import argparse
import gc
import os
import platform
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cosim.fmi.plant import Plant  # noqa: E402
from cosim.shapers.filter import Shaper, read_shaper  # noqa: E402

CASES = [
    ("oscillator", ROOT / "specs/oscillator.toml", ROOT / "specs/paper/table1-modal.toml"),
    ("crane", ROOT / "specs/crane.toml", ROOT / "specs/paper/table3-modal.toml"),
]
TARGET_GROWTH_MB = 50.0
MB = 1024 * 1024
PAGE = os.sysconf("SC_PAGE_SIZE")


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * PAGE / MB


def verdict(ok: bool) -> str:
    return "met" if ok else "MISSED"


def load(spec_path: Path, shaper_path: Path):
    spec = tomllib.loads(spec_path.read_text())
    fmu = (spec_path.parent / spec["plant"]["fmu"]).resolve()
    base = {k: float(v) for k, v in spec.get("parameters", {}).items()}
    (name, table), = spec["uncertainty"]["parameters"].items()
    low, high = table["range"]
    samples = [float(v) for v in np.linspace(low, high, int(spec["uncertainty"]["samples"]))]
    return fmu, base, name, samples, float(spec["manoeuvre"]["final_time"]), read_shaper(shaper_path)


def perturbed(shaper: Shaper, n: int, seed: int) -> list[Shaper]:
    rng = np.random.default_rng(seed)
    times, amplitudes = np.array(shaper.times), np.array(shaper.amplitudes)
    out = [shaper]
    for _ in range(n - 1):
        t = times.copy()
        t[1:-1] += rng.uniform(-0.02, 0.02, len(t) - 2) * (times[-1] - times[0])
        a = amplitudes * rng.uniform(0.9, 1.1, len(amplitudes))
        out.append(Shaper(tuple(a / a.sum()), tuple(np.sort(t))))
    return out


def neighbours(shaper: Shaper, h: float = 1e-6) -> list[Shaper]:
    """Forward finite-difference neighbours: each amplitude and each inner time moved by h."""
    out = []
    for i in range(len(shaper.amplitudes)):
        a = list(shaper.amplitudes)
        a[i] += h
        out.append(Shaper(tuple(a), shaper.times))
    for i in range(1, len(shaper.times) - 1):
        t = list(shaper.times)
        t[i] += h
        out.append(Shaper(shaper.amplitudes, tuple(t)))
    return out


def growth_line(label: str, samples: list[tuple[int, float]], start: float) -> tuple[float, str]:
    end = samples[-1][1]
    growth = end - start
    counts = np.array([c for c, _ in samples], dtype=float)
    values = np.array([v for _, v in samples])
    slope = np.polyfit(counts, values, 1)[0] if len(samples) > 2 else float("nan")
    # the trend after the first sample (caches and allocator pools fill during the first block)
    later = np.polyfit(counts[1:], values[1:], 1)[0] if len(samples) > 3 else float("nan")
    text = (f"  {label}: RSS {start:.1f} MB before, {end:.1f} MB after, growth {growth:+.2f} MB "
            f"(target < {TARGET_GROWTH_MB:g} MB: {verdict(growth < TARGET_GROWTH_MB)}); "
            f"trend {slope * 1000:+.3f} MB per 1000, after the first sample "
            f"{later * 1000:+.3f} MB per 1000")
    return growth, text


def endurance(name: str, spec: Path, shaper_path: Path, runs: int, families: int) -> dict:
    fmu, base, uncertain, samples, stop, shaper = load(spec, shaper_path)
    shapers = perturbed(shaper, 50, seed=2)
    print(f"\n== {name}: {fmu.name}, {runs} shaped runs then {families} run_family calls "
          f"({len(neighbours(shaper))} neighbours each) on one Plant", flush=True)
    gc.collect()
    before_open = rss_mb()
    plant = Plant(fmu)
    directory = plant._directory
    plant.set_parameters(base)
    start = rss_mb()
    trace = []
    t0 = time.perf_counter()
    every = max(1, runs // 10)
    for i in range(runs):
        plant.set_parameters({uncertain: samples[i % len(samples)]})
        result = plant.run(shapers[i % len(shapers)], stop_time=stop)
        if (i + 1) % every == 0:
            trace.append((i + 1, rss_mb()))
    run_seconds = time.perf_counter() - t0
    print(f"  RSS every {every} runs (MB): {' '.join(f'{v:.1f}' for _, v in trace)}")
    run_growth, text = growth_line(f"{runs} runs", trace, start)
    print(text + f"; {run_seconds / runs * 1e3:.3f} ms per run")
    final_state = dict(result.states)

    family_start = rss_mb()
    family_trace = []
    every_family = max(1, families // 10)
    t0 = time.perf_counter()
    for i in range(families):
        plant.set_parameters({uncertain: samples[i % len(samples)]})
        s = shapers[i % len(shapers)]
        plant.run_family(s, neighbours(s), stop)
        if (i + 1) % every_family == 0:
            family_trace.append((i + 1, rss_mb()))
    family_seconds = time.perf_counter() - t0
    trace_text = " ".join(f"{v:.1f}" for _, v in family_trace)
    print(f"  RSS every {every_family} run_family calls (MB): {trace_text}")
    family_growth, text = growth_line(f"{families} run_family calls", family_trace, family_start)
    print(text + f"; {family_seconds / families * 1e3:.3f} ms per call")
    total = family_trace[-1][1] - start
    print(f"  total growth over both, from the plant's opening: {total:+.2f} MB "
          f"({verdict(total < TARGET_GROWTH_MB)}); opening the plant itself took "
          f"{start - before_open:+.1f} MB")

    existed = directory.exists()
    plant.close()
    left = directory.exists() and not _shared(directory)
    print(f"  extraction folder {directory}: existed while open {existed}, after close "
          f"{'LEFT BEHIND: MISSED' if left else 'the shared copy, kept: met'}")
    return {"name": name, "run_growth": run_growth, "family_growth": family_growth,
            "total_growth": total, "left_after_close": left, "final_state": final_state,
            "ms_per_run": run_seconds / runs * 1e3,
            "ms_per_family": family_seconds / families * 1e3}


# -- temporary folders after a subprocess ends --------------------------------------------------

CHILD = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, {root!r})
    from cosim.fmi.plant import Plant
    from cosim.shapers.filter import Shaper
    mode = sys.argv[1]
    plant = Plant({fmu!r})
    print(plant._directory, flush=True)
    plant.run(Shaper.step(), stop_time=1.0)
    if mode == "error":
        raise RuntimeError("failing on purpose after opening the plant")
    if mode in ("sigint", "sigterm"):
        print("running", flush=True)
        while True:  # runs until the signal comes, as a design would
            plant.run(Shaper((0.5, 0.5), (0.0, 0.5)), stop_time=1.0)
    # mode "normal": the plant is not closed explicitly; the interpreter's exit must clean up
""")


def _shared(directory: Path) -> bool:
    """The machine's shared copy of an FMU (cosim.fmi.archive), which outlives every process."""
    return directory.parent.name.startswith("cosim-fmus-")


def child_case(mode: str, fmu: Path) -> dict:
    code = CHILD.format(root=str(ROOT), fmu=str(fmu))
    process = subprocess.Popen([sys.executable, "-c", code, mode], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    directory = Path(process.stdout.readline().strip())
    if mode in ("sigint", "sigterm"):
        process.stdout.readline()  # "running"
        time.sleep(0.3)
        process.send_signal(signal.SIGINT if mode == "sigint" else signal.SIGTERM)
    try:
        _, stderr = process.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        process.kill()
        _, stderr = process.communicate()
    left = (directory.exists() and not _shared(directory)
            if str(directory) not in ("", ".") else None)
    if left:
        shutil.rmtree(directory, ignore_errors=True)  # ours to clean: the child made it
    last = (stderr.strip().splitlines() or [""])[-1]
    return {"mode": mode, "status": process.returncode, "directory": str(directory),
            "left": left, "stderr_last": last}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="1,000 runs and 200 run_family calls")
    parser.add_argument("--runs", type=int, help="shaped runs per FMU (default 10000)")
    parser.add_argument("--families", type=int, help="run_family calls per FMU (default 2000)")
    options = parser.parse_args(argv)
    runs = options.runs or (1000 if options.quick else 10_000)
    families = options.families or (200 if options.quick else 2000)
    import fmpy

    print(f"bench/endurance.py: python {platform.python_version()}, fmpy {fmpy.__version__}, "
          f"{os.cpu_count()} CPUs, {runs} runs and {families} run_family calls per FMU")
    np.polyfit([0.0, 1.0, 2.0], [0.0, 1.0, 2.0], 1)  # load numpy.linalg (1.3 MB) before measuring
    temp = Path(tempfile.gettempdir())
    before = set(temp.glob("cosim-fmu-*"))
    results = [endurance(name, spec, shaper, runs, families) for name, spec, shaper in CASES]

    print("\n== temporary folders after a subprocess that opened a Plant ends")
    children = []
    for mode, what in (("normal", "exits normally (plant not closed)"),
                       ("error", "raises after opening"),
                       ("sigint", "is interrupted with SIGINT mid-runs"),
                       ("sigterm", "is ended with SIGTERM mid-runs (informational)")):
        c = child_case(mode, CASES[0][1].parent / "../fmus/ThreeMassOscillator.fmu")
        children.append(c)
        ok = c["left"] is False
        label = verdict(ok) if mode != "sigterm" else ("removed" if ok else "left behind")
        print(f"  {what:48s} exit status {c['status']:4d}  folder "
              f"{'removed' if ok else 'LEFT BEHIND'}  {label}"
              + (f"   (stderr: {c['stderr_last'][:90]})" if c["stderr_last"] else ""))
    after = set(temp.glob("cosim-fmu-*"))
    stray = sorted(after - before)
    print(f"  /tmp/cosim-fmu-* new since this benchmark started: {len(stray)}"
          + (f" ({', '.join(p.name for p in stray)}; other processes on this machine may "
             "have made them)" if stray else ""))

    print("\nsummary")
    for r in results:
        print(f"  {r['name']:11s} growth {r['run_growth']:+6.2f} MB over {runs} runs, "
              f"{r['family_growth']:+6.2f} MB over {families} run_family calls, total "
              f"{r['total_growth']:+6.2f} MB [{verdict(r['total_growth'] < TARGET_GROWTH_MB)}]; "
              f"folder after close: {'LEFT (MISSED)' if r['left_after_close'] else 'removed [met]'}")
    for c in children:
        if c["mode"] == "sigterm":
            print(f"  child {c['mode']:7s} status {c['status']}: folder "
                  f"{'removed' if c['left'] is False else 'left behind'} (informational: SIGTERM is "
                  "not among the brief's cases)")
        else:
            print(f"  child {c['mode']:7s} status {c['status']}: folder "
                  f"{'removed [met]' if c['left'] is False else 'LEFT BEHIND [MISSED]'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
