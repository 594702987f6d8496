"""The bundled bare plants (fmus/ThreeMassOscillatorPlant.fmu, fmus/DoublePendulumCranePlant.fmu):
the bundled plants without their controller, against the FMUs with the PD compiled in.

Kumar & Singh (2010), Sect. 5: the collocated PD u = kp (r - position) - kd velocity closes a plant
with a rigid-body mode; Sect. 6.1 (Eq. 8) and 6.2 (Eqs. 39-41) are the two plants. Closing the
bare plant's loop here, with the paper's gains, must give the compiled-in FMU's equations: the
same right-hand side, the same Jacobian, the same trajectory, and an energy that differs by the
controller's virtual spring 0.5 kp (position - r)^2 alone (Eq. 33).
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Model, FMU2Slave
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp

FMUS = Path(__file__).resolve().parent.parent / "fmus"

#: bare plant -> (compiled-in twin, states, the paper's gains, final time of its spec)
PLANTS = {
    "ThreeMassOscillatorPlant": ("ThreeMassOscillator", ["x1", "x2", "x3", "v1", "v2", "v3"],
                                 {"kp": 5.0, "kd": 0.1}, 12.0),
    "DoublePendulumCranePlant": ("DoublePendulumCrane", ["x", "theta1", "theta2", "v", "w1", "w2"],
                                 {"kp": 10.0, "kd": 1.0}, 6.0),
}
#: a six-impulse shaper (amplitudes sum to 1), its times scaled to each plant's final time
AMPLITUDES = (0.2, 0.12, 0.33, 0.12, 0.04, 0.19)
FRACTIONS = (0.0, 0.27, 0.489, 0.673, 0.826, 1.0)
#: the uncertain parameter of each spec, at the ends of its range
UNCERTAIN = {"ThreeMassOscillatorPlant": ("k", (0.6, 1.4)),
             "DoublePendulumCranePlant": ("ratio", (2.0, 8.0))}


class Loaded:
    """One FMU instance through fmpy (Model Exchange or Co-Simulation), with its names."""

    def __init__(self, unzipped, name, kind, params):
        d, md = unzipped[name]
        cls = FMU2Model if kind == "me" else FMU2Slave
        ident = (md.modelExchange if kind == "me" else md.coSimulation).modelIdentifier
        self.fmu = cls(guid=md.guid, unzipDirectory=str(d), modelIdentifier=ident, instanceName=name)
        self.fmu.instantiate()
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.md = md
        self.fmu.setupExperiment(tolerance=1e-10)
        self.fmu.enterInitializationMode()
        if params:
            self.fmu.setReal([self.vr[k] for k in params], list(params.values()))
        self.fmu.exitInitializationMode()
        if kind == "me":
            self.fmu.enterContinuousTimeMode()
        self.n = md.numberOfContinuousStates
        self._x = (ctypes.c_double * self.n)()
        self._dx = (ctypes.c_double * self.n)()

    def get(self, *names):
        return self.fmu.getReal([self.vr[n] for n in names])

    def set(self, **values):
        self.fmu.setReal([self.vr[n] for n in values], list(values.values()))

    def set_states(self, x):
        self._x[:] = list(x)
        self.fmu.setContinuousStates(self._x, self.n)

    def derivatives(self):
        self.fmu.getDerivatives(self._dx, self.n)
        return np.array(self._dx[:])

    def jacobian(self, states, inputs):
        """d(derivatives)/d(states, inputs) column by column from the exact directional
        derivatives."""
        ders = [self.vr[f"der({s})"] for s in states]
        return np.column_stack([self.fmu.getDirectionalDerivative(ders, [self.vr[k]], [1.0])
                                for k in states + inputs])

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


@pytest.fixture(scope="module")
def unzipped(tmp_path_factory):
    out = {}
    for bare, (twin, *_) in PLANTS.items():
        for name in (bare, twin):
            d = tmp_path_factory.mktemp(name)
            fmpy.extract(str(FMUS / f"{name}.fmu"), str(d))
            out[name] = (d, read_model_description(str(d)))
    return out


def pd_force(gains, r, position, velocity):
    """The collocated PD law of Sect. 5 (Eq. 35 for the oscillator)."""
    return gains["kp"] * (r - position) - gains["kd"] * velocity


def closed_loop_rhs(bare: Loaded, gains, r):
    """Right-hand side of the bare plant closed by the PD through Model Exchange: the controller
    reads the plant's measured outputs drive_pos, drive_vel and drives its input force."""
    def f(t, x):
        bare.set_states(x)
        position, velocity = bare.get("drive_pos", "drive_vel")
        bare.set(force=pd_force(gains, r, position, velocity))
        return bare.derivatives()
    return f


