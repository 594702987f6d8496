"""What the test modules share: the repository's paths, the command line (in this process, or as
a user's subprocess), and the session fixtures that build or run something expensive once: the
foreign test FMUs, and ONE design of each bundled spec with its default settings.

Test modules import the helpers (``from conftest import ROOT, cosim``); pytest puts tests/ on
the path, and this module is the one pytest loaded (``sys.modules["conftest"]``).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
from foreign import ForeignFMUs

ROOT = Path(__file__).resolve().parents[1]
SPECS = ROOT / "specs"
FMUS = ROOT / "fmus"
OSCILLATOR = FMUS / "ThreeMassOscillator.fmu"
CRANE = FMUS / "DoublePendulumCrane.fmu"
#: the bundled specs (specs/NAME.toml) and their paper's tables (specs/paper/TABLE-METHOD.toml)
BUNDLED = ("oscillator", "crane")
PAPER = {"oscillator": "table1", "crane": "table3"}


# -- the command line ------------------------------------------------------------------------

def cosim_process(*args, cwd=None, env=None, input=None, timeout=600) -> subprocess.CompletedProcess:
    """``python -m cosim.cli ARGS`` in a subprocess, as a user runs it: for what is about
    processes (exit statuses across a real process, signals, the file descriptors, the
    environment such as TMPDIR, worker processes left behind)."""
    return subprocess.run([sys.executable, "-m", "cosim.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, env=env, input=input,
                          timeout=timeout)


def _show_on_stderr(message, category, filename, lineno, file=None, line=None):
    sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))


@contextlib.contextmanager
def _as_a_fresh_process(cwd):
    """What a new ``cosim`` process would have, for one command in this one: the folder, the
    interpreter's default warning filters with warnings printed on (the command's) stderr, and
    the command's own process-wide settings (its SIGTERM and SIGINT handlers, numerical libraries on one
    thread) undone after, so that no other test sees them."""
    from cosim.runtime import threads

    old = os.getcwd()
    handler = signal.getsignal(signal.SIGTERM)
    interrupt = signal.getsignal(signal.SIGINT)
    pin, pin_later = threads.pin_to_one_thread, threads.pin_when_computing
    with warnings.catch_warnings(), threads.one_thread():
        warnings.resetwarnings()  # Python's defaults (-W default less the ignored categories)
        warnings.simplefilter("default")
        for category in (DeprecationWarning, PendingDeprecationWarning, ImportWarning,
                         ResourceWarning):
            warnings.simplefilter("ignore", category)
        warnings.showwarning = _show_on_stderr
        # held by one_thread() for this command only
        threads.pin_to_one_thread = threads.pin_when_computing = lambda: None
        try:
            if cwd is not None:
                os.chdir(cwd)
            yield
        finally:
            os.chdir(old)
            threads.pin_to_one_thread, threads.pin_when_computing = pin, pin_later
            signal.signal(signal.SIGTERM, handler)
            signal.signal(signal.SIGINT, interrupt)


def cosim(*args, cwd=None, input=None):
    """The command line in this process (click's CliRunner on ``cosim.cli.group.main``), for
    what is not about processes: ``returncode`` (also ``exit_code``), ``stdout`` and ``stderr``
    apart, as a subprocess gives them. An exception that escapes the command (a subprocess
    would print its traceback and exit 1) fails the test here."""
    from click.testing import CliRunner

    from cosim.cli.group import main

    with _as_a_fresh_process(cwd):
        result = CliRunner().invoke(main, [os.fsdecode(a) if isinstance(a, bytes) else str(a)
                                           for a in args], input=input,
                                    prog_name="python -m cosim.cli", catch_exceptions=True)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    result.returncode = result.exit_code
    return result


def one_line_error(result, status, *words):
    """Exit ``status``, one line on stderr naming every one of ``words``, no traceback; the
    line."""
    assert result.returncode == status, (result.returncode, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr
    for word in words:
        assert word in lines[0], (word, lines[0])
    return lines[0]


def spec_text(name: str = "oscillator") -> str:
    """A bundled spec (specs/NAME.toml) whose paths work from any folder."""
    text = (SPECS / f"{name}.toml").read_text()
    text = text.replace('"../fmus/', f'"{ROOT}/fmus/')
    return text.replace('"paper/', f'"{SPECS}/paper/')


# -- session fixtures ------------------------------------------------------------------------

@pytest.fixture(scope="session")
def foreign_fmus(tmp_path_factory):
    """The foreign test FMUs (tests/foreign.py), each built on first use into one session tmp
    folder: ``foreign_fmus["CartChain"]`` is a path."""
    return ForeignFMUs(tmp_path_factory.mktemp("foreign-fmus"))


#: what the session designs of each bundled spec add to the spec's methods: the crane's adds
#: direct (the oscillator's has it already), so that one design serves both test_design's
#: checks of the paper's three methods and test_direct's target on the crane. The three are the
#: same with direct added, byte for byte: their starts are drawn method after method from the
#: spec's seeded generator with direct last, and each method's exchange rounds are its own.
ADDED_METHODS = {"oscillator": (), "crane": ("direct",)}


def bundled_spec(name: str, folder: Path) -> Path:
    """specs/NAME.toml with ADDED_METHODS[name] added to its methods: the spec itself where
    none are, else a copy in ``folder`` whose paths work from there."""
    if not ADDED_METHODS[name]:
        return SPECS / f"{name}.toml"
    text = spec_text(name)
    line = next(line for line in text.splitlines() if line.startswith("methods = ["))
    methods = line[:-1] + "".join(f', "{m}"' for m in ADDED_METHODS[name]) + "]"
    spec = folder / f"{name}.toml"
    spec.write_text(text.replace(line, methods))
    return spec


@pytest.fixture(scope="session")
def bundled_designs(tmp_path_factory):
    """``cosim design specs/NAME.toml --out FOLDER`` with the spec's default settings (and the
    methods of ADDED_METHODS), run once per session on first use: ``bundled_designs("crane")``
    is the folder, the spec designed beside it (``FOLDER.parent / "NAME.toml"`` where it is a
    copy). Every test that reads a bundled spec's design reads this one (the tests that share
    it run in one xdist group, "design-NAME", so that no second worker designs it again)."""
    designed: dict[str, Path] = {}
    failed: dict[str, str] = {}  # a design that failed (or timed out) is not run again

    def design(name: str) -> Path:
        if name in failed:
            pytest.fail(f"the session's design of specs/{name}.toml failed: {failed[name]}")
        if name not in designed:
            folder = tmp_path_factory.mktemp(f"design-{name}")
            out = folder / "out"
            try:
                result = cosim("design", bundled_spec(name, folder), "--out", out)
                assert result.returncode == 0, result.stderr[-2000:]
            except (Exception, pytest.fail.Exception) as error:
                failed[name] = f"{type(error).__name__}: {str(error)[:2000]}"
                raise
            designed[name] = out
        return designed[name]

    return design


@pytest.fixture
def tiny_disk(tmp_path):
    """A 64 KiB tmpfs: a checkpoint fits, a design's results do not (root may mount one;
    skipped where it may not)."""
    folder = tmp_path / "disk"
    folder.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(folder)],
                             capture_output=True)
    if mounted.returncode:
        pytest.skip("cannot mount a tmpfs here")
    yield folder
    subprocess.run(["umount", str(folder)], check=True)


# -- the order tests start in ----------------------------------------------------------------

@pytest.hookimpl(trylast=True)
def pytest_collection_modifyitems(items):
    """The tests that say they are long (a time limit above the default, by
    @pytest.mark.timeout) first, longest first; the rest in their order. xdist then starts its
    groups, largest first, before the single tests (--dist loadgroup): a long test started last
    would keep one worker busy while the other has nothing left to do."""
    def limit(item) -> float:
        marker = item.get_closest_marker("timeout")
        return float(marker.args[0]) if marker and marker.args else 0.0

    items.sort(key=lambda item: -limit(item))
