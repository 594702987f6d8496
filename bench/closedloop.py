"""The cost of a loop cosim closes around a bare plant, side by side with the loop compiled into
an FMU.

For each bundled bare plant with the paper's gains and the paper's modal shaper (Table 1 on the
oscillator at k = 1, Table 3 on the crane at ratio = 5), this times one run to T of

  compiled     the FMU with the PD compiled in, through Co-Simulation (cosim.fmi.plant.Plant.run)
  me-native    the bare plant closed through Model Exchange in compiled code (cosim.control.native:
               a Dormand-Prince loop in C calling the FMU binary's own functions)
  me-python    the same loop in Python: scipy's RK45 (the same Dormand-Prince pair) over a
               right-hand side of a few fmpy calls per evaluation
  cs-native    the bare plant's Co-Simulation, the loop closed at communication points of
               1/50 of the fastest mode's period, in C
  cs-python    the same coupling loop in Python (the same FMU calls, through fmpy)

in interleaved rounds (the order rotates each round), and reports medians over rounds of each
method's time per run and per communication step, and the ratios to the compiled-in run
against the targets: a Model Exchange loop at most 3x the compiled-in run; a Co-Simulation
coupling loop at most 3x the compiled-in run per communication step (the compiled-in run's
steps are the shaper's intervals). Before timing, the final states of every method are checked
against the compiled-in run.

Then the Co-Simulation couplings side by side (cosim.control.loop.COUPLINGS), at the default
step, in C: the held force (the coupling before), the extrapolated signals and the interpolated
predictor-corrector (what the bundled bare plants take): each one's coupling error at T against
the Model Exchange loop (largest state difference, relative to the move of 1), its order fitted
over the default step and two halvings (the crane's interpolated error sits on its FMU's
integrator tolerance there, so over 16, 8 and 4 times the step), and its cost per run as a ratio
to the held force's, in interleaved rounds. Targets: an error <= 1e-3 of the move at no more than
3x the held force's cost. Exits 0 either way.

numba is not measured: it is not a dependency, and a numba loop would need the FMU's functions
as ctypes pointers as well, with a JIT compile of about a second in every worker process where
the C loop is compiled once per machine and cached.

    python bench/closedloop.py [--quick] [--rounds N]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import cosim.control.loop as closedloop  # noqa: E402
from cosim.control.loop import ClosedLoop  # noqa: E402
from cosim.fmi.plant import Plant  # noqa: E402
from cosim.run.schedule import switch_points  # noqa: E402
from cosim.shapers.filter import read_shaper  # noqa: E402
from cosim.spec.reader import load_spec  # noqa: E402

CASES = {
    "oscillator": ("oscillator-plant.toml", "ThreeMassOscillator.fmu", "table1-modal.toml",
                   {"k": 1.0}),
    "crane": ("crane-plant.toml", "DoublePendulumCrane.fmu", "table3-modal.toml",
              {"ratio": 5.0, "l2": 0.3}),
}
TARGET = 3.0


def timed(function, repeat: int) -> float:
    """Seconds per call, the best of three batches of ``repeat`` calls."""
    best = float("inf")
    for _ in range(3):
        start = time.perf_counter()
        for _ in range(repeat):
            function()
        best = min(best, (time.perf_counter() - start) / repeat)
    return best


class Python:
    """Run a loop with the compiled library hidden (the Python fallback)."""

    def __init__(self, loop):
        self.loop = loop

    def run(self, *args):
        saved = closedloop.native_library
        closedloop.native_library = lambda: None
        try:
            return self.loop.run(*args)
        finally:
            closedloop.native_library = saved


def both_loops(spec, parameters) -> tuple[ClosedLoop, ClosedLoop]:
    """The spec's loop around its plant through Model Exchange and through Co-Simulation."""
    loops = tuple(ClosedLoop(Plant(spec.fmu, interface=kind), spec.controller, spec.energy,
                             owns=True) for kind in ("ModelExchange", "CoSimulation"))
    for loop in loops:
        loop.set_parameters(parameters)
    return loops


