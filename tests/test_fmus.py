"""The bundled plant FMUs (README: "The bundled plants") against the paper and closed forms.

Reference: Kumar & Singh (2010), Sect. 5-6; equation numbers below are the paper's.
All checks drive the FMUs through fmpy directly.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Model,
    FMU2Slave,
    defaultCallbacks,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.validation import validate_fmu
from scipy.linalg import expm

FMUS = Path(__file__).resolve().parent.parent / "fmus"
OSC = FMUS / "ThreeMassOscillator.fmu"
CRANE = FMUS / "DoublePendulumCrane.fmu"
G = 9.81


# ----------------------------------------------------------------------------- helpers

@pytest.fixture(scope="module")
def unzipped(tmp_path_factory):
    out = {}
    for fmu in (OSC, CRANE):
        d = tmp_path_factory.mktemp(fmu.stem)
        fmpy.extract(str(fmu), str(d))
        out[fmu.stem] = (d, read_model_description(str(d)))
    return out


class Logged:
    """FMI callbacks that record the FMU's log messages."""

    def __init__(self):
        self.messages: list[tuple[int, str]] = []
        self._logger = fmi2CallbackLoggerTYPE(self._log)
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = self._logger
        self.callbacks.allocateMemory = defaultCallbacks.allocateMemory
        self.callbacks.freeMemory = defaultCallbacks.freeMemory

    def _log(self, env, instance, status, category, message):
        self.messages.append((status, message.decode()))

    def text(self):
        return "\n".join(m for _, m in self.messages)


def open_fmu(unzipped, name, kind="cs", log=None):
    d, md = unzipped[name]
    cls = FMU2Slave if kind == "cs" else FMU2Model
    ident = (md.coSimulation if kind == "cs" else md.modelExchange).modelIdentifier
    fmu = cls(guid=md.guid, unzipDirectory=str(d), modelIdentifier=ident, instanceName="t")
    fmu.instantiate(callbacks=log.callbacks if log else None)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return fmu, vr


def cs_run(fmu, vr, params, r, times, outputs, tol=None):
    """Initialise with params, hold r, step to each of times, return rows of outputs."""
    fmu.setupExperiment(tolerance=tol)
    fmu.enterInitializationMode()
    if params:
        fmu.setReal([vr[k] for k in params], list(params.values()))
    fmu.setReal([vr["r"]], [r])
    fmu.exitInitializationMode()
    out_vr = [vr[n] for n in outputs]
    rows = [fmu.getReal(out_vr)]
    t = 0.0
    for t1 in times[1:]:
        fmu.doStep(t, t1 - t)
        t = t1
        rows.append(fmu.getReal(out_vr))
    return np.array(rows)


def osc_matrices(k, m=(1.0, 1.0, 1.0), kp=5.0, kd=0.1):
    """Closed loop of Eq. 8 with u = kp (r - x1) - kd v1 (the model of Eq. 37), state
    (x1, x2, x3, v1, v2, v3): dz/dt = A z + B r."""
    Mm = np.diag(m)
    K = k * np.array([[1.0, -1, 0], [-1, 2, -1], [0, -1, 1]])
    D = np.array([[1.0], [0], [0]])
    Minv = np.linalg.inv(Mm)
    A = np.block([[np.zeros((3, 3)), np.eye(3)],
                  [-Minv @ (K + kp * D @ D.T), -Minv @ (kd * D @ D.T)]])
    B = np.concatenate([np.zeros(3), (Minv @ D)[:, 0] * kp])
    return A, B


CRANE_DEFAULTS = {"m": 8.0, "m1": 0.5, "m2": 6.0, "l2": 0.3, "ratio": 5.0, "l1c": 0.1,
                  "I1": 0.0008, "I2": 0.06, "a": 1.0, "g": 9.81, "kp": 10.0, "kd": 1.0}


