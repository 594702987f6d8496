"""`cosim design` end to end on both bundled specs: wall time, peak memory, co-simulations
(targets: the crane within 10 s and the oscillator within 5 s wall on two idle cores, peak
memory under 500 MB).

Each design runs as a subprocess into a temporary folder with the spec's default settings. Peak
memory is measured two ways:

  * sampled: psutil polls the process tree every 50 ms: the peak resident set of the main
    process, of the largest single worker, and of the whole tree (sum at one instant; shared
    library pages count once per process), and twice a second the tree's unique set size (USS:
    pages only that process has), a fairer total;
  * kernel: ru_maxrss of RUSAGE_CHILDREN, the peak of the largest process of the tree (each run
    is wrapped in its own intermediate process so the figure is the run's own).

It measures; it does not gate: the exit status is 0 even when a target is MISSED.

    python bench/design.py [--quick] [--spec SPEC ...] [--keep DIR]
    python bench/design.py --against TREE [--rounds N] [--spec SPEC ...]

``--against TREE`` runs each spec with the cosim source tree TREE (PYTHONPATH; e.g. a git
worktree of an earlier commit) and with this one, alternating, and prints both wall times and
each method's worst validation cost and residual with the change (no worse than 0.5 %).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SPECS = [ROOT / "specs/oscillator.toml", ROOT / "specs/crane.toml"]
TARGET_WALL = 120.0  # s, a spec without a target of its own
TARGETS = {"crane": 10.0, "oscillator": 5.0}  # s on two idle cores, the bundled specs
QUALITY = 0.005  # each method's worst validation cost and residual: no more than 0.5 % above
TARGET_MEMORY = 500.0  # MB
MB = 1024 * 1024


def cosim_command() -> list[str]:
    script = Path(sys.executable).with_name("cosim")
    if script.is_file():
        return [str(script)]
    return [sys.executable, "-m", "cosim.cli"]


def quick_spec(spec: Path, folder: Path) -> Path:
    """A cheaper copy of ``spec`` for --quick: 2 starts, 30 iterations, one method; paths made
    absolute."""
    import tomllib

    import tomli_w

    document = tomllib.loads(spec.read_text())
    document["plant"]["fmu"] = str((spec.parent / document["plant"]["fmu"]).resolve())
    design = document["design"]
    design["starts"] = 2
    design["max_iterations"] = 30
    design["methods"] = design["methods"][:1]
    design["baselines"] = [str((spec.parent / b).resolve()) for b in design.get("baselines", [])]
    path = folder / f"quick-{spec.name}"
    path.write_text(tomli_w.dumps(document))
    return path


def kind_of(cmdline: list[str]) -> str:
    text = " ".join(cmdline)
    if "resource_tracker" in text:
        return "resource tracker"
    if "spawn_main" in text:
        return "worker"
    return (cmdline[0] if cmdline else "?").rsplit("/", 1)[-1]


def run_one(spec: Path, out: Path) -> dict:
    """Run ``cosim design`` on ``spec`` as a child of this process and measure it."""
    try:
        import psutil
    except ImportError:
        psutil = None
    command = cosim_command() + ["design", str(spec), "--out", str(out)]
    system_before = psutil.cpu_times() if psutil is not None else None
    self_before = resource.getrusage(resource.RUSAGE_SELF)
    t0 = time.perf_counter()
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               cwd=str(ROOT))
    main_peak = worker_peak = tree_peak = tree_uss_peak = 0
    ticks = 0
    cpu_last: dict[int, float] = {}  # pid -> its CPU seconds at the last look
    windows = []  # (seconds, the tree's CPU seconds in them) every 0.5 s
    window_start, window_cpu = time.perf_counter(), 0.0
    per_pid: dict[int, int] = {}
    kinds: dict[int, str] = {}
    workers_seen = set()
    if psutil is not None:
        try:
            parent = psutil.Process(process.pid)
        except psutil.Error:
            parent = None
        while process.poll() is None and parent is not None:
            ticks += 1
            try:
                main = parent.memory_info().rss
                total = main
                children = parent.children(recursive=True)
                for child in children:
                    try:
                        rss = child.memory_info().rss
                    except psutil.Error:
                        continue
                    if child.pid not in workers_seen:
                        try:
                            kinds[child.pid] = kind_of(child.cmdline())
                        except psutil.Error:
                            kinds[child.pid] = "?"
                    workers_seen.add(child.pid)
                    per_pid[child.pid] = max(per_pid.get(child.pid, 0), rss)
                    worker_peak = max(worker_peak, rss)
                    total += rss
                main_peak = max(main_peak, main)
                tree_peak = max(tree_peak, total)
                for p in [parent, *children]:
                    try:
                        c = sum(p.cpu_times()[:2])
                    except psutil.Error:
                        continue
                    window_cpu += c - cpu_last.get(p.pid, c if p.pid in cpu_last else 0.0)
                    cpu_last[p.pid] = c
                now = time.perf_counter()
                if now - window_start >= 0.5:
                    windows.append((now - window_start, window_cpu))
                    window_start, window_cpu = now, 0.0
                if ticks % 10 == 0:  # unique set sizes (no shared pages counted twice), 2 Hz
                    uss = 0
                    for p in [parent, *children]:
                        try:
                            uss += p.memory_full_info().uss
                        except psutil.Error:
                            pass
                    tree_uss_peak = max(tree_uss_peak, uss)
            except psutil.Error:
                pass
            time.sleep(0.05)
    stdout, stderr = process.communicate()
    wall = time.perf_counter() - t0
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    others = None
    if system_before is not None:
        after = psutil.cpu_times()
        busy = sum(after[:3]) - sum(system_before[:3])  # user, nice, system, all processes
        me = resource.getrusage(resource.RUSAGE_SELF)
        mine = me.ru_utime + me.ru_stime - self_before.ru_utime - self_before.ru_stime
        others = max(0.0, busy - (usage.ru_utime + usage.ru_stime) - mine)
    span = sum(w for w, _ in windows) or 1.0
    result = {
        "spec": str(spec),
        "status": process.returncode,
        "wall_seconds": wall,
        "kernel_peak_mb": usage.ru_maxrss / 1024,  # KiB on Linux
        "cpu_seconds": usage.ru_utime + usage.ru_stime,
        "others_cpu_seconds": others,
        # share of the run in which cosim's processes kept at least 1.5 cores busy
        "two_core_share": sum(w for w, c in windows if c >= 1.5 * w) / span,
        "one_core_or_less_share": sum(w for w, c in windows if c <= 1.1 * w) / span,
        "sampled": psutil is not None,
        "main_peak_mb": main_peak / MB,
        "worker_peak_mb": worker_peak / MB,
        "tree_peak_mb": tree_peak / MB,
        "tree_uss_peak_mb": tree_uss_peak / MB,
        "processes_seen": len(workers_seen),
        "children": sorted(([kinds.get(pid, "?"), round(peak / MB)] for pid, peak in per_pid.items()),
                           key=lambda c: -c[1]),
        "stderr_tail": stderr.decode(errors="replace")[-2000:],
    }
    results = out / "results.json"
    if results.is_file():
        data = json.loads(results.read_text())
        result["co_simulations"] = data.get("co_simulations")
        result["elapsed_seconds"] = data.get("elapsed_seconds")
        result["designs"] = {m: {"worst_cost": d.get("worst_cost"),
                                 "co_simulations": d.get("co_simulations"),
                                 "success": d.get("success")}
                             for m, d in data.get("designs", {}).items()}
        result["files"] = sorted(p.name for p in out.iterdir())
        result["validation"] = {
            s["method"]: {"cost": s["validation"]["costs"].get(s["method"], {}).get("max")
                          if s["method"] != "direct" else s["validation"]["residual"]["max"],
                          "residual": s["validation"]["residual"]["max"]}
            for s in data.get("shapers", []) if s.get("role") == "designed"}
    return result


def target(spec: Path) -> float:
    return TARGETS.get(spec.stem, TARGET_WALL)


def measured(spec: Path, out: Path, tree: str | None) -> dict | None:
    """One ``cosim design`` of ``spec`` in the measuring wrapper; ``tree``: a cosim source tree
    to import instead (PYTHONPATH), for a before/after comparison in the same run."""
    env = dict(os.environ)
    if tree:
        env["PYTHONPATH"] = tree
    wrapper = subprocess.run([sys.executable, __file__, "--one", str(spec), str(out)],
                             capture_output=True, text=True, cwd=str(tree or ROOT), env=env)
    if wrapper.returncode != 0:
        print(f"  the measuring wrapper failed:\n{wrapper.stderr}")
        return None
    return json.loads(wrapper.stdout.strip().splitlines()[-1])


def compare(spec: Path, runs: dict[str, list[dict]]) -> None:
    """Wall time and each method's worst validation cost and residual, before and after."""
    import statistics

    before, after = runs["before"], runs["after"]
    wall_b = statistics.median(r["wall_seconds"] for r in before)
    wall_a = statistics.median(r["wall_seconds"] for r in after)
    print(f"  {spec.stem}: wall before {wall_b:.1f} s, after {wall_a:.1f} s "
          f"(after/before {wall_a / wall_b:.3f}; target {target(spec):g} s "
          f"{verdict(wall_a <= target(spec))}); co-simulations {before[0].get('co_simulations')}"
          f" -> {after[0].get('co_simulations')}")
    for method, b in (before[0].get("validation") or {}).items():
        a = after[0].get("validation", {}).get(method)
        if not a:
            continue
        for what in ("cost", "residual"):
            change = a[what] / b[what] - 1.0
            print(f"    {method:14s} worst {what:8s} before {b[what]:.7g}  after {a[what]:.7g}  "
                  f"{100 * change:+.3f} %  [{verdict(change <= QUALITY)}]")


