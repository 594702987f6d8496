"""Evaluation cost per run with and without the settle window after T, side by side.

For each bundled plant (Table 1's modal shaper on the oscillator over its 9 design samples of k,
Table 3's modal shaper on the crane over its 9 samples of ratio) this times, in one process on
one cosim.evaluation.runner.Runner, in interleaved rounds (the order rotates each round):

  to T      every run ends at T (what evaluation cost before the window)
  window    every run continues over its sample's default settle window (three periods of the
            slowest mode; the fine output between communication points from the linearization)
  dense     the same window with every fine output point co-simulated (for scale only)

and reports the median per-run time of each, the simulated seconds per run, the cost per
simulated second, and the ratio of the window's cost per simulated second to that of the run to
T (target: at most 1.5, i.e. evaluation "as fast as now per unit of simulated time"). It also
reports the largest difference between the window's and the dense window's y - y_f (how much
the propagation between communication points costs in accuracy on the nonlinear crane). It
measures; it does not gate: the exit status is 0 even when the target is MISSED.

    python bench/settle.py [--rounds N] [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cosim.evaluation.runner import Job, Runner, RunSetup  # noqa: E402
from cosim.modes.model import settle_model  # noqa: E402
from cosim.run.settle import Window, window_for  # noqa: E402
from cosim.shapers.filter import read_shaper  # noqa: E402

CASES = [
    ("oscillator", ROOT / "specs/oscillator.toml", ROOT / "specs/paper/table1-modal.toml"),
    ("crane", ROOT / "specs/crane.toml", ROOT / "specs/paper/table3-modal.toml"),
]
TARGET_PER_SECOND = 1.5  # window cost per simulated second / to-T cost per simulated second


def case(name: str, spec_path: Path, shaper_path: Path):
    spec = tomllib.loads(spec_path.read_text())
    fmu = (spec_path.parent / spec["plant"]["fmu"]).resolve()
    base = {k: float(v) for k, v in spec.get("parameters", {}).items()}
    (uncertain, table), = spec["uncertainty"]["parameters"].items()
    low, high = table["range"]
    samples = [{uncertain: float(v)} for v in np.linspace(low, high, spec["uncertainty"]["samples"])]
    final = float(spec["manoeuvre"].get("final", 1.0))
    stop = float(spec["manoeuvre"]["final_time"])
    output = spec["plant"]["output"]
    runner = Runner(RunSetup.from_file(fmu, parameters=base, final=final), fmu)
    windows = [window_for(settle_model(runner.plant, {**base, **s}, output, final), output,
                          0.02 * abs(final)) for s in samples]
    dense = [Window(w.output, w.duration, w.step, w.intervals * w.points_per_interval, w.target,
                    w.band) for w in windows]
    shaper = read_shaper(shaper_path)
    return runner, samples, windows, dense, shaper, stop


def jobs(samples, shaper, stop, windows):
    return [Job({**s}, shaper.amplitudes, shaper.times, stop, w)
            for s, w in zip(samples, windows or [None] * len(samples))]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--quick", action="store_true", help="3 rounds")
    args = parser.parse_args(argv)
    rounds = 3 if args.quick else args.rounds
    for name, spec_path, shaper_path in CASES:
        runner, samples, windows, dense, shaper, stop = case(name, spec_path, shaper_path)
        batches = {"to T": jobs(samples, shaper, stop, None),
                   "window": jobs(samples, shaper, stop, windows),
                   "dense": jobs(samples, shaper, stop, dense)}
        # the accuracy of the propagation between communication points, before any timing
        plant = runner.plant
        difference = 0.0
        for sample, w, d in zip(samples, windows, dense):
            plant.set_parameters(sample)
            fast = plant.run(shaper, stop_time=stop, final=runner.setup.final, window=w)
            slow = plant.run(shaper, stop_time=stop, final=runner.setup.final, window=d)
            difference = max(difference, float(np.max(np.abs(fast.residual.values
                                                              - slow.residual.values))))
        times = {label: [] for label in batches}
        order = list(batches)
        for r in range(rounds):
            for label in order[r % len(order):] + order[: r % len(order)]:
                repeat = 1 if label == "dense" else 10
                started = time.perf_counter()
                for _ in range(repeat):
                    runner.run(batches[label])
                times[label].append((time.perf_counter() - started)
                                    / (repeat * len(samples)))
        per_run = {label: statistics.median(v) for label, v in times.items()}
        simulated = {"to T": stop, "window": stop + np.mean([w.duration for w in windows]),
                     "dense": stop + np.mean([w.duration for w in windows])}
        print(f"{name}: {len(samples)} samples, {shaper_path.name}, T = {stop:g} s, "
              f"mean window {simulated['window'] - stop:.2f} s, "
              f"{windows[0].intervals} communication points per window, "
              f"{windows[0].intervals * windows[0].points_per_interval + 1} output points")
        print(f"  {'':<8} {'ms per run':>11} {'simulated s':>12} {'us per sim. s':>14}")
        for label in batches:
            print(f"  {label:<8} {1e3 * per_run[label]:>11.3f} {simulated[label]:>12.2f} "
                  f"{1e6 * per_run[label] / simulated[label]:>14.2f}")
        ratio = (per_run["window"] / simulated["window"]) / (per_run["to T"] / simulated["to T"])
        verdict = "met" if ratio <= TARGET_PER_SECOND else "MISSED"
        print(f"  window / to T per run: {per_run['window'] / per_run['to T']:.2f}x; per "
              f"simulated second: {ratio:.2f}x (target <= {TARGET_PER_SECOND}: {verdict})")
        print(f"  largest |window - dense| in y - y_f: {difference:.2e}")
        runner.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
