"""A Co-Simulation-only design against the linearized one: the bundled specs' modal design on
modes identified from co-simulated responses (`[plant] modes = "identified"`, the route of an FMU
without Model Exchange) and on the linearization's A and C (no energy output either way, so both
compute Eq. 28 from each mode's residual amplitude in the output).

For each spec it runs `cosim design` three times in a temporary folder, one after the other: the
identified route, the linearized route with superposition (the default), and the linearized
route co-simulating every candidate (superposition off, as the identified route must). It
prints each one's wall time and worst modal cost, and the ratios. It measures; it does not gate.

    python bench/identified.py [--spec oscillator|crane ...] [--starts N]
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def variant(text: str, spec_dir: Path, route: str, starts: int | None) -> str:
    """The spec's text with absolute paths, modal only, no energy output, and ``route``."""
    text = text.replace('"../fmus/', f'"{ROOT}/fmus/').replace('"paper/', f'"{spec_dir}/paper/')
    text = re.sub(r"(?m)^energy = .*$", "", text)
    text = re.sub(r"(?m)^methods = .*$", 'methods = ["modal"]', text)
    if starts is not None:
        text = re.sub(r"(?m)^starts = .*$", f"starts = {starts}", text)
    if route == "identified":
        text = text.replace("[plant]\n", '[plant]\nmodes = "identified"\n', 1)
    if route == "co-simulated":
        text = text.replace("[execution]\n", '[execution]\nsuperposition = "off"\n', 1)
    return text


def run(spec: Path, out: Path) -> tuple[float, float]:
    started = time.perf_counter()
    result = subprocess.run([sys.executable, "-m", "cosim.cli", "design", str(spec), "--out",
                             str(out), "--force"], capture_output=True, text=True)
    wall = time.perf_counter() - started
    if result.returncode != 0:
        raise SystemExit(f"{spec.name}: {result.stderr.strip().splitlines()[-1]}")
    document = json.loads((out / "results.json").read_text())
    return wall, document["designs"]["modal"]["worst_cost"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spec", action="append", choices=["oscillator", "crane"])
    parser.add_argument("--starts", type=int, help="optimizer starts (default: the spec's)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        for name in args.spec or ["oscillator", "crane"]:
            source = ROOT / "specs" / f"{name}.toml"
            figures = {}
            for route in ("identified", "linearized", "co-simulated"):
                path = Path(folder) / f"{name}-{route}.toml"
                path.write_text(variant(source.read_text(), source.parent, route, args.starts))
                figures[route] = run(path, Path(folder) / f"{name}-{route}")
            (t_id, c_id), (t_lin, c_lin), (t_co, c_co) = (figures[k] for k in figures)
            print(f"{name}: identified {t_id:.0f} s, worst modal cost {c_id:.6e}")
            print(f"{name}: linearized {t_lin:.0f} s (superposed), {t_co:.0f} s (co-simulated), "
                  f"worst {c_lin:.6e} / {c_co:.6e}")
            print(f"{name}: identified / linearized time {t_id / t_lin:.1f} (superposed), "
                  f"{t_id / t_co:.1f} (co-simulated); worst cost differs by "
                  f"{abs(c_id - c_co) / c_co:.1e} relative")


if __name__ == "__main__":
    main()
