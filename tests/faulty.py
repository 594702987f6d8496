"""Test FMUs built from tests/fmus/src/: the faulty oscillators and the FMI 3.0 oscillator.

``faulty_fmu(name, directory)`` builds one of the faulty FMI 2.0 variants of the three-mass
oscillator (FAULTS) into ``directory`` with cosim.fmi.build and returns its path;
``oscillator3_fmu(directory)`` does the same for the FMI 3.0 build of the oscillator. A build is
done once per (name, directory) in a session; use a session-scoped directory, e.g.
``tmp_path_factory.mktemp("fmus")``.

Every one of them is the bundled oscillator's equations (fmus/src/ThreeMassOscillator/sources/
ThreeMassOscillator.c) over the bundled FMI 2.0 implementation (fmus/src/common/), with
tests/fmus/src/common/faulty.c or fmi3common.c on top: none of the bundled sources is copied.
"""

from __future__ import annotations

from pathlib import Path

from cosim.fmi.build import build_fmu

REPO = Path(__file__).resolve().parent.parent
TEST_SRC = Path(__file__).resolve().parent / "fmus" / "src"
BUNDLED_COMMON = REPO / "fmus" / "src" / "common"
OSCILLATOR_C = REPO / "fmus" / "src" / "ThreeMassOscillator" / "sources" / "ThreeMassOscillator.c"

#: the threshold above which the faults fire (all but FaultyReset's, and FaultyPrint's printing)
K_LIMIT = 1.2

#: name -> what goes wrong
FAULTS = {
    "FaultyError": "fmi2DoStep logs 'spring broke: k = ... > 1.2' and returns fmi2Error when k > 1.2",
    "FaultyNaN": "fmi2DoStep returns fmi2OK with NaN states and outputs when k > 1.2",
    "FaultyCrash": "fmi2DoStep raises SIGSEGV when k > 1.2",
    "FaultyHang": "fmi2DoStep never returns when k > 1.2",
    "FaultyReset": "fmi2Reset always returns fmi2Error",
    "FaultyVariable": "the model description declares an output z (value reference 99) that the "
                      "binary rejects: fmi2GetReal of it logs 'unknown value reference 99'",
    "FaultyPrint": "fmi2DoStep prints 4 KiB to stdout and a line to stderr at every step, and "
                   "prints its last words and aborts when k > 1.2",
    "FaultyLeak": "fmi2DoStep allocates and touches 16 MiB it never frees, at every step when k > 1.2",
    "FaultyFork": "fmi2DoStep forks (once per process) a helper that writes its pid into the "
                  "folder $COSIM_TEST_PID_DIR and sleeps 10 minutes, when k > 1.2",
    "FaultyStubborn": "fmi2DoStep ignores SIGTERM and never returns when k > 1.2",
}

_SOURCES = {
    **{name: (BUNDLED_COMMON, OSCILLATOR_C, TEST_SRC / "common" / "faulty.c") for name in FAULTS},
    "ThreeMassOscillator3": (BUNDLED_COMMON, OSCILLATOR_C, TEST_SRC / "common" / "fmi3common.c"),
}

_built: dict[tuple[str, Path], Path] = {}


def _build(name: str, directory) -> Path:
    if name not in _SOURCES:
        raise KeyError(f"no test FMU {name!r}; known: {', '.join(_SOURCES)}")
    directory = Path(directory).resolve()
    key = (name, directory)
    path = _built.get(key)
    if path is None or not path.is_file():
        path = build_fmu(TEST_SRC / name, directory / f"{name}.fmu", common=_SOURCES[name])
        _built[key] = path
    return path


def faulty_fmu(name: str, directory) -> Path:
    """The faulty FMU ``name`` (one of FAULTS), built into ``directory`` once per session."""
    if name not in FAULTS:
        raise KeyError(f"no faulty FMU {name!r}; known: {', '.join(FAULTS)}")
    return _build(name, directory)


def oscillator3_fmu(directory) -> Path:
    """The FMI 3.0 (Model Exchange and Co-Simulation) build of the oscillator."""
    return _build("ThreeMassOscillator3", directory)