def crane_c(p):
    """c_ij of Eqs. 39-41 as written in the paper."""
    l1 = p["ratio"] * p["l2"]
    L = l1 + p["l1c"]
    m1, m2, l2, g = p["m1"], p["m2"], p["l2"], p["g"]
    return {
        "c11": p["m"] + m1 + m2, "c12": m1 * l1 + m2 * L, "c13": m2 * l2,
        "c21": m1 * l1 + m2 * L, "c22": m1 * l1**2 + m2 * L**2 + p["I1"], "c23": m2 * l2 * L,
        "c24": m1 * g * l1 + m2 * g * L, "c31": m2 * l2, "c32": m2 * l2 * L,
        "c33": m2 * l2**2 + p["I2"], "c34": m2 * g * l2, "L": L, "l1": l1}


def crane_linear(p):
    """Eqs. 39-41 with u = kp (r - x) - kd v, state (x, th1, th2, v, w1, w2)."""
    c = crane_c(p)
    Mm = np.array([[c["c11"], c["c12"], c["c13"]],
                   [c["c21"], c["c22"], c["c23"]],
                   [c["c31"], c["c32"], c["c33"]]])
    K = np.diag([p["kp"], c["c24"], c["c34"]])
    C = np.diag([p["a"] + p["kd"], 0.0, 0.0])
    Minv = np.linalg.inv(Mm)
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-Minv @ K, -Minv @ C]])
    B = np.concatenate([np.zeros(3), Minv @ np.array([p["kp"], 0.0, 0.0])])
    return A, B


def crane_python(p, s, r):
    """Independent Python evaluation of the documented crane quantities at state s."""
    c = crane_c(p)
    x, th1, th2, v, w1, w2 = s
    L, l2, m2 = c["L"], p["l2"], p["m2"]
    Mm = np.array([[c["c11"], c["c12"] * np.cos(th1), c["c13"] * np.cos(th2)],
                   [c["c12"] * np.cos(th1), c["c22"], c["c23"] * np.cos(th1 - th2)],
                   [c["c13"] * np.cos(th2), c["c23"] * np.cos(th1 - th2), c["c33"]]])
    u = p["kp"] * (r - x) - p["kd"] * v
    b = np.array([u - p["a"] * v + c["c12"] * np.sin(th1) * w1**2 + c["c13"] * np.sin(th2) * w2**2,
                  -c["c23"] * np.sin(th1 - th2) * w2**2 - c["c24"] * np.sin(th1),
                  c["c23"] * np.sin(th1 - th2) * w1**2 - c["c34"] * np.sin(th2)])
    qdd = np.linalg.solve(Mm, b)
    y = L * th1 + l2 * th2                                               # Eq. 42
    PE = m2 * p["g"] * (L * (1 - np.cos(th1)) + l2 * (1 - np.cos(th2)))  # Eq. 43
    xd = L * np.cos(th1) * w1 + l2 * np.cos(th2) * w2                    # d/dt of Eq. 45
    yd = L * np.sin(th1) * w1 + l2 * np.sin(th2) * w2                    # d/dt of Eq. 46
    KE = 0.5 * (m2 * (xd**2 + yd**2) + p["I2"] * w2**2)                  # Eq. 44
    # E straight from the documented Lagrangian (positions of link 1 and payload centres)
    l1 = c["l1"]
    v1 = np.array([v + l1 * np.cos(th1) * w1, l1 * np.sin(th1) * w1])
    v2 = np.array([v + L * np.cos(th1) * w1 + l2 * np.cos(th2) * w2,
                   L * np.sin(th1) * w1 + l2 * np.sin(th2) * w2])
    T = (0.5 * p["m"] * v**2 + 0.5 * p["m1"] * v1 @ v1 + 0.5 * p["I1"] * w1**2
         + 0.5 * m2 * v2 @ v2 + 0.5 * p["I2"] * w2**2)

    def V(a1, a2):
        return -p["m1"] * p["g"] * l1 * np.cos(a1) - m2 * p["g"] * (L * np.cos(a1) + l2 * np.cos(a2))

    E = T + V(th1, th2) - V(0.0, 0.0) + 0.5 * p["kp"] * (x - r) ** 2
    return {"y": y, "F": KE + PE, "E": E, "qdd": qdd}


# ----------------------------------------------------------------------------- (a) validation

