"""Test FMUs that nobody wrote for cosim: other generators, other names, the bundled oscillator's
physics (Kumar & Singh 2010, Eq. 8 with the collocated PD of Eq. 35).

- ``CartChain``: Co-Simulation only, written in Python with pythonfmu (tests/fmus/python/
  cart_chain.py); each communication step exact for the held input (eigendecomposition of the
  linear closed loop); no FMU state, no energy output.
- ``LoadLine``: Model Exchange and Co-Simulation in hand-written C with its own FMI layer
  (tests/fmus/src/LoadLine/sources/LoadLine.c, sparse value references), no energy output, no
  directional derivatives, no FMU state.
- ``SpringChain3``: FMI 3.0, Model Exchange and Co-Simulation: the bundled oscillator's C under the
  test-only FMI 3 layer, every variable renamed, with an energy output (``stored_energy``).
- ``StateSpace3``: FMI 3.0, Model Exchange and Co-Simulation, its own FMI 3 layer in C
  (tests/fmus/src/StateSpace3): der(x) = A x + B u, y = C x + D u with array variables and the
  structural parameters n, m, r; the start values are the bundled oscillator's closed loop
  (x = [x1 x2 x3 v1 v2 v3], u = [r], y = [x3 v3]), and a scalar k scales its springs;
  directional derivatives over whole arrays, no FMU state.

``NAMES`` maps each one's variables to the bundled oscillator's. Each is built on first use into
the directory given (a session tmp folder: see the ``foreign_fmus`` fixture in conftest.py).
"""

from __future__ import annotations

from pathlib import Path

from cosim.fmi.build import build_fmu

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent
OSCILLATOR_C = REPO / "fmus" / "src" / "ThreeMassOscillator" / "sources" / "ThreeMassOscillator.c"

#: FMU -> {bundled oscillator's name: its name}; None where it has no such variable
NAMES = {
    "CartChain": {"r": "setpoint", "y": "tip", "v3": "tip_speed", "k": "coupling", "kp": "servo_stiffness",
                  "kd": "servo_damping", "m1": "cart_mass_1", "m2": "cart_mass_2", "m3": "cart_mass_3",
                  "E": None},
    "LoadLine": {"r": "command", "y": "load_position", "v3": "load_velocity", "k": "spring_rate",
                 "kp": "kP", "kd": "kD", "m1": "mass_drive", "m2": "mass_mid", "m3": "mass_load",
                 "E": None},
    "SpringChain3": {"r": "target", "y": "last_pos", "v3": "vel_last", "k": "spring", "kp": "servo_p",
                     "kd": "servo_d", "m1": "mass_first", "m2": "mass_middle", "m3": "mass_last",
                     "E": "stored_energy", "F": "last_index"},
}


def _cart_chain(path: Path) -> None:
    from pythonfmu.builder import FmuBuilder

    FmuBuilder.build_FMU(TESTS / "fmus" / "python" / "cart_chain.py", dest=path,
                         needsExecutionTool=False)


def _load_line(path: Path) -> None:
    build_fmu(TESTS / "fmus" / "src" / "LoadLine", path, common=[])


def _spring_chain3(path: Path) -> None:
    common = (REPO / "fmus" / "src" / "common", OSCILLATOR_C, TESTS / "fmus" / "src" / "common" / "fmi3common.c")
    build_fmu(TESTS / "fmus" / "src" / "SpringChain3", path, common=common)


def _state_space3(path: Path) -> None:
    build_fmu(TESTS / "fmus" / "src" / "StateSpace3", path, common=[])


_BUILDERS = {"CartChain": _cart_chain, "LoadLine": _load_line, "SpringChain3": _spring_chain3,
             "StateSpace3": _state_space3}


class ForeignFMUs:
    """Builds each foreign FMU once, on first request, into one directory."""

    def __init__(self, directory):
        self.directory = Path(directory)

    def __getitem__(self, name: str) -> Path:
        if name not in _BUILDERS:
            raise KeyError(f"no foreign test FMU {name!r}; known: {', '.join(_BUILDERS)}")
        path = self.directory / f"{name}.fmu"
        if not path.is_file():
            _BUILDERS[name](path)
        return path