def compiled_rhs(twin: Loaded, r):
    def f(t, x):
        twin.set_states(x)
        twin.set(r=r)
        return twin.derivatives()
    return f


def integrate_shaped(rhs_for, n, T):
    """Integrate from rest under the shaped reference: one DOP853 run (rtol = atol = 1e-12)
    between consecutive impulses, restarted at each switching time."""
    times = [f * T for f in FRACTIONS]
    x = np.zeros(n)
    r = 0.0
    for i, (t0, a) in enumerate(zip(times, AMPLITUDES)):
        r += a
        t1 = times[i + 1] if i + 1 < len(times) else None
        if t1 is None:
            break
        sol = solve_ivp(rhs_for(r), (t0, t1), x, method="DOP853", rtol=1e-12, atol=1e-12)
        assert sol.success
        x = sol.y[:, -1]
    return x, r


def compiled_cs_final(twin: Loaded, T):
    """The compiled-in FMU's own Co-Simulation run (its error-controlled Dormand-Prince at
    tolerance 1e-10), the input stepped at the impulse times."""
    times = [f * T for f in FRACTIONS]
    r = 0.0
    for i, a in enumerate(AMPLITUDES):
        r += a
        twin.set(r=r)
        if i + 1 < len(times):
            twin.fmu.doStep(times[i], times[i + 1] - times[i])
    return np.array(twin.get(*PLANTS[twin.md.modelName + "Plant"][1])), r


# ----------------------------------------------------------------------------- interface

@pytest.mark.parametrize("bare", PLANTS)
def test_bare_plant_interface(unzipped, bare):
    twin, states, gains, T = PLANTS[bare]
    assert validate_fmu(str(FMUS / f"{bare}.fmu")) == []
    _, md = unzipped[bare]
    _, md_twin = unzipped[twin]
    assert md.fmiVersion == "2.0" and md.modelExchange and md.coSimulation
    assert md.modelExchange.providesDirectionalDerivative
    assert md.coSimulation.canGetAndSetFMUstate
    assert [v.name for v in md.modelVariables if v.causality == "input"] == ["force"]
    outputs = [s.variable.name for s in md.outputs]
    assert {"y", "drive_pos", "drive_vel", "E"} <= set(outputs)
    assert [s.variable.name for s in md.derivatives] == [f"der({s})" for s in states]
    # the plant's parameters are the twin's without the controller's gains, same defaults
    params = {v.name: v.start for v in md.modelVariables if v.causality == "parameter"}
    twin_params = {v.name: v.start for v in md_twin.modelVariables if v.causality == "parameter"}
    assert params == {k: s for k, s in twin_params.items() if k not in gains}
    assert float(md.defaultExperiment.stopTime) == T
    assert all(v.description and v.unit for v in md.modelVariables)


# ----------------------------------------------------------------------------- equations

@pytest.mark.parametrize("bare", PLANTS)
def test_closed_equations_outputs_and_energy_at_random_states(unzipped, bare):
    """At random states, parameters and references: the bare plant driven by the PD has the
    compiled-in FMU's derivatives and outputs, and E_twin = E_plant + 0.5 kp (drive_pos - r)^2
    (Eq. 33's controller term; the crane's likewise)."""
    twin_name, states, gains, _ = PLANTS[bare]
    name, (low, high) = UNCERTAIN[bare]
    rng = np.random.default_rng(13)
    for value in (low, high):
        b = Loaded(unzipped, bare, "me", {name: value})
        t = Loaded(unzipped, twin_name, "me", {name: value, **gains})
        for _ in range(10):
            x = rng.uniform(-1.0, 1.0, 6)
            r = rng.uniform(-2.0, 2.0)
            f_bare = closed_loop_rhs(b, gains, r)(0.0, x)
            f_twin = compiled_rhs(t, r)(0.0, x)
            np.testing.assert_allclose(f_bare, f_twin, rtol=1e-13, atol=1e-13)
            position, velocity, E_plant = b.get("drive_pos", "drive_vel", "E")
            assert (position, velocity) == (x[0], x[3])
            (E_twin,) = t.get("E")
            spring = 0.5 * gains["kp"] * (position - r) ** 2
            assert E_plant + spring == pytest.approx(E_twin, rel=1e-13, abs=1e-14)
            for out in ("y", "F"):  # the oscillator's F needs r: the bare plant has none
                if out in b.vr:
                    assert b.get(out) == pytest.approx(t.get(out), rel=1e-14, abs=1e-15)
        b.close()
        t.close()


