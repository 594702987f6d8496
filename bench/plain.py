"""A bare Model Exchange run in compiled code (cosim.control.plain) against the FMU's own
Co-Simulation, on the bundled FMUs with the loop compiled in.

For the oscillator (Table 1's modal shaper, k = 1) and the crane (Table 3's, ratio = 5), one
run to T of

  cs           the FMU's Co-Simulation (its own Dormand-Prince 5(4) inside fmi2DoStep)
  me-native    its Model Exchange through the compiled loop: the same pair and step control in
               C, calling the FMU binary's functions at every stage (what a plain plant runs
               through once cosim has chosen Model Exchange)
  me-cvode     its Model Exchange through fmpy's CVode called from Python (the path before)

in interleaved rounds (the order rotates), medians over rounds, and the ratio me-native / cs
against the target 1.5. The final states of me-native are checked against cs (the same
integrator: equal to rounding) and against me-cvode (to the integrator's tolerance) first.
Exits 0 either way.

    python bench/plain.py [--quick] [--rounds N]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cosim.control.plain import CompiledPlant  # noqa: E402
from cosim.fmi.plant import Plant  # noqa: E402
from cosim.shapers.filter import read_shaper  # noqa: E402

CASES = {
    "oscillator": ("ThreeMassOscillator.fmu", "table1-modal.toml", {"k": 1.0}, 12.0),
    "crane": ("DoublePendulumCrane.fmu", "table3-modal.toml", {"ratio": 5.0, "l2": 0.3}, None),
}
TARGET = 1.5


def per_run(function, repeat: int) -> float:
    start = time.perf_counter()
    for _ in range(repeat):
        function()
    return (time.perf_counter() - start) / repeat


def case(name: str, rounds: int, repeat: int) -> float:
    fmu, shaper_name, parameters, T = CASES[name]
    shaper = read_shaper(ROOT / "specs" / "paper" / shaper_name)
    T = T or shaper.final_time
    plants = {"cs": Plant(ROOT / "fmus" / fmu, interface="CoSimulation"),
              "me-native": CompiledPlant(ROOT / "fmus" / fmu, interface="ModelExchange"),
              "me-cvode": Plant(ROOT / "fmus" / fmu, interface="ModelExchange")}
    for plant in plants.values():
        plant.set_parameters(parameters)
    ends = {k: p.run(shaper, T) for k, p in plants.items()}
    assert plants["me-native"].compiled(), "the compiled loop is unavailable"
    states = list(ends["cs"].states)
    for other in ("cs", "me-cvode"):
        gap = max(abs(ends["me-native"][n] - ends[other][n]) for n in states)
        print(f"{name}: final states me-native vs {other}: max |difference| {gap:.2e}")
    times = {k: [] for k in plants}
    order = list(plants)
    for _ in range(rounds):
        order = order[1:] + order[:1]
        for k in order:
            n = max(1, repeat // 10) if k == "me-cvode" else repeat
            times[k].append(per_run(lambda p=plants[k]: p.run(shaper, T), n))
    medians = {k: statistics.median(v) for k, v in times.items()}
    for k, v in medians.items():
        print(f"{name}: {k:10s} {1e3 * v:8.3f} ms per run  ({v / medians['cs']:.2f}x cs)")
    ratio = medians["me-native"] / medians["cs"]
    print(f"{name}: me-native / cs = {ratio:.2f} (target <= {TARGET}): "
          f"{'met' if ratio <= TARGET else 'MISSED'}")
    for plant in plants.values():
        plant.close()
    return ratio


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--rounds", type=int, default=None)
    args = parser.parse_args()
    rounds = args.rounds or (5 if args.quick else 15)
    repeat = 10 if args.quick else 40
    for name in CASES:
        case(name, rounds, repeat)


if __name__ == "__main__":
    main()