@pytest.mark.parametrize("fmu", [OSC, CRANE], ids=lambda p: p.stem)
def test_validate_fmu(fmu):
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    assert md.fmiVersion == "2.0" and md.modelExchange and md.coSimulation
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    assert not md.coSimulation.needsExecutionTool


def test_variables_match_the_documented_ones(unzipped):
    _, md = unzipped["ThreeMassOscillator"]
    v = {x.name: x for x in md.modelVariables}
    assert {n: float(v[n].start) for n in ["m1", "m2", "m3", "k", "kp", "kd", "r"]} == {
        "m1": 1, "m2": 1, "m3": 1, "k": 1, "kp": 5, "kd": 0.1, "r": 0}
    assert [s.variable.name for s in md.outputs] == ["y", "F", "E"]
    assert [s.variable.name for s in md.derivatives] == [
        f"der({n})" for n in ["x1", "x2", "x3", "v1", "v2", "v3"]]
    assert float(md.defaultExperiment.stopTime) == 12
    _, md = unzipped["DoublePendulumCrane"]
    v = {x.name: x for x in md.modelVariables}
    assert {n: float(v[n].start) for n in CRANE_DEFAULTS} == CRANE_DEFAULTS
    assert v["l1"].causality == "calculatedParameter" and v["r"].causality == "input"
    assert [s.variable.name for s in md.outputs] == ["y", "F", "E"]
    assert [s.variable.name for s in md.derivatives] == [
        f"der({n})" for n in ["x", "theta1", "theta2", "v", "w1", "w2"]]
    assert float(md.defaultExperiment.stopTime) == 6
    assert all(x.description and x.unit for x in md.modelVariables)


def test_start_values_readable(unzipped):
    """Every start value of the XML is what the binary holds after instantiation; l1 = ratio*l2."""
    for name in unzipped:
        _, md = unzipped[name]
        fmu, vr = open_fmu(unzipped, name)
        for v in md.modelVariables:
            if v.start is not None:
                assert fmu.getReal([v.valueReference])[0] == float(v.start), v.name
        if name == "DoublePendulumCrane":
            assert fmu.getReal([vr["l1"]])[0] == pytest.approx(1.5, rel=1e-15)
        fmu.freeInstance()


# ----------------------------------------------------------------------------- (b) oscillator

STATES_OSC = ["x1", "x2", "x3", "v1", "v2", "v3"]


def osc_exact(k, times):
    A, B = osc_matrices(k)
    ze = -np.linalg.solve(A, B)  # equilibrium (1, 1, 1, 0, 0, 0) for r = 1
    assert np.allclose(ze, [1, 1, 1, 0, 0, 0], atol=1e-12)
    return np.array([ze + expm(A * t) @ (-ze) for t in times])


@pytest.mark.parametrize("k", [0.6, 1.0, 1.4])
@pytest.mark.parametrize("fmi_type,interval", [("ModelExchange", 0.1), ("CoSimulation", 3.0),
                                               ("CoSimulation", 0.1)])
def test_oscillator_step_response_closed_form(k, fmi_type, interval):
    # Step r: 0 -> 1 at t = 0 from rest; closed form z(t) = ze + expm(A t)(z0 - ze) of the
    # Eq. 8 + PD closed loop (Eq. 37's model).  Response amplitude is O(1) m, so 1e-6 absolute
    # is ~1e-6 relative, two orders above the integrators' tolerances (1e-10 / 1e-8 rel).
    res = fmpy.simulate_fmu(str(OSC), fmi_type=fmi_type, stop_time=12.0, output_interval=interval,
                            start_values={"k": k, "r": 1.0}, output=STATES_OSC,
                            relative_tolerance=1e-10 if fmi_type == "ModelExchange" else None)
    t = res["time"]
    assert t[-1] == pytest.approx(12.0) and len(t) == round(12.0 / interval) + 1
    got = np.column_stack([res[n] for n in STATES_OSC])
    want = osc_exact(k, t)
    assert np.abs(got - want).max() < 1e-6
    assert np.abs(want).max() > 0.5  # a real motion, not a trivially small one


