"""The bundled bare plants' Co-Simulation interpolates its input over a step and gives its
outputs' first time derivatives (fmus/src/common/fmi2common.c), as their model descriptions
declare (canInterpolateInputs, maxOutputDerivativeOrder = 1): what the interpolated coupling of
a closed loop (cosim.control.loop) calls. The compiled-in loops declare neither and refuse both."""

from __future__ import annotations

from pathlib import Path

import fmpy
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

ROOT = Path(__file__).resolve().parent.parent
FMUS = ROOT / "fmus"


def slave(name: str, tmp_path, log: list[str] | None = None) -> tuple[FMU2Slave, dict[str, int]]:
    """A started Co-Simulation instance of the bundled ``name`` and its value references;
    ``log`` collects the FMU's messages."""
    from fmpy import calloc, free
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )

    folder = fmpy.extract(str(FMUS / name), str(tmp_path / name))
    md = fmpy.read_model_description(folder)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="probe")
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(
        lambda env, instance, status, category, message: (log if log is not None else []).append(
            message.decode()))
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    fmu.instantiate(callbacks=callbacks)
    fmu.callbacks = callbacks  # kept alive with the instance
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


@pytest.mark.parametrize("order, value, expected", [
    (1, 6.0, lambda h: h**3),  # u = 6 s: x1 = h^3
    (3, 6.0, lambda h: h**5 / 20),  # u = s^3: x1 = h^5 / 20
])
def test_a_polynomial_input_over_one_step_moves_the_driven_mass_as_it_should(
        tmp_path, order, value, expected):
    """From rest, a polynomial force on mass 1 (1 kg): x1(h) is its double integral to within
    the springs' effect, of relative order k h^2 / 20 (5e-4 at h = 0.1, k = 1); after the step
    the input is the polynomial's end value."""
    fmu, vr = slave("ThreeMassOscillatorPlant.fmu", tmp_path)
    try:
        h = 0.1
        fmu.setRealInputDerivatives([vr["force"]], [order], [value])
        fmu.doStep(0.0, h)
        x1, force = fmu.getReal([vr["x1"], vr["force"]])
        assert x1 == pytest.approx(expected(h), rel=1e-3)
        assert force == pytest.approx(value * h**order / [1, 1, 2, 6][order], rel=1e-12)
    finally:
        fmu.terminate()
        fmu.freeInstance()


def test_setting_the_input_holds_it_again(tmp_path):
    """fmi2SetReal of the input clears its derivatives (the FMU state keeps them): a step after
    it is the step with the derivatives set to zero, bit for bit."""
    fmu, vr = slave("ThreeMassOscillatorPlant.fmu", tmp_path)
    try:
        fmu.setRealInputDerivatives([vr["force"]], [1], [6.0])
        fmu.doStep(0.0, 0.1)
        fmu.setReal([vr["force"]], [0.5])
        state = fmu.getFMUstate()
        fmu.doStep(0.1, 0.1)
        held = fmu.getReal([vr["x1"], vr["v1"]])
        fmu.setFMUstate(state)
        fmu.setRealInputDerivatives([vr["force"]], [1], [0.0])
        fmu.doStep(0.1, 0.1)
        assert fmu.getReal([vr["x1"], vr["v1"]]) == held
        fmu.freeFMUstate(state)
    finally:
        fmu.terminate()
        fmu.freeInstance()


def test_output_derivatives_are_the_plants_rates(tmp_path):
    """d(drive_vel)/dt is mass 1's acceleration (u - k (x1 - x2)) / m1, d(drive_pos)/dt its
    velocity, and dE/dt the power the force puts in, u v1 (the plant alone conserves E), all
    exact from the model's tangent (to rounding)."""
    fmu, vr = slave("ThreeMassOscillatorPlant.fmu", tmp_path)
    try:
        fmu.setReal([vr["force"]], [2.0])
        fmu.doStep(0.0, 0.3)
        fmu.setReal([vr["force"]], [-1.5])
        x1, x2, v1 = fmu.getReal([vr["x1"], vr["x2"], vr["v1"]])
        dp, dv, dE = fmu.getRealOutputDerivatives(
            [vr["drive_pos"], vr["drive_vel"], vr["E"]], [1, 1, 1])
        assert dp == pytest.approx(v1, rel=1e-14)
        assert dv == pytest.approx(-1.5 - 1.0 * (x1 - x2), rel=1e-14)
        assert dE == pytest.approx(-1.5 * v1, rel=1e-12)
    finally:
        fmu.terminate()
        fmu.freeInstance()


@pytest.mark.parametrize("call, message", [
    (lambda f, vr: f.setRealInputDerivatives([vr["force"]], [4], [1.0]), "is not 1 to 3"),
    (lambda f, vr: f.setRealInputDerivatives([vr["x1"]], [1], [1.0]), "is not an input"),
    (lambda f, vr: f.setRealInputDerivatives([vr["force"]], [1], [float("nan")]), "not finite"),
    (lambda f, vr: f.getRealOutputDerivatives([vr["drive_vel"]], [2]),
     "maxOutputDerivativeOrder=1"),
    (lambda f, vr: f.getRealOutputDerivatives([vr["x1"]], [1]), "is not an output"),
])
def test_what_the_plant_cannot_interpolate_it_refuses(tmp_path, call, message):
    log: list[str] = []
    fmu, vr = slave("ThreeMassOscillatorPlant.fmu", tmp_path, log)
    try:
        with pytest.raises(FMICallException):
            call(fmu, vr)
        assert message in log[-1], log
    finally:
        fmu.terminate()
        fmu.freeInstance()


def test_the_compiled_in_loops_hold_their_input(tmp_path):
    log: list[str] = []
    fmu, vr = slave("ThreeMassOscillator.fmu", tmp_path, log)
    try:
        with pytest.raises(FMICallException):
            fmu.setRealInputDerivatives([vr["r"]], [1], [1.0])
        assert "canInterpolateInputs=false" in log[-1]
        with pytest.raises(FMICallException):
            fmu.getRealOutputDerivatives([vr["y"]], [1])
        assert "maxOutputDerivativeOrder=0" in log[-1]
    finally:
        fmu.terminate()
        fmu.freeInstance()