def verdict(ok: bool) -> str:
    return "met" if ok else "MISSED"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true",
                        help="a cheap copy of each spec (2 starts, 30 iterations, one method)")
    parser.add_argument("--spec", action="append", help="spec file(s) (default: both bundled)")
    parser.add_argument("--keep", metavar="DIR", help="keep the outputs in DIR")
    parser.add_argument("--one", nargs=2, metavar=("SPEC", "OUT"), help=argparse.SUPPRESS)
    parser.add_argument("--against", metavar="TREE",
                        help="also run the cosim source tree TREE (e.g. a worktree of an earlier "
                             "commit), alternating with this one, and compare wall times and "
                             "worst validation costs and residuals")
    parser.add_argument("--rounds", type=int, default=1, help="runs of each tree (--against)")
    options = parser.parse_args(argv)

    if options.one:  # the intermediate process: one run, its own RUSAGE_CHILDREN
        print(json.dumps(run_one(Path(options.one[0]), Path(options.one[1]))))
        return 0

    import fmpy

    specs = [Path(s).resolve() for s in options.spec] if options.spec else SPECS
    print(f"bench/design.py: python {platform.python_version()}, fmpy {fmpy.__version__}, "
          f"{os.cpu_count()} CPUs{', QUICK (reduced specs)' if options.quick else ''}")
    temporary = Path(tempfile.mkdtemp(prefix="bench-design-"))
    results = []
    if options.against:
        try:
            for spec in specs:
                runs: dict[str, list[dict]] = {"before": [], "after": []}
                for r in range(options.rounds):
                    order = [("before", options.against), ("after", None)]
                    for name, tree in (order if r % 2 == 0 else order[::-1]):
                        found = measured(spec, temporary / f"{spec.stem}-{name}-{r}", tree)
                        if found is not None and found["status"] == 0:
                            runs[name].append(found)
                        else:
                            print(f"  {name}: cosim design failed"
                                  + (f":\n{found['stderr_tail']}" if found else ""))
                if runs["before"] and runs["after"]:
                    compare(spec, runs)
        finally:
            shutil.rmtree(temporary, ignore_errors=True)
        return 0
    try:
        for spec in specs:
            run_spec = quick_spec(spec, temporary) if options.quick else spec
            out = (Path(options.keep) if options.keep else temporary) / f"out-{spec.stem}"
            print(f"\n== cosim design {spec.relative_to(ROOT) if spec.is_relative_to(ROOT) else spec}"
                  f" --out {out}", flush=True)
            wrapper = subprocess.run([sys.executable, __file__, "--one", str(run_spec), str(out)],
                                     capture_output=True, text=True, cwd=str(ROOT))
            if wrapper.returncode != 0:
                print(f"  the measuring wrapper failed:\n{wrapper.stderr}")
                continue
            r = json.loads(wrapper.stdout.strip().splitlines()[-1])
            results.append((spec, r))
            if r["status"] != 0:
                print(f"  MISSED: cosim design exited with status {r['status']}:\n"
                      + "\n".join("    " + line for line in r["stderr_tail"].splitlines()[-15:]))
            peak = max(r["kernel_peak_mb"], r["main_peak_mb"], r["worker_peak_mb"])
            print(f"  exit status          {r['status']}")
            print(f"  wall                 {r['wall_seconds']:8.1f} s   (results.json "
                  f"elapsed_seconds {r.get('elapsed_seconds') or float('nan'):.1f} s)  target <= "
                  f"{target(spec):g} s  {verdict(r['wall_seconds'] <= target(spec))}")
            print(f"  CPU (user+sys, tree) {r['cpu_seconds']:8.1f} s   "
                  f"(CPU/wall {r['cpu_seconds'] / r['wall_seconds']:.2f}; >= 1.5 cores busy "
                  f"{r['two_core_share']:.0%} of the time, <= 1.1 cores "
                  f"{r['one_core_or_less_share']:.0%})")
            if r.get("others_cpu_seconds") is not None:
                print(f"  other processes      {r['others_cpu_seconds']:8.1f} CPU s meanwhile "
                      f"({r['others_cpu_seconds'] / r['wall_seconds']:.2f} cores on average: "
                      "other people's jobs on this shared machine)")
            print(f"  co-simulations       {r.get('co_simulations')}   "
                  f"({(r.get('co_simulations') or 0) / r['wall_seconds']:.0f} per wall second)")
            for method, d in (r.get("designs") or {}).items():
                print(f"    {method:14s} worst cost {d['worst_cost']:.4g}  "
                      f"co-simulations {d['co_simulations']}  success {d['success']}")
            if r["sampled"]:
                print(f"  peak RSS sampled     main {r['main_peak_mb']:.0f} MB, largest worker "
                      f"{r['worker_peak_mb']:.0f} MB, whole tree {r['tree_peak_mb']:.0f} MB RSS, "
                      f"{r['tree_uss_peak_mb']:.0f} MB unique (USS, shared pages once)")
                print(f"  child processes      {r['processes_seen']}: " + ", ".join(
                    f"{kind} {mb} MB" for kind, mb in r["children"]))
            print(f"  peak RSS kernel      {r['kernel_peak_mb']:.0f} MB (largest process, "
                  f"ru_maxrss)")
            print(f"  peak memory          {peak:.0f} MB per process  target < {TARGET_MEMORY:g} MB"
                  f"  {verdict(peak < TARGET_MEMORY)}"
                  + (f"; whole tree {r['tree_uss_peak_mb']:.0f} MB USS "
                     f"{verdict(r['tree_uss_peak_mb'] < TARGET_MEMORY)} ({r['tree_peak_mb']:.0f} MB "
                     f"as a plain sum of RSS, {verdict(r['tree_peak_mb'] < TARGET_MEMORY)})"
                     if r["sampled"] else ""))
    finally:
        shutil.rmtree(temporary, ignore_errors=True)
    print("\nsummary")
    for spec, r in results:
        peak = max(r["kernel_peak_mb"], r["main_peak_mb"], r["worker_peak_mb"])
        print(f"  {spec.stem:11s} status {r['status']}  wall {r['wall_seconds']:6.1f} s "
              f"[{verdict(r['wall_seconds'] <= target(spec))}]  peak {peak:4.0f} MB/process "
              f"[{verdict(peak < TARGET_MEMORY)}], tree {r['tree_uss_peak_mb']:4.0f} MB USS "
              f"[{verdict(r['tree_uss_peak_mb'] < TARGET_MEMORY)}] / {r['tree_peak_mb']:4.0f} MB "
              f"RSS sum [{verdict(r['tree_peak_mb'] < TARGET_MEMORY)}]"
              f"  co-simulations {r.get('co_simulations')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