# ----------------------------------------------------------------------------- (c) crane small angle

STATES_CRANE = ["x", "theta1", "theta2", "v", "w1", "w2"]


def crane_cs(unzipped, params, r, times, tol=None, outputs=STATES_CRANE):
    fmu, vr = open_fmu(unzipped, "DoublePendulumCrane")
    try:
        return cs_run(fmu, vr, params, r, times, outputs, tol)
    finally:
        fmu.terminate()
        fmu.freeInstance()


@pytest.mark.parametrize("ratio", [2.0, 5.0, 8.0])
def test_crane_small_angle_matches_eqs_39_41(unzipped, ratio):
    p = dict(CRANE_DEFAULTS, ratio=ratio)
    A, B = crane_linear(p)
    times = np.linspace(0.0, 6.0, 25)

    def linear(r):
        ze = -np.linalg.solve(A, B * r)
        return np.array([ze + expm(A * t) @ (-ze) for t in times])

    r = 1e-3
    got = crane_cs(unzipped, {"ratio": ratio}, r, times, tol=1e-10)
    want = linear(r)
    scale = np.abs(want).max(axis=0)
    rel = (np.abs(got - want).max(axis=0) / scale).max()
    # Angles here are ~1e-4 rad, so the neglected terms (sin th - th, cos th - 1, w^2) are a
    # relative O(theta^2) ~ 1e-8 of the motion; integration error at rtol 1e-10 is smaller.
    # 1e-6 leaves margin for both, and is far below the O(1e-3) large-step difference below.
    assert rel < 1e-6, rel

    r = 1.0
    got = crane_cs(unzipped, {"ratio": ratio}, r, times, tol=1e-10)
    want = linear(r)
    scale = np.abs(want).max(axis=0)
    rel_big = (np.abs(got - want).max(axis=0) / scale).max()
    # A 1 m step swings theta1 to a few 1e-2 rad: the nonlinearity is a relative O(theta^2)
    # ~ 1e-4..1e-3 effect, orders of magnitude above the integration tolerance.
    assert rel_big > 1e-5, rel_big
    # and the small-step discrepancy is the same nonlinearity scaled by (1e-3)^2: the error is
    # O(theta^2) relative, not integration error
    assert 0.2 < rel / (rel_big * 1e-6) < 5, (rel, rel_big)


# ----------------------------------------------------------------------------- (d) outputs

def test_crane_outputs_and_derivatives_random(unzipped):
    rng = np.random.default_rng(1)
    fmu, vr = open_fmu(unzipped, "DoublePendulumCrane", kind="me")
    for _ in range(20):
        p = {k: v * rng.uniform(0.5, 1.5) for k, v in CRANE_DEFAULTS.items()}
        s = rng.uniform(-1.5, 1.5, 6) * np.array([2.0, 1.0, 1.0, 1.0, 2.0, 2.0])
        r = rng.uniform(-2, 2)
        fmu.reset()
        fmu.setupExperiment()
        fmu.enterInitializationMode()
        fmu.setReal([vr[k] for k in p], list(p.values()))
        fmu.setReal([vr[n] for n in STATES_CRANE] + [vr["r"]], list(s) + [r])
        fmu.exitInitializationMode()
        y, F, E, l1 = fmu.getReal([vr["y"], vr["F"], vr["E"], vr["l1"]])
        want = crane_python(p, s, r)
        # closed-form expressions evaluated in double precision: agreement to ~1e-12 relative
        assert y == pytest.approx(want["y"], rel=1e-12, abs=1e-14)
        assert F == pytest.approx(want["F"], rel=1e-12)
        assert E == pytest.approx(want["E"], rel=1e-12)
        assert l1 == pytest.approx(p["ratio"] * p["l2"], rel=1e-15)
        buf = (ctypes.c_double * 6)()
        fmu.getDerivatives(buf, 6)
        dx = np.array(buf[:])
        d = np.array(fmu.getReal([vr[f"der({n})"] for n in STATES_CRANE]))
        assert np.allclose(d[:3], s[3:], rtol=0, atol=0)
        # a 3x3 solve: agreement to a few ulps times the condition number of M (< 1e3 here)
        assert np.allclose(d[3:], want["qdd"], rtol=1e-10, atol=1e-12 * np.abs(want["qdd"]).max())
        assert np.array_equal(dx, d)
    fmu.terminate()
    fmu.freeInstance()