@pytest.mark.parametrize("bare", PLANTS)
def test_closed_loop_jacobian_from_exact_directional_derivatives(unzipped, bare):
    """A_cl = A_p + B_p K with K = -kp d(drive_pos)/dx - kd d(drive_vel)/dx, B_cl = kp B_p: the
    composition of the plant's and the controller's linearizations (Sect. 5) is the compiled-in
    FMU's Jacobian, exactly up to rounding, at rest and away from it (the crane is nonlinear)."""
    twin_name, states, gains, _ = PLANTS[bare]
    b = Loaded(unzipped, bare, "me", {})
    t = Loaded(unzipped, twin_name, "me", gains)
    for x in (np.zeros(6), np.array([0.3, 0.2, -0.4, 0.5, -0.7, 0.9])):
        r = 0.6
        b.set_states(x)
        position, velocity = b.get("drive_pos", "drive_vel")
        b.set(force=pd_force(gains, r, position, velocity))
        J = b.jacobian(states, ["force"])
        A_p, B_p = J[:, :6], J[:, 6]
        dpos = np.array([b.fmu.getDirectionalDerivative([b.vr["drive_pos"]], [b.vr[s]], [1.0])[0]
                         for s in states])
        dvel = np.array([b.fmu.getDirectionalDerivative([b.vr["drive_vel"]], [b.vr[s]], [1.0])[0]
                         for s in states])
        A_cl = A_p + np.outer(B_p, -gains["kp"] * dpos - gains["kd"] * dvel)
        B_cl = gains["kp"] * B_p
        t.set_states(x)
        t.set(r=r)
        Jt = t.jacobian(states, ["r"])
        np.testing.assert_allclose(A_cl, Jt[:, :6], rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(B_cl, Jt[:, 6], rtol=1e-13, atol=1e-13)
    b.close()
    t.close()


# ----------------------------------------------------------------------------- trajectories

@pytest.mark.parametrize("bare", PLANTS)
def test_closed_loop_final_states_match_compiled_in(unzipped, bare):
    """The bare plant closed by the PD through Model Exchange, integrated by DOP853 at 1e-12 under
    a six-impulse shaped reference, reaches the compiled-in FMU's final states at T: against the
    compiled-in Model Exchange equations under the same integrator, and against the compiled-in
    Co-Simulation (its own integrator at tolerance 1e-10), to 1e-7. The energies at T differ by
    the controller spring 0.5 kp (drive_pos - r_f)^2 alone, with the final reference r_f."""
    twin_name, states, gains, T = PLANTS[bare]
    name, (low, high) = UNCERTAIN[bare]
    for value in (low, high):
        b = Loaded(unzipped, bare, "me", {name: value})
        t = Loaded(unzipped, twin_name, "me", {name: value, **gains})
        cs = Loaded(unzipped, twin_name, "cs", {name: value, **gains})
        x_bare, r_f = integrate_shaped(lambda r, b=b: closed_loop_rhs(b, gains, r), 6, T)
        x_twin, _ = integrate_shaped(lambda r, t=t: compiled_rhs(t, r), 6, T)
        x_cs, r_cs = compiled_cs_final(cs, T)
        assert r_f == r_cs == pytest.approx(1.0, rel=1e-15)
        assert np.abs(x_bare).max() > 0.5  # a real move
        assert np.abs(x_bare - x_twin).max() < 1e-7
        assert np.abs(x_bare - x_cs).max() < 1e-7
        b.set_states(x_bare)
        b.set(force=pd_force(gains, r_f, x_bare[0], x_bare[3]))
        t.set_states(x_bare)
        t.set(r=r_f)
        (E_plant,), (E_twin,) = b.get("E"), t.get("E")
        assert E_plant + 0.5 * gains["kp"] * (x_bare[0] - r_f) ** 2 == pytest.approx(E_twin, rel=1e-12)
        (E_cs,) = cs.get("E")
        assert E_plant + 0.5 * gains["kp"] * (x_bare[0] - r_f) ** 2 == pytest.approx(E_cs, rel=1e-6, abs=1e-6)
        for f in (b, t, cs):
            f.close()


@pytest.mark.parametrize("bare", PLANTS)
def test_bare_plant_co_simulation_matches_model_exchange(unzipped, bare):
    """The bare plant's own Co-Simulation interface (open loop, constant force) integrates the
    same equations as its Model Exchange one."""
    _, states, _, T = PLANTS[bare]
    cs = Loaded(unzipped, bare, "cs", {})
    me = Loaded(unzipped, bare, "me", {})
    cs.set(force=0.8)
    cs.fmu.doStep(0.0, T / 2)
    got = np.array(cs.get(*states))

    def f(t, x):
        me.set_states(x)
        me.set(force=0.8)
        return me.derivatives()

    want = solve_ivp(f, (0.0, T / 2), np.zeros(6), method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
    assert np.abs(got - want).max() < 1e-7 * max(1.0, np.abs(want).max())
    cs.close()
    me.close()
