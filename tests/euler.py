"""Test FMUs whose Co-Simulation is fixed-step forward Euler at 1 ms, advancing only in whole
steps, as many exported FMUs are (tests/fmus/src/common/euler.c): the bundled oscillator's
equations (Kumar & Singh 2010, Eq. 8 with the PD of Eq. 35) under the bundled FMI 2.0 layer.

- ``EulerOscillator``: Model Exchange (exact) and the Euler Co-Simulation.
- ``EulerOscillatorCS``: the Euler Co-Simulation only.

``euler_fmu(name, directory)`` builds one once per (name, directory) in a session.
"""

from __future__ import annotations

from pathlib import Path

from cosim.fmi.build import build_fmu

REPO = Path(__file__).resolve().parent.parent
TEST_SRC = Path(__file__).resolve().parent / "fmus" / "src"
COMMON = (REPO / "fmus" / "src" / "common",
          REPO / "fmus" / "src" / "ThreeMassOscillator" / "sources" / "ThreeMassOscillator.c",
          TEST_SRC / "common" / "euler.c")
NAMES = ("EulerOscillator", "EulerOscillatorCS")
#: the Co-Simulation's fixed step [s]
STEP = 1e-3

_built: dict[tuple[str, Path], Path] = {}


def euler_fmu(name: str, directory) -> Path:
    """The FMU ``name`` (one of NAMES), built into ``directory`` once per session."""
    if name not in NAMES:
        raise KeyError(f"no Euler test FMU {name!r}; known: {', '.join(NAMES)}")
    directory = Path(directory).resolve()
    key = (name, directory)
    path = _built.get(key)
    if path is None or not path.is_file():
        path = build_fmu(TEST_SRC / name, directory / f"{name}.fmu", common=COMMON)
        _built[key] = path
    return path