def test_oscillator_outputs_random(unzipped):
    rng = np.random.default_rng(2)
    fmu, vr = open_fmu(unzipped, "ThreeMassOscillator", kind="me")
    names = ["m1", "m2", "m3", "k", "kp", "kd"]
    for _ in range(20):
        p = dict(zip(names, rng.uniform(0.3, 3.0, 6)))
        s = rng.uniform(-2, 2, 6)
        r = rng.uniform(-2, 2)
        fmu.reset()
        fmu.setupExperiment()
        fmu.enterInitializationMode()
        fmu.setReal([vr[k] for k in names], list(p.values()))
        fmu.setReal([vr[n] for n in STATES_OSC] + [vr["r"]], list(s) + [r])
        fmu.exitInitializationMode()
        y, F, E = fmu.getReal([vr["y"], vr["F"], vr["E"]])
        x1, x2, x3, v1, v2, v3 = s
        # Eq. 38 with the current r as target, Eq. 33 (D D^T picks x1)
        assert y == x3
        assert F == pytest.approx(0.5 * np.sqrt(v3**2 + (x3 - r) ** 2), rel=1e-12)
        E_want = (0.5 * (p["m1"] * v1**2 + p["m2"] * v2**2 + p["m3"] * v3**2)
                  + 0.5 * p["k"] * ((x1 - x2) ** 2 + (x2 - x3) ** 2) + 0.5 * p["kp"] * (x1 - r) ** 2)
        assert E == pytest.approx(E_want, rel=1e-12)
        A, B = osc_matrices(p["k"], (p["m1"], p["m2"], p["m3"]), p["kp"], p["kd"])
        d = np.array(fmu.getReal([vr[f"der({n})"] for n in STATES_OSC]))
        assert np.allclose(d, A @ s + B * r, rtol=1e-13, atol=1e-13)
    fmu.terminate()
    fmu.freeInstance()


# ----------------------------------------------------------------------------- directional derivatives

def test_oscillator_directional_derivative_exact(unzipped):
    fmu, vr = open_fmu(unzipped, "ThreeMassOscillator", kind="me")
    fmu.setupExperiment()
    fmu.enterInitializationMode()
    fmu.setReal([vr["k"]], [1.3])
    fmu.setReal([vr[n] for n in STATES_OSC] + [vr["r"]], [0.1, -0.2, 0.3, 0.4, -0.5, 0.6, 0.7])
    fmu.exitInitializationMode()
    A, B = osc_matrices(1.3)
    ders = [vr[f"der({n})"] for n in STATES_OSC]
    knowns = [vr[n] for n in STATES_OSC] + [vr["r"]]
    for j, known in enumerate(knowns):
        col = fmu.getDirectionalDerivative(ders, [known], [1.0])
        want = A[:, j] if j < 6 else B
        assert np.allclose(col, want, rtol=0, atol=1e-15)  # linear model: exact
    fmu.terminate()
    fmu.freeInstance()


@pytest.mark.parametrize("name,states", [("ThreeMassOscillator", STATES_OSC),
                                         ("DoublePendulumCrane", STATES_CRANE)])
