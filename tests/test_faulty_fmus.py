"""The faulty test FMUs (tests/faulty.py) misbehave as specified when driven directly with fmpy,
behave like the bundled oscillator for k <= 1.2, and the plant layer copes with two of them."""

import signal
import subprocess
import sys
import warnings
from pathlib import Path

import fmpy
import numpy as np
import pytest
from faulty import FAULTS, K_LIMIT, faulty_fmu
from fmpy.fmi1 import FMICallException, calloc, free
from fmpy.fmi2 import (
    FMU2Model,
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

from cosim.errors import SimulationFailed
from cosim.fmi.plant import Plant
from cosim.shapers.filter import Shaper

ROOT = Path(__file__).resolve().parents[1]
OSCILLATOR = ROOT / "fmus" / "ThreeMassOscillator.fmu"
SHAPER = Shaper((0.2, 0.12, 0.33, 0.12, 0.04, 0.19), (0.0, 3.24, 5.87, 8.08, 9.91, 12.0))
NAMES = ["m1", "m2", "m3", "k", "kp", "kd", "r", "x1", "x2", "x3", "v1", "v2", "v3", "y", "F", "E"]

# The FMU's log, through a logger that lives as long as the module. It is passed to the FMU
# without fmpy's logger proxy: the proxy keeps one process-wide Python logger, the last one
# registered, so a logger freed after its simulation leaves a dangling pointer behind for every
# FMU instantiated before it (and all their messages go to the last one registered).
_LOG: list[tuple[int, str, str]] = []
_LOGGER = fmi2CallbackLoggerTYPE(
    lambda env, name, status, category, message: _LOG.append(
        (status, category.decode(), message.decode())
    )
)
_CALLBACKS = fmi2CallbackFunctions()
_CALLBACKS.logger = _LOGGER
_CALLBACKS.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
_CALLBACKS.freeMemory = fmi2CallbackFreeMemoryTYPE(free)


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    directory = tmp_path_factory.mktemp("faulty")
    return lambda name: faulty_fmu(name, directory)


@pytest.fixture(scope="session")
def unzipped(tmp_path_factory):
    """FMU path -> its extraction folder, one per session."""
    root = tmp_path_factory.mktemp("unzipped")
    folders = {}

    def get(path):
        if path not in folders:
            folders[path] = fmpy.extract(str(path), str(root / Path(path).stem))
        return folders[path]

    return get


class Driven:
    """One FMU instance driven directly through fmpy's FMI 2 API."""

    def __init__(self, path, unzipdir, interface="CoSimulation"):
        md = fmpy.read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        element = md.coSimulation if interface == "CoSimulation" else md.modelExchange
        cls = FMU2Slave if interface == "CoSimulation" else FMU2Model
        self.fmu = cls(guid=md.guid, unzipDirectory=unzipdir,
                       modelIdentifier=element.modelIdentifier, instanceName="test")
        self.fmu.instantiate(callbacks=_CALLBACKS)

    def start(self, k, r=1.0):
        self.fmu.setupExperiment(tolerance=1e-8, startTime=0.0)
        self.fmu.setReal([self.vr["k"], self.vr["r"]], [k, r])
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        return self

    def values(self):
        return np.array(self.fmu.getReal([self.vr[n] for n in NAMES]))

    def run(self, k, stop=6.0, h=0.5):
        """Values after every communication step of h up to stop."""
        self.start(k)
        rows, t = [], 0.0
        while t < stop - 1e-12:
            self.fmu.doStep(t, h)
            t += h
            rows.append(self.values())
        return np.array(rows)

    def close(self):
        try:
            self.fmu.terminate()
        except FMICallException:
            pass
        self.fmu.freeInstance()


def run_fmu(path, unzipdir, k, **kw):
    driven = Driven(path, unzipdir)
    try:
        return driven.run(k, **kw)
    finally:
        driven.close()


@pytest.fixture(scope="session")
def oscillator_runs(unzipped):
    cache = {}

    def get(k):
        if k not in cache:
            cache[k] = run_fmu(OSCILLATOR, unzipped(OSCILLATOR), k)
        return cache[k]

    return get


# -- like the oscillator for k <= 1.2 ---------------------------------------------------------


@pytest.mark.parametrize("name", list(FAULTS))
@pytest.mark.parametrize("k", [0.6, K_LIMIT])
def test_behaves_like_the_oscillator_for_small_k(fmus, unzipped, oscillator_runs, name, k):
    path = fmus(name)
    got = run_fmu(path, unzipped(path), k)
    np.testing.assert_array_equal(got, oscillator_runs(k))  # the same code: bit for bit
    assert np.all(np.isfinite(got)) and abs(got[-1, NAMES.index("x3")]) > 0.1


# -- the faults, driven directly --------------------------------------------------------------


def test_error_fmu_fails_the_step_with_a_clear_log_message(fmus, unzipped):
    path = fmus("FaultyError")
    driven = Driven(path, unzipped(path)).start(k=1.3)
    _LOG.clear()
    try:
        with pytest.raises(FMICallException) as failure:
            driven.fmu.doStep(0.0, 0.5)
        assert failure.value.status == 3  # fmi2Error
        assert _LOG == [(3, "logStatusError", "spring broke: k = 1.3 > 1.2")]
        with pytest.raises(FMICallException):  # the instance stays in error
            driven.fmu.doStep(0.0, 0.5)
    finally:
        driven.close()


def test_nan_fmu_returns_ok_with_nan_states_and_outputs(fmus, unzipped):
    path = fmus("FaultyNaN")
    rows = run_fmu(path, unzipped(path), 1.3, stop=2.0)  # every doStep returns fmi2OK
    states_outputs = rows[:, NAMES.index("x1"):]
    assert np.all(np.isnan(states_outputs))
    np.testing.assert_array_equal(rows[:, NAMES.index("k")], 1.3)  # parameters untouched


_STEP_SCRIPT = """
import sys
import fmpy
from fmpy.fmi2 import FMU2Slave
path, unzipdir, k = sys.argv[1], sys.argv[2], float(sys.argv[3])
md = fmpy.read_model_description(path)
fmpy.extract(path, unzipdir)
vr = {v.name: v.valueReference for v in md.modelVariables}
fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier)
fmu.instantiate()
fmu.setupExperiment(startTime=0.0)
fmu.setReal([vr["k"], vr["r"]], [k, 1.0])
fmu.enterInitializationMode()
fmu.exitInitializationMode()
print("stepping", flush=True)
fmu.doStep(0.0, 0.5)
print("returned", flush=True)
"""


def _step_in_subprocess(path, unzipdir, k):
    return subprocess.Popen(
        [sys.executable, "-c", _STEP_SCRIPT, str(path), str(unzipdir), str(k)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )


def test_crash_fmu_segfaults_in_do_step(fmus, tmp_path):
    proc = _step_in_subprocess(fmus("FaultyCrash"), tmp_path / "unzipped", 1.3)
    try:
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGSEGV, err
    assert out.split() == ["stepping"]


def test_crash_fmu_steps_in_a_subprocess_for_small_k(fmus, tmp_path):
    """The harness itself: the same script returns normally where the fault does not fire."""
    proc = _step_in_subprocess(fmus("FaultyCrash"), tmp_path / "unzipped", K_LIMIT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert out.split() == ["stepping", "returned"]


def test_hang_fmu_never_returns_from_do_step(fmus, tmp_path):
    proc = _step_in_subprocess(fmus("FaultyHang"), tmp_path / "unzipped", 1.3)
    try:
        assert proc.stdout.readline().strip() == "stepping"  # doStep has been entered
        with pytest.raises(subprocess.TimeoutExpired):
            proc.wait(timeout=3.0)
        assert proc.poll() is None  # still busy in doStep after 3 s
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert "returned" not in proc.stdout.read()


@pytest.mark.parametrize("interface", ["CoSimulation", "ModelExchange"])
def test_reset_fmu_always_fails_to_reset(fmus, unzipped, interface):
    path = fmus("FaultyReset")
    driven = Driven(path, unzipped(path), interface)
    try:
        _LOG.clear()
        for _ in range(2):
            with pytest.raises(FMICallException) as failure:
                driven.fmu.reset()
            assert failure.value.status == 3
        assert [m for _, _, m in _LOG] == ["fmi2Reset: this FMU cannot be reset (deliberately)"] * 2
    finally:
        driven.close()


# -- through the plant layer ------------------------------------------------------------------


@pytest.mark.parametrize("interface", ["CoSimulation", "ModelExchange"])
def test_plant_falls_back_to_fresh_instances_when_reset_fails(fmus, interface):
    with Plant(OSCILLATOR, interface=interface) as reference:
        reference.set_parameters({"k": 0.8})
        want = reference.run(SHAPER)
    with Plant(fmus("FaultyReset"), interface=interface) as plant:
        plant.set_parameters({"k": 0.8})
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            results = [plant.run(SHAPER) for _ in range(3)]
    resets = [w for w in caught if issubclass(w.category, RuntimeWarning) and "Reset" in str(w.message)]
    assert len(resets) == 1, [str(w.message) for w in caught]
    assert "fresh instance" in str(resets[0].message)
    for result in results:
        assert result.states == want.states
        assert result.outputs == want.outputs


def test_plant_reports_the_fmus_error_as_simulation_failed(fmus):
    with Plant(fmus("FaultyError")) as plant:
        plant.set_parameters({"k": 1.3})
        with pytest.raises(SimulationFailed) as failure:
            plant.run(SHAPER)
        message = str(failure.value)
        assert "spring broke: k = 1.3 > 1.2" in message  # the FMU's log line
        assert "k = 1.3" in message
        assert "\n" not in message
        # the plant recovers with a fresh instance
        plant.set_parameters({"k": 1.0})
        with Plant(OSCILLATOR) as reference:
            assert plant.run(SHAPER).states == reference.run(SHAPER).states


def test_plant_rejects_nan_results(fmus):
    with Plant(fmus("FaultyNaN")) as plant:
        plant.set_parameters({"k": 1.3})
        with pytest.raises(SimulationFailed, match="non-finite values for x1"):
            plant.run(SHAPER)
