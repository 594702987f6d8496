"""Start-up of the command line, side by side: a bare interpreter, ``cosim --help``,
``cosim info`` and ``cosim evaluate`` on 4 samples (the oscillator, the paper's modal shaper),
each a fresh process, in interleaved rounds; wall and CPU seconds (the process and its
children), medians over rounds.

``--against DIR`` times the same commands of another checkout of cosim (its folder put first on
PYTHONPATH) in the same rounds, for a before/after comparison on the same machine at the same
moment. Targets: ``cosim --help`` < 0.5 s, ``cosim evaluate`` on 4 samples < 3 s wall on an idle
machine. It measures; it does not gate (exit status 0 either way).

    python bench/startup.py [--rounds N] [--against DIR]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FMU = ROOT / "fmus/ThreeMassOscillator.fmu"
SPEC = ROOT / "specs/oscillator.toml"
SHAPER = ROOT / "specs/paper/table1-modal.toml"
COMMANDS = [
    ("python -c pass", ["-c", "pass"]),
    ("cosim --help", ["-m", "cosim.cli", "--help"]),
    ("cosim info", ["-m", "cosim.cli", "info", str(FMU)]),
    ("cosim evaluate (4 samples)", ["-m", "cosim.cli", "evaluate", str(SPEC), str(SHAPER),
                                    "--samples", "4"]),
    ("cosim evaluate --no-residual", ["-m", "cosim.cli", "evaluate", str(SPEC), str(SHAPER),
                                      "--samples", "4", "--no-residual"]),
]
TARGETS = {"cosim --help": 0.5, "cosim evaluate (4 samples)": 3.0}


def timed(args: list[str], tree: Path) -> tuple[float, float, int]:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run([sys.executable, *args], cwd=tree, env=env, capture_output=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, done.returncode


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--against", type=Path, help="another checkout of cosim to time beside")
    options = parser.parse_args(argv)
    trees = [("this", ROOT)] + ([("against", options.against.resolve())] if options.against else [])
    print(f"uptime: {os.popen('uptime').read().strip()}")
    found: dict[tuple[str, str], list[tuple[float, float]]] = {}
    for r in range(options.rounds):
        order = [(t, c) for t in trees for c in COMMANDS]
        order = order[r % len(order):] + order[:r % len(order)]
        for (tree_name, tree), (name, args) in order:
            wall, cpu, status = timed(args, tree)
            if status not in (0, 2) or (status == 2 and tree_name == "this"):
                print(f"  {tree_name}: {name} exited {status}")
            found.setdefault((tree_name, name), []).append((wall, cpu))
    print(f"uptime: {os.popen('uptime').read().strip()}")
    print(f"{'command':<30} " + "  ".join(f"{t + ' wall':>12} {t + ' CPU':>12}" for t, _ in trees)
          + ("  wall ratio" if len(trees) > 1 else ""))
    for name, _ in COMMANDS:
        cells, walls = [], []
        for tree_name, _ in trees:
            rows = found[(tree_name, name)]
            wall = statistics.median(w for w, _ in rows)
            cpu = statistics.median(c for _, c in rows)
            walls.append(wall)
            cells.append(f"{wall:>10.3f} s {cpu:>10.3f} s")
        line = f"{name:<30} " + "  ".join(cells)
        if len(trees) > 1:
            line += f"  {walls[1] / walls[0]:>8.2f}x"
        if name in TARGETS:
            line += f"   target < {TARGETS[name]} s: {'met' if walls[0] < TARGETS[name] else 'MISSED'}"
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