def test_directional_derivative_vs_finite_differences(unzipped, name, states):
    fmu, vr = open_fmu(unzipped, name, kind="me")
    fmu.setupExperiment()
    fmu.enterInitializationMode()
    s0 = np.array([0.3, 0.7, -0.9, 0.4, -1.1, 1.3])
    fmu.setReal([vr[n] for n in states] + [vr["r"]], list(s0) + [0.5])
    fmu.exitInitializationMode()
    unknowns = [vr[f"der({n})"] for n in states] + [vr["y"], vr["F"], vr["E"]]
    knowns = [vr[n] for n in states] + [vr["r"]]
    z0 = np.concatenate([s0, [0.5]])
    for j in range(7):
        seed = np.zeros(7)
        seed[j] = 1.0
        exact = np.array(fmu.getDirectionalDerivative(unknowns, knowns, list(seed)))
        h = 1e-6
        vals = []
        for sgn in (1, -1):
            z = z0 + sgn * h * seed
            fmu.setContinuousStates((ctypes.c_double * 6)(*z[:6]), 6)
            fmu.setReal([vr["r"]], [z[6]])
            vals.append(np.array(fmu.getReal(unknowns)))
        fd = (vals[0] - vals[1]) / (2 * h)
        fmu.setContinuousStates((ctypes.c_double * 6)(*s0), 6)
        fmu.setReal([vr["r"]], [0.5])
        # central differences: truncation O(h^2) ~ 1e-12, rounding ~ 1e-16/h ~ 1e-10
        assert np.allclose(exact, fd, rtol=1e-7, atol=1e-7), (j, exact, fd)
    fmu.terminate()
    fmu.freeInstance()


# ----------------------------------------------------------------------------- (e) energy

def test_crane_energy_conserved_without_damping(unzipped):
    # kd = a = 0: dE/dt = -(kd + a) v^2 = 0 along solutions of the Lagrangian EOM, so any drift
    # is integration error (rtol 1e-8 per step) or a mismatch between EOM and E.
    times = np.linspace(0.0, 10.0, 21)
    E = crane_cs(unzipped, {"kd": 0.0, "a": 0.0}, 1.0, times, outputs=["E", "theta1"])
    assert np.abs(E[:, 1]).max() > 0.05  # large swing: the nonlinear terms matter
    assert E[0, 0] == pytest.approx(5.0, rel=1e-15)  # 0.5 kp (x - r)^2 at rest
    assert np.abs(E[:, 0] - E[0, 0]).max() < 1e-7 * E[0, 0]


def test_crane_energy_nonincreasing_with_damping(unzipped):
    times = np.linspace(0.0, 10.0, 201)
    E = crane_cs(unzipped, {}, 1.0, times, outputs=["E"])[:, 0]
    # dE/dt = -(kd + a) v^2 <= 0; allow integration noise of 1e-9 relative per interval
    assert np.all(np.diff(E) <= 1e-9 * E[0])
    assert E[-1] < 0.5 * E[0]


def test_oscillator_energy_nonincreasing(unzipped):
    fmu, vr = open_fmu(unzipped, "ThreeMassOscillator")
    E = cs_run(fmu, vr, {}, 1.0, np.linspace(0, 12, 121), ["E"])[:, 0]
    # Eq. 36: dV/dt = -kd v1^2 <= 0
    assert np.all(np.diff(E) <= 1e-9 * E[0]) and E[-1] < E[0]
    fmu.freeInstance()


# ----------------------------------------------------------------------------- (f) reset, state

@pytest.mark.parametrize("name", ["ThreeMassOscillator", "DoublePendulumCrane"])
def test_reset_and_fmu_state(unzipped, name):
    fmu, vr = open_fmu(unzipped, name)
    outs = ["y", "F", "E"]
    times = np.linspace(0.0, 4.0, 9)
    first = cs_run(fmu, vr, {"kp": 7.0}, 1.0, times, outs)
    fmu.reset()
    # after reset the start values are back (kp default) and a new run is bit-identical
    assert fmu.getReal([vr["kp"]])[0] != 7.0
    again = cs_run(fmu, vr, {"kp": 7.0}, 1.0, times, outs)
    assert np.array_equal(first, again)

    # save at t=4, run on, restore, re-run: identical
    state = fmu.getFMUstate()
    out_vr = [vr[n] for n in outs]

    def run_on():
        rows = []
        for t in (4.0, 5.0, 6.5):
            fmu.doStep(t, {4.0: 1.0, 5.0: 1.5, 6.5: 2.0}[t])
            rows.append(fmu.getReal(out_vr))
        return np.array(rows)

    a = run_on()
    fmu.setFMUstate(state)
    assert np.array_equal(fmu.getReal(out_vr), again[-1])
    b = run_on()
    assert np.array_equal(a, b)

    # serialize / deserialize round trip
    data = fmu.serializeFMUstate(state)
    assert len(data) > 0
    state2 = fmu.deSerializeFMUstate(data)
    assert fmu.serializeFMUstate(state2) == data
    fmu.setFMUstate(state2)
    assert np.array_equal(run_on(), a)
    fmu.freeFMUstate(state)
    fmu.freeFMUstate(state2)
    fmu.terminate()
    fmu.freeInstance()


