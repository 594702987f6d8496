"""A bare plant closed by cosim's controller (cosim.control.loop) against the FMUs with the loop
compiled in (Kumar & Singh 2010, Sect. 5; Sect. 6.1 Eq. 8 and 6.2 Eqs. 39-41 are the two loops).

Through Model Exchange the closed loop is the compiled-in loop's ODE, integrated with the same
Dormand-Prince pair at the same tolerance, so the final states agree far inside 1e-7; through
Co-Simulation the coupling error is measured against that loop, at the default step and as the
step halves, for each coupling (held force: order one; extrapolated signals: two; interpolated
predictor-corrector: three).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import cosim.control.loop as closedloop
import cosim.control.runs as runs
from cosim.control.controller import Controller
from cosim.control.loop import STEP_FRACTION, ClosedLoop
from cosim.fmi.plant import Plant
from cosim.modes.linearize import linear_model
from cosim.modes.modal import modal_analysis
from cosim.shapers.filter import Shaper, read_shaper
from cosim.spec.reader import load_spec

ROOT = Path(__file__).resolve().parent.parent
FMUS, SPECS = ROOT / "fmus", ROOT / "specs"
#: bare plant spec -> compiled-in FMU, a paper shaper, the sample's parameters
CASES = {
    "oscillator": ("oscillator-plant.toml", "ThreeMassOscillator.fmu", "table1-modal.toml",
                   {"k": 0.7}),
    "crane": ("crane-plant.toml", "DoublePendulumCrane.fmu", "table3-modal.toml",
              {"ratio": 3.0, "l2": 0.3}),
}
AGREEMENT = 1e-7  # final states at T, closed here vs compiled in (the bound)


def loop_and_reference(case, interface="ModelExchange", controller=None):
    spec_name, reference, shaper, parameters = CASES[case]
    spec = load_spec(SPECS / spec_name)
    loop = ClosedLoop(Plant(spec.fmu, interface=interface), controller or spec.controller,
                      spec.energy, owns=True)
    loop.set_parameters(parameters)
    twin = Plant(FMUS / reference)
    twin.set_parameters(parameters)
    return loop, twin, read_shaper(SPECS / "paper" / shaper), spec.final_time


def compiled_and_python(loop, shaper, T):
    """The same run through the compiled loop and through its Python fallback."""
    compiled = loop.run(shaper, T)
    saved = closedloop.native_library
    closedloop.native_library = lambda: None
    try:
        python = loop.run(shaper, T)
    finally:
        closedloop.native_library = saved
    return compiled, python


def worst(a, b, names):
    return max(abs(a[n] - b[n]) for n in names)


@pytest.mark.parametrize("case", CASES)
def test_model_exchange_loop_ends_where_the_compiled_in_loop_does(case):
    loop, twin, shaper, T = loop_and_reference(case)
    with loop, twin:
        closed, compiled = loop.run(shaper, T), twin.run(shaper, T)
        states = list(twin.states)
        assert worst(closed.states, compiled.states, states) <= AGREEMENT
        # the closed loop's energy is the plant's plus the PD's virtual spring: the twin's E
        assert closed.outputs["E"] == pytest.approx(compiled.outputs["E"], abs=AGREEMENT)
        assert closed.outputs["y"] == pytest.approx(compiled.outputs["y"], abs=AGREEMENT)
        # the force at T is the law's at the final reference
        c = loop.controller
        assert closed.outputs["force"] == pytest.approx(
            c.kp * (1.0 - closed.outputs["drive_pos"]) - c.kd * closed.outputs["drive_vel"])
        assert closed.actuator_peak >= abs(closed.outputs["force"]) and closed.saturated_time == 0


def test_the_python_loop_is_the_compiled_loop():
    """The fallback (scipy's Dormand-Prince over a Python right-hand side) and the compiled loop
    integrate the same ODE at the same tolerance: PD with measured rate, PID with the filtered
    derivative."""
    spec_controller = load_spec(SPECS / "oscillator-plant.toml").controller
    pid = dataclasses.replace(spec_controller, kind="pid", ki=0.5, velocity=None)
    for controller in (spec_controller, pid):
        loop, twin, shaper, T = loop_and_reference("oscillator", controller=controller)
        twin.close()
        with loop:
            compiled, python = compiled_and_python(loop, shaper, T)
        assert worst(compiled.states, python.states, loop.states) <= 1e-7
        # the peak at the Python solver's own steps, a few percent apart at most
        assert python.actuator_peak == pytest.approx(compiled.actuator_peak, rel=0.05)


#: the held force's coupling error at T at the default step (1/50 of the fastest period), as
#: measured (the coupling before the extrapolated and interpolated ones)
HELD = {"oscillator": (0.0521, 0.200), "crane": (0.00802, 1.20e-3)}
#: the bound on the coupling error at T at the default step, relative to the move (1 here)
BOUND = 1e-3


def coupling_errors(case, coupling, multiples, controller=None):
    """The coupling error at T (largest state difference against the Model Exchange loop) of
    ``coupling`` at each multiple of the default step, and the default step."""
    loop, twin, shaper, T = loop_and_reference(case, controller=controller)
    with loop, twin:
        exact = loop.run(shaper, T)
    cs, twin, _, _ = loop_and_reference(case, "CoSimulation", controller=controller)
    twin.close()
    with cs:
        default = cs.step()
        cs.coupling_override = coupling
        errors = []
        for multiple in multiples:
            cs.controller = dataclasses.replace(cs.controller, step=default * multiple)
            errors.append(worst(cs.run(shaper, T).states, exact.states, cs.plant.states))
    return errors, default


def fitted_order(multiples, errors) -> float:
    """The slope of log(error) over log(step): the coupling's order."""
    return float(np.polyfit(np.log(multiples), np.log(errors), 1)[0])


@pytest.mark.parametrize("case", CASES)
def test_co_simulation_coupling_error_at_the_default_step_is_within_the_bound(case):
    """The bundled bare plants offer input interpolation, output derivatives and their FMU
    state: the loop takes the interpolated coupling, whose error at T at the default step is far
    inside 1e-3 of the move (measured 4.8e-5 on the oscillator, 7.6e-9 on the crane, where it
    is the FMU's own integrator tolerance, 1e-8) where the held force was 0.200 and 1.20e-3."""
    cs, twin, _, _ = loop_and_reference(case, "CoSimulation")
    twin.close()
    with cs:
        assert cs.coupling() == "interpolated"
        default = cs.step()
        assert default == pytest.approx(STEP_FRACTION * 2 * np.pi / cs.fastest_frequency())
    (error,), default = coupling_errors(case, None, [1])
    (held,), _ = coupling_errors(case, "held", [1])
    step, held_error = HELD[case]
    assert default == pytest.approx(step, rel=0.01)
    assert held == pytest.approx(held_error, rel=0.02)
    assert error <= BOUND and error < held / 100


#: coupling -> case -> the multiples of the default step its order is measured at, and the
#: bounds on the fitted order. The oscillator's held force has a second-order part fading (ratios
#: 2.30, 2.14, 2.07 on halving), the interpolated coupling a fourth-order one (local slopes 3.14
#: and 3.05 from 1 to 1/4 of the default step), so each is asserted within 0.3 of its order
#: above, 0.1 below; the crane's interpolated error at the default step is the FMU's integrator
#: tolerance (7.6e-9, flat below it), so its order is measured at 4 to 16 times the default step
#: (local slopes 3.04, 3.00).
ORDERS = {
    "held": {"oscillator": ((1, 1 / 2, 1 / 4, 1 / 8), 0.9, 1.3),
             "crane": ((1, 1 / 2, 1 / 4, 1 / 8), 0.9, 1.1)},
    "extrapolated": {"oscillator": ((1, 1 / 2, 1 / 4), 1.9, 2.1),
                     "crane": ((1, 1 / 2, 1 / 4), 1.9, 2.1)},
    "interpolated": {"oscillator": ((1, 1 / 2, 1 / 4), 2.9, 3.3),
                     "crane": ((16, 8, 4), 2.9, 3.3)},
}


@pytest.mark.parametrize("coupling", ORDERS)
@pytest.mark.parametrize("case", CASES)
def test_co_simulation_coupling_converges_at_its_order(case, coupling):
    """Halving the step cuts the coupling error by 2^p: p = 1 for the held force, 2 for the
    extrapolated signals, 3 for the interpolated predictor-corrector."""
    multiples, low, high = ORDERS[coupling][case]
    errors, _ = coupling_errors(case, coupling, multiples)
    order = fitted_order(multiples, errors)
    assert low < order < high, (errors, order)
    assert all(a > b for a, b in zip(errors, errors[1:])), errors


@pytest.mark.parametrize("coupling", ["held", "extrapolated", "interpolated"])
def test_the_python_co_simulation_loop_is_the_compiled_loop(coupling):
    """The fallback makes the same FMU calls with the same numbers as the C loop, step for step:
    the same states at T to rounding (PD with the measured rate, and PID)."""
    spec_controller = load_spec(SPECS / "oscillator-plant.toml").controller
    pid = dataclasses.replace(spec_controller, kind="pid", ki=0.5)
    for controller in (spec_controller, pid):
        loop, twin, shaper, T = loop_and_reference("oscillator", "CoSimulation",
                                                   controller=controller)
        twin.close()
        with loop:
            loop.coupling_override = coupling
            compiled, python = compiled_and_python(loop, shaper, T)
        assert worst(compiled.states, python.states, loop.states) <= 1e-12
        assert python.actuator_peak == compiled.actuator_peak


def test_a_pid_loop_is_coupled_at_third_order_too():
    """The integral follows the coupling: the Hermite rule over the interpolated step."""
    pid = dataclasses.replace(load_spec(SPECS / "oscillator-plant.toml").controller,
                              kind="pid", ki=0.5)
    multiples = (1, 1 / 2, 1 / 4)
    errors, _ = coupling_errors("oscillator", None, multiples, controller=pid)
    assert errors[0] <= BOUND
    assert 2.9 < fitted_order(multiples, errors) < 3.3, errors


@pytest.mark.parametrize("coupling", ["held", "extrapolated", "interpolated"])
def test_co_simulation_restarts_from_saved_states_give_separate_runs(coupling):
    loop, twin, shaper, T = loop_and_reference("crane", "CoSimulation")
    twin.close()
    variants = [Shaper(shaper.amplitudes, (*shaper.times[:3], shaper.times[3] + 1e-3,
                                           *shaper.times[4:])), Shaper.step()]
    with loop:
        loop.coupling_override = coupling
        family = loop.run_family(shaper, variants, T)
        separate = [loop.run(s, T) for s in [shaper, *variants]]
    for a, b in zip(family, separate):
        assert a.states == b.states and a.actuator_peak == b.actuator_peak


def test_a_co_simulation_fmu_without_state_or_derivatives_is_coupled_by_extrapolation(
        foreign_fmus):
    """LoadLine (its own FMI layer: no FMU state, no input or output derivatives) closed by an
    outer PD on its command: the extrapolated coupling, second order at the held force's cost,
    against the loop through its Model Exchange (measured: 3.1e-5 against the held force's
    1.2e-3 at the default step; ratio 4.0 on halving)."""
    controller = Controller("pd", "command", "q_drive", "qd_drive", 1.0, 0.5)
    path = foreign_fmus["LoadLine"]
    shaper = read_shaper(SPECS / "paper" / "table1-modal.toml")
    with ClosedLoop(Plant(path, interface="ModelExchange"), controller, None, owns=True) as me:
        exact = me.run(shaper, 12.0)
    with ClosedLoop(Plant(path, interface="CoSimulation"), controller, None, owns=True) as cs:
        assert cs.coupling() == "extrapolated" and not cs.plant.can_restore()
        default = cs.step()
        errors = {}
        for coupling in ("held", "extrapolated"):
            cs.coupling_override = coupling
            errors[coupling] = []
            for multiple in (1, 1 / 2):
                cs.controller = dataclasses.replace(controller, step=default * multiple)
                errors[coupling].append(worst(cs.run(shaper, 12.0).states, exact.states,
                                              cs.plant.states))
        cs.coupling_override = "nearest"
        with pytest.raises(Exception, match="no Co-Simulation coupling 'nearest'"):
            cs.run(shaper, 12.0)
    held, extrapolated = errors["held"], errors["extrapolated"]
    assert extrapolated[0] < held[0] / 10
    # order two: halving the step divides the error by about four (measured 4.0)
    assert 3.5 < extrapolated[0] / extrapolated[1] < 4.5, errors


@pytest.mark.parametrize("case", CASES)
def test_linearization_is_the_compiled_in_loops(case):
    """A, M and K of the closed loop (the plant's Jacobians composed with the law's; the
    plant's energy plus 0.5 kp (position - r)^2) are those of the compiled-in loop."""
    loop, twin, _, _ = loop_and_reference(case)
    with loop, twin:
        closed = linear_model(loop.model_functions(), np.array([1.0]))
        compiled = linear_model(twin.model_functions("E"), np.array([1.0]))
        # the loop's energy output carries the PD's spring even where M and K are not asked for
        bare, whole = loop.model_functions(energy_output=None), twin.model_functions("E")
        x = np.linspace(0.1, 0.6, len(twin.states))
        assert bare.output_values(x, [1.0])[bare.outputs.index("E")] == pytest.approx(
            whole.output_values(x, [1.0])[whole.outputs.index("E")], rel=1e-12)
    assert closed.jacobian_source == "directional derivatives"
    A, A0 = np.asarray(closed.system.A), np.asarray(compiled.system.A)
    assert np.max(np.abs(A - A0)) <= 1e-9 * np.max(np.abs(A0))
    np.testing.assert_allclose(closed.mass_stiffness.K, compiled.mass_stiffness.K, atol=1e-9)
    np.testing.assert_allclose(closed.mass_stiffness.M, compiled.mass_stiffness.M, atol=1e-9)
    a, b = modal_analysis(closed, "y"), modal_analysis(compiled, "y")
    np.testing.assert_allclose(a.frequencies, b.frequencies, rtol=1e-9)
    for method in ("modal", "observability"):
        np.testing.assert_allclose(a.weights[method], b.weights[method], rtol=1e-6, atol=1e-12)


def test_filtered_derivative_adds_its_poles_and_little_else():
    """Without a measured rate the law differentiates the position through s / (1 + tau s)^2:
    a double pole at -1/tau joins the loop's, and the run ends within O(kd tau) of the
    measured-rate loop's (tau = 1 ms here)."""
    spec = load_spec(SPECS / "oscillator-plant.toml")
    filtered = dataclasses.replace(spec.controller, velocity=None)
    loop, twin, shaper, T = loop_and_reference("oscillator", controller=filtered)
    with loop, twin:
        tau = filtered.filter_time
        assert tau == pytest.approx(0.1 / (20 * 5.0))
        lin = linear_model(loop.model_functions(), np.array([1.0]))
        poles = np.linalg.eigvals(np.asarray(lin.system.A))
        # the filter's double pole, split a little by the loop
        assert np.sum(np.abs(poles + 1 / tau) < 0.05 / tau) == 2
        compiled = np.linalg.eigvals(np.asarray(linear_model(twin.model_functions("E"),
                                                             np.array([1.0])).system.A))
        near = poles[np.abs(poles) < 0.1 / tau]
        assert np.max([np.min(np.abs(near - p)) for p in compiled]) < 0.01
        run = loop.run(shaper, T)
        assert worst(run.states, twin.run(shaper, T).states, twin.states) < 5e-3
        assert run.states["controller.position_filtered"] == pytest.approx(
            run.states["x1"], abs=0.01)


def test_a_saturated_drive_reports_its_limit_and_time_there():
    spec = load_spec(SPECS / "oscillator-plant.toml")
    limited = dataclasses.replace(spec.controller, limit=1.0)
    loop, twin, shaper, T = loop_and_reference("oscillator", controller=limited)
    twin.close()
    with loop:
        step = loop.run(Shaper.step(), T)
        # a step asks kp * 1 = 5 N at t = 0: clipped to 1 N for a while
        assert step.actuator_peak == 1.0 and 0.5 < step.saturated_time < T
        saved = closedloop.native_library
        closedloop.native_library = lambda: None
        try:
            python = loop.run(Shaper.step(), T)
        finally:
            closedloop.native_library = saved
        assert python.saturated_time == pytest.approx(step.saturated_time, abs=0.02)


def test_a_trajectory_records_reference_force_and_controller_states():
    spec = load_spec(SPECS / "oscillator-plant.toml")
    loop, twin, shaper, T = loop_and_reference(
        "oscillator", controller=dataclasses.replace(spec.controller, kind="pid", ki=0.2))
    with loop, twin:
        trajectory = loop.run(shaper, T, trajectory=601).trajectory
        reference = twin.run(shaper, T, trajectory=601).trajectory
    assert trajectory.dtype.names[:2] == ("time", "r")
    assert {"force", "controller.integral", "x1"} <= set(trajectory.dtype.names)
    np.testing.assert_allclose(trajectory["r"], reference["r"])
    assert trajectory["force"][0] == pytest.approx(5.0 * shaper.amplitudes[0])
    # the integral of r - x1, by the trapezoid rule over the recorded points
    integral = np.concatenate([[0], np.cumsum(np.diff(trajectory["time"]) * 0.5 * (
        (trajectory["r"] - trajectory["x1"])[1:] + (trajectory["r"] - trajectory["x1"])[:-1]))])
    assert np.max(np.abs(integral - trajectory["controller.integral"])) < 0.03


def test_a_mode_too_fast_for_the_extrapolation_holds_the_force():
    """An outer PD with a strong rate gain around the compiled-in loop (which interpolates no
    input) puts a real mode at -49.9 /s: at a step of 0.03 s (|eigenvalue| x step = 1.5) the
    extrapolated signals diverge (measured 1.5e90) where the held force stays within 1e-3
    (9.4e-4), so the loop holds it there; at 0.005 s (0.25) it extrapolates."""
    controller = Controller("pd", "r", "x1", "v1", 1.0, 10.0)
    shaper = Shaper.step()
    with ClosedLoop(Plant(FMUS / "ThreeMassOscillator.fmu", interface="ModelExchange"),
                    controller, None, owns=True) as me:
        exact = me.run(shaper, 12.0)
    with ClosedLoop(Plant(FMUS / "ThreeMassOscillator.fmu", interface="CoSimulation"),
                    controller, None, owns=True) as cs:
        assert np.max(np.abs(cs.eigenvalues())) == pytest.approx(49.88, rel=1e-3)
        errors = {}
        for step, chosen in ((0.005, "extrapolated"), (0.03, "held")):
            cs.controller = dataclasses.replace(controller, step=step)
            assert cs.coupling() == chosen
            errors[chosen] = worst(cs.run(shaper, 12.0).states, exact.states, cs.plant.states)
        cs.coupling_override = "extrapolated"
        diverged = worst(cs.run(shaper, 12.0).states, exact.states, cs.plant.states)
    # the held force's first-order error at 0.03 s (9.4e-4), the extrapolation's second-order
    # one at 0.005 s (measured 1.3e-6), and the divergence the limit avoids
    assert errors["held"] < 2e-3 and errors["extrapolated"] < 1e-5 and diverged > 1.0


def test_a_plant_without_model_exchange_needs_a_step():
    controller = Controller("pd", "force", "drive_pos", "drive_vel", 5.0, 0.1)
    loop = ClosedLoop(Plant(FMUS / "ThreeMassOscillatorPlant.fmu", interface="CoSimulation"),
                      controller, owns=True)
    with loop:
        loop.kinds = ["CoSimulation"]
        with pytest.raises(Exception, match=r"give the communication step as \[controller\] step"):
            loop.step()
        # without Model Exchange nothing tells whether a step is safe to extrapolate over; an
        # FMU that interpolates its input still takes the interpolated coupling
        assert loop.coupling() == "interpolated"
        loop.plant.model_description.coSimulation.canInterpolateInputs = False
        assert loop.coupling() == "held"


REDUCED = """
[plant]
fmu = "{fmu}"
output = "y"
performance = "{performance}"
energy = "E"
{controller}
[parameters]
{parameters}
[uncertainty]
samples = 3
validation_factor = 2
[uncertainty.parameters.{name}]
range = [{low}, {high}]
[manoeuvre]
final_time = {T}
[filter]
impulses = 4
[design]
methods = [{methods}]
starts = 2
seed = 3
max_iterations = 8
[execution]
workers = 2
"""
DESIGNS = {
    "oscillator": dict(name="k", low=0.7, high=1.3, T=12.0, gains="kp = 5.0\nkd = 0.1",
                       # the loop's energy (Eq. 33) on both sides: E closed here is the
                       # plant's plus the PD's spring, the compiled-in FMU's E
                       compiled=("ThreeMassOscillator.fmu", "E"),
                       bare=("ThreeMassOscillatorPlant.fmu", "E"),
                       methods=("energy", "modal", "observability", "direct")),
    "crane": dict(name="ratio", low=3.0, high=7.0, T=6.0, gains="kp = 10.0\nkd = 1.0",
                  compiled=("DoublePendulumCrane.fmu", "F"),
                  bare=("DoublePendulumCranePlant.fmu", "F"),
                  methods=("energy", "modal", "observability")),
}


@pytest.mark.parametrize("case", DESIGNS)
def test_designs_from_the_bare_plant_reach_the_compiled_in_designs(tmp_path, case):
    """The same reduced spec on both sides: every method's worst design cost from the bare
    plant closed here is the compiled-in loop's within 1e-6 relative."""
    from cosim.report.html import render
    from cosim.report.outputs import results_document
    from cosim.study.run import run_study

    d = DESIGNS[case]
    worst = {}
    for side in ("compiled", "bare"):
        fmu, performance = d[side]
        controller = ("[controller]\nkind = \"pd\"\nactuator = \"force\"\nposition = "
                      f"\"drive_pos\"\nvelocity = \"drive_vel\"\n{d['gains']}\n"
                      if side == "bare" else "")
        parameters = ("l2 = 0.3\n" if case == "crane" else "") + (
            d["gains"] + "\n" if side == "compiled" else "")
        path = tmp_path / f"{side}.toml"
        path.write_text(REDUCED.format(
            fmu=(FMUS / fmu).as_posix(), performance=performance, controller=controller,
            parameters=parameters, name=d["name"], low=d["low"], high=d["high"], T=d["T"],
            methods=", ".join(f'"{m}"' for m in d["methods"])))
        study = run_study(load_spec(path))
        worst[side] = {m: r.worst for m, r in study.designs.items()}
        if side == "bare":
            assert set(study.actuator) >= set(d["methods"]) and study.coupling is None
            document = results_document(study)
            assert document["controller"]["coupling"] == "exact (Model Exchange)"
            for entry in document["shapers"]:
                demand = study.actuator[entry["label"]]
                assert entry["actuator"]["peak"] == demand.peak > 0
                assert entry["actuator"]["worst_sample"] == demand.parameters
            assert 'id="actuator-table"' in render(study, [])
    for method in d["methods"]:
        assert worst["bare"][method] == pytest.approx(worst["compiled"][method], rel=1e-6), method


def test_an_uncertain_gain_is_set_per_sample_like_a_parameter():
    """``[uncertainty.parameters.kp]``: a sample's kp goes to the controller, and the loop is
    the compiled-in one with that kp; a gain that is not positive is refused."""
    spec = load_spec(SPECS / "oscillator-plant.toml")
    loop, twin, shaper, T = loop_and_reference(
        "oscillator", controller=dataclasses.replace(spec.controller, kp=None))
    with loop, twin:
        with pytest.raises(Exception, match="kp = None must be a positive number"):
            loop.run(shaper, T)
        loop.set_parameters({"kp": 6.5, "k": 0.8})
        twin.set_parameters({"kp": 6.5, "k": 0.8})
        assert loop.variable("kp", "parameter").start is None
        assert worst(loop.run(shaper, T).states, twin.run(shaper, T).states,
                     twin.states) <= AGREEMENT
        with pytest.raises(Exception, match="controller gain kd must be a positive number"):
            loop.set_parameters({"kd": -0.1})


def test_a_saturated_loop_short_of_the_reference_says_so():
    from cosim.robust.demand import ActuatorDemand, CouplingAccuracy, short_note

    short = ActuatorDemand({"k": 0.7}, 2.0, 3.4, 0.057, 2.0, 1.0)
    assert short.short_of_reference and not short.reached
    assert "cannot reach the reference by T" in short_note("step", short)
    assert "k = 0.7" in short_note("step", short)
    fits = ActuatorDemand({"k": 0.7}, 1.5, 0.0, 0.057, 2.0, 1.0)  # never saturated
    assert not fits.short_of_reference
    assert CouplingAccuracy(0.05, 0.2, 0.1, "the Model Exchange loop", True).order == pytest.approx(1.0)


def test_without_a_compiler_the_loop_runs_in_python_and_says_so(tmp_path):
    """A fresh machine without cc, gcc or clang: the compiled loop cannot be built, and the
    loop still runs (in Python) after one warning that says why."""
    import os
    import subprocess
    import sys

    script = (
        "import warnings\n"
        "from cosim.control.loop import ClosedLoop\n"
        "from cosim.fmi.plant import Plant\n"
        "from cosim.shapers.filter import Shaper\n"
        "from cosim.spec.reader import load_spec\n"
        f"spec = load_spec({str(SPECS / 'oscillator-plant.toml')!r})\n"
        "loop = ClosedLoop(Plant(spec.fmu, interface='ModelExchange'), spec.controller, owns=True)\n"
        "with warnings.catch_warnings(record=True) as caught:\n"
        "    warnings.simplefilter('always')\n"
        "    x1 = loop.run(Shaper.step(), 2.0).states['x1']\n"
        "print(x1)\n"
        "print([str(w.message) for w in caught])\n")
    env = {**os.environ, "PATH": str(tmp_path), "XDG_CACHE_HOME": str(tmp_path / "cache"),
           "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    env.pop("CC", None)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          env=env, timeout=120)
    assert done.returncode == 0, done.stderr
    x1, messages = done.stdout.strip().splitlines()
    with Plant(FMUS / "ThreeMassOscillator.fmu") as twin:
        assert float(x1) == pytest.approx(twin.run(Shaper.step(), 2.0).states["x1"], abs=1e-7)
    assert "compiled closed loop is unavailable (no C compiler found" in messages
    assert "runs in Python" in messages


@pytest.mark.parametrize("interface", ["ModelExchange", "CoSimulation"])
def test_an_fmi3_plant_is_closed_by_the_python_loop(foreign_fmus, interface):
    """SpringChain3 is the bundled oscillator's equations as FMI 3.0 under other names: closed
    again by a PD on its input, it ends where the FMI 2.0 oscillator closed alike does (the
    compiled loop there, the Python loop here)."""
    names = {"x1": "pos_first", "x2": "pos_middle", "x3": "pos_last", "v1": "vel_first",
             "v2": "vel_middle", "v3": "vel_last"}
    two = ClosedLoop(Plant(FMUS / "ThreeMassOscillator.fmu", interface=interface),
                     Controller("pd", "r", "x1", "v1", 2.0, 0.3, step=0.01), "E", owns=True)
    three = ClosedLoop(Plant(foreign_fmus["SpringChain3"], interface=interface),
                       Controller("pd", "target", "pos_first", "vel_first", 2.0, 0.3, step=0.01),
                       "stored_energy", owns=True)
    runs._WARNED.discard("fmi3")  # warned once per process: make this test see it
    with two, three:
        a = two.run(Shaper.step(), 12.0)
        with pytest.warns(RuntimeWarning, match="FMI 3.0 FMU .* the loop runs in Python"):
            b = three.run(Shaper.step(), 12.0)
    assert max(abs(a.states[n] - b.states[m]) for n, m in names.items()) <= 1e-7
    assert b.outputs["stored_energy"] == pytest.approx(a.outputs["E"], abs=1e-7)


@pytest.mark.parametrize("case", CASES)
def test_the_settle_window_after_T_is_the_compiled_in_loops(case):
    """The run continues past T with r held (the residual vibration, cosim.run.settle): the closed
    loop's residual and settling time are the compiled-in loop's, through the window each one's
    own linearization gives."""
    from cosim.modes.model import settle_model
    from cosim.run.settle import window_for

    loop, twin, shaper, T = loop_and_reference(case)
    parameters = CASES[case][3]
    with loop, twin:
        windows = [window_for(settle_model(p, parameters, "y", 1.0), "y", 0.02)
                   for p in (loop, twin)]
        assert windows[0].duration == pytest.approx(windows[1].duration, rel=1e-9)
        closed = loop.run(shaper, T, window=windows[0]).residual
        compiled = twin.run(shaper, T, window=windows[1]).residual
    assert closed.peak == pytest.approx(compiled.peak, rel=1e-6, abs=1e-9)
    assert closed.settling_time == pytest.approx(compiled.settling_time, abs=1e-6)


@pytest.mark.parametrize("interface", ["ModelExchange", "CoSimulation"])
def test_an_output_expression_is_evaluated_in_the_settle_window(interface):
    """``output`` may be an expression (cosim.common.expression): the window evaluates it at every
    point instead of reading an FMU variable. The residual max |y - y_f| over the window is
    linear in y, so ``2*y`` gives twice the residual of ``y`` (band doubled: the same settling
    time), and ``y - r`` (r held at its final value) the same as ``y``; both for the loop closed
    here and for a plant run (cosim.fmi.plant)."""
    from cosim.modes.model import settle_model
    from cosim.run.settle import window_for

    loop, twin, shaper, T = loop_and_reference("oscillator", interface)
    parameters = CASES["oscillator"][3]
    with loop, twin:
        for plant in (loop, twin):
            model = {text: settle_model(plant, parameters, text, 1.0)
                     for text in ("y", "2*y", "y - r")}
            plain, double, shifted = (
                plant.run(shaper, T, window=window_for(model[text], text, band)).residual
                for text, band in (("y", 0.02), ("2*y", 0.04), ("y - r", 0.02)))
            assert plain.peak > 1e-4  # a residual worth comparing
            assert double.peak == pytest.approx(2 * plain.peak, rel=1e-9)
            assert double.settling_time == pytest.approx(plain.settling_time, abs=1e-9)
            assert shifted.peak == pytest.approx(plain.peak, rel=1e-9, abs=1e-12)