def case(name: str, rounds: int, quick: bool) -> None:
    spec_name, compiled_fmu, shaper_name, parameters = CASES[name]
    spec = load_spec(ROOT / "specs" / spec_name)
    shaper = read_shaper(ROOT / "specs" / "paper" / shaper_name)
    T = spec.final_time
    compiled = Plant(ROOT / "fmus" / compiled_fmu)
    compiled.set_parameters(parameters)
    me, cs = both_loops(spec, parameters)
    step = cs.step()
    cs.controller = dataclasses.replace(spec.controller, step=step)
    methods = {
        "compiled": lambda: compiled.run(shaper, T),
        "me-native": lambda: me.run(shaper, T),
        "me-python": lambda: Python(me).run(shaper, T),
        "cs-native": lambda: cs.run(shaper, T),
        "cs-python": lambda: Python(cs).run(shaper, T),
    }
    reference = methods["compiled"]()
    for label, method in methods.items():
        result = method()
        error = max(abs(result.states[n] - reference.states[n]) for n in compiled.states)
        print(f"  {name:<10} {label:<10} final states vs compiled-in: {error:.2e}")
    repeats = {"compiled": 200, "me-native": 200, "me-python": 1, "cs-native": 50, "cs-python": 1}
    if quick:
        repeats = {k: max(1, v // 10) for k, v in repeats.items()}
    times = {label: [] for label in methods}
    order = list(methods)
    for r in range(rounds):
        for label in order[r % len(order):] + order[: r % len(order)]:
            times[label].append(timed(methods[label], repeats[label]))
    median = {label: statistics.median(t) for label, t in times.items()}
    cs_steps = round(T / step) + len(switch_points(shaper, T))  # the grid and the switching times
    compiled_steps = len(switch_points(shaper, T))
    per_step = {"compiled": median["compiled"] / compiled_steps,
                "cs-native": median["cs-native"] / cs_steps,
                "cs-python": median["cs-python"] / cs_steps}
    print(f"  {name}: communication step of the CS loop {step:.4g} s (~{cs_steps} steps to "
          f"T = {T:g} s); the compiled-in run has {compiled_steps}")
    for label, value in median.items():
        extra = f", {per_step[label] * 1e6:8.2f} us per communication step" if label in per_step else ""
        print(f"  {name:<10} {label:<10} {value * 1e3:9.4f} ms per run, "
              f"{value / median['compiled']:7.2f}x compiled-in{extra}")
    for label, figure, target in (
        ("me-native", median["me-native"] / median["compiled"], "run"),
        ("cs-native", per_step["cs-native"] / per_step["compiled"], "communication step"),
    ):
        verdict = "met" if figure <= TARGET else "MISSED"
        print(f"  {name:<10} {label:<10} {figure:.2f}x the compiled-in cost per {target} "
              f"(target <= {TARGET:g}x): {verdict}")
    print(f"  {name:<10} Python right-hand side: me-python {median['me-python'] / median['me-native']:.0f}x "
          f"me-native; cs-python {median['cs-python'] / median['cs-native']:.0f}x cs-native")
    compiled.close()
    me.close()
    cs.close()


COUPLING_TARGETS = (1e-3, 3.0)  # error relative to the move, cost relative to the held force


def couplings(name: str, rounds: int, quick: bool) -> None:
    spec_name, _, shaper_name, parameters = CASES[name]
    spec = load_spec(ROOT / "specs" / spec_name)
    shaper = read_shaper(ROOT / "specs" / "paper" / shaper_name)
    T = spec.final_time
    me, cs = both_loops(spec, parameters)
    exact = me.run(shaper, T)
    step = cs.step()
    best = cs.coupling()

    def run(coupling: str, multiple: float = 1.0):
        cs.coupling_override = coupling
        cs.controller = dataclasses.replace(spec.controller, step=step * multiple)
        return cs.run(shaper, T)

    def error(coupling: str, multiple: float = 1.0) -> float:
        result = run(coupling, multiple)
        return max(abs(result.states[n] - exact.states[n]) for n in cs.plant.states)

    names = list(closedloop.COUPLINGS)
    errors, orders = {}, {}
    for coupling in names:
        errors[coupling] = error(coupling)
        multiples = ((16, 8, 4) if name == "crane" and coupling == "interpolated"
                     else (1, 1 / 2, 1 / 4))
        fitted = [error(coupling, m) for m in multiples]
        orders[coupling] = float(np.polyfit(np.log(multiples), np.log(fitted), 1)[0])
    repeat = 5 if quick else 50
    times = {coupling: [] for coupling in names}
    for r in range(rounds):
        for coupling in names[r % len(names):] + names[: r % len(names)]:
            times[coupling].append(timed(lambda c=coupling: run(c), repeat))
    median = {c: statistics.median(t) for c, t in times.items()}
    print(f"  {name}: default communication step {step:.4g} s; the loop takes the {best} "
          f"coupling")
    for coupling in names:
        print(f"  {name:<10} {coupling:<13} error at T {errors[coupling]:9.3e} of the move, "
              f"order {orders[coupling]:4.2f}, {median[coupling] * 1e3:8.3f} ms per run, "
              f"{median[coupling] / median['held']:5.2f}x the held force's cost")
    bound, cost = COUPLING_TARGETS
    met = errors[best] <= bound and median[best] / median["held"] <= cost
    print(f"  {name:<10} {best}: error {errors[best]:.2e} (target <= {bound:g}), cost "
          f"{median[best] / median['held']:.2f}x the held force (target <= {cost:g}x): "
          f"{'met' if met else 'MISSED'}")
    me.close()
    cs.close()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats and rounds")
    parser.add_argument("--rounds", type=int, default=None)
    options = parser.parse_args()
    rounds = options.rounds or (2 if options.quick else 5)
    for name in CASES:
        case(name, rounds, options.quick)
    print("Co-Simulation couplings at the default step:")
    for name in CASES:
        couplings(name, rounds, options.quick)
    return 0


if __name__ == "__main__":
    sys.exit(main())