def test_step_size_carried_and_splitting_consistent(unzipped):
    """One doStep over 12 s equals many small doSteps to the integration tolerance."""
    fmu, vr = open_fmu(unzipped, "ThreeMassOscillator")
    one = cs_run(fmu, vr, {}, 1.0, [0.0, 12.0], STATES_OSC)[-1]
    fmu.reset()
    many = cs_run(fmu, vr, {}, 1.0, list(np.linspace(0.0, 12.0, 241)), STATES_OSC)[-1]
    want = osc_exact(1.0, [12.0])[0]
    assert np.abs(one - want).max() < 1e-6 and np.abs(many - want).max() < 1e-6
    fmu.freeInstance()


# ----------------------------------------------------------------------------- error paths

def test_error_paths(unzipped):
    log = Logged()
    fmu, vr = open_fmu(unzipped, "DoublePendulumCrane", log=log)
    fmu.setupExperiment()
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    with pytest.raises(FMICallException):
        fmu.setReal([vr["m2"]], [7.0])  # fixed parameter after initialization
    assert "fixed parameter m2 cannot be set after initialization" in log.text()
    fmu.setReal([vr["kp"]], [12.0])  # tunable: allowed
    with pytest.raises(FMICallException):
        fmu.getReal([9999])
    assert "unknown value reference 9999" in log.text()
    with pytest.raises(FMICallException):
        fmu.setReal([vr["y"]], [1.0])
    assert "variable y cannot be set" in log.text()
    with pytest.raises(FMICallException):
        fmu.setReal([vr["l1"]], [1.0])
    with pytest.raises(FMICallException):
        fmu.getDirectionalDerivative([vr["E"]], [vr["m"]], [1.0])
    assert "known m is not a state or input" in log.text()
    with pytest.raises(FMICallException):
        fmu.doStep(3.0, 1.0)  # communication point does not match the FMU time
    with pytest.raises(FMICallException):
        fmu.doStep(0.0, -1.0)
    fmu.terminate()
    fmu.freeInstance()


@pytest.mark.parametrize("name,param,value,message", [
    ("DoublePendulumCrane", "m2", -6.0, "m2 = -6 must be positive"),
    ("DoublePendulumCrane", "ratio", 0.0, "ratio = 0 must be positive"),
    ("DoublePendulumCrane", "I2", -0.1, "I2 = -0.1 must be nonnegative"),
    ("ThreeMassOscillator", "m3", 0.0, "mass m3 = 0 must be positive"),
])
def test_invalid_parameters_rejected_at_initialization(unzipped, name, param, value, message):
    log = Logged()
    fmu, vr = open_fmu(unzipped, name, log=log)
    fmu.setupExperiment()
    fmu.enterInitializationMode()
    fmu.setReal([vr[param]], [value])
    with pytest.raises(FMICallException):
        fmu.exitInitializationMode()
    assert message in log.text()
    assert any(status == 3 for status, _ in log.messages)  # fmi2Error
    fmu.freeInstance()


def test_bad_tolerance_and_serialized_state(unzipped):
    log = Logged()
    fmu, _ = open_fmu(unzipped, "ThreeMassOscillator", log=log)
    with pytest.raises(FMICallException):
        fmu.setupExperiment(tolerance=-1.0)
    assert "tolerance" in log.text()
    fmu.setupExperiment()
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    with pytest.raises(FMICallException):
        fmu.deSerializeFMUstate(b"\x00" * 16)
    assert "wrong size" in log.text()
    fmu.freeInstance()
