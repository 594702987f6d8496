"""The Modelica definitions of the two bundled plants (fmus/src/*/*.mo).

They are compiled and simulated with rumoca 0.10.2 and checked against
  * the README ("The bundled plants"): parameter names and defaults, states, outputs;
  * the closed-form solution of the oscillator (Kumar & Singh 2010, Eq. 8 with the PD law
    u = kp*(r - x1) - kd*v1), a matrix exponential;
  * the paper's small-angle crane equations, Eqs. 39-41, and the energy balance of Eq. 36;
  * the bundled FMUs fmus/ThreeMassOscillator.fmu and fmus/DoublePendulumCrane.fmu.

How rumoca is driven
--------------------
rumoca 0.10.2 cannot drive a time-varying input (``Model.simulate(inputs=...)`` raises
"time-varying inputs= are a fast-follower ... not yet available"), so each .mo file holds a
second class ``<Plant>Step = extends <Plant>(r = r_final)``: the reference bound to a parameter.
From the models' start values (rest at the origin) that is the response to a reference step
0 -> r_final at t = 0. The FMUs get the same reference as an input held at r_final from t = 0.

rumoca's accuracy (measured, see the constants below)
-----------------------------------------------------
``simulate`` without a config uses solver "auto" = BDF; its results are bit-identical to
``SimConfig(atol=1e-6)`` with any rtol in [1e-8, 1e-5], i.e. the default behaves like an
absolute tolerance of 1e-6 per step. Over these runs that accumulates to global errors of
~6e-4 (oscillator, 30 s) and ~1.7e-3 (crane, 10 s) -- too coarse to compare plants with.
The comparisons therefore use ``SimConfig(solver="rk-like", rtol=1e-10, atol=1e-10)``
(an explicit error-controlled Runge-Kutta), which converges: its error against the closed
form is <= 3e-9, and against a DOP853 solution at rtol 1e-11 about 1e-8 on the crane.
"""

from __future__ import annotations

from pathlib import Path

import fmpy
import numpy as np
import pytest
from scipy.integrate import simpson, solve_ivp
from scipy.linalg import expm

rumoca = pytest.importorskip("rumoca", reason="rumoca (the Modelica compiler) is not importable")

ROOT = Path(__file__).resolve().parents[1]
OSC_MO = ROOT / "fmus" / "src" / "ThreeMassOscillator" / "ThreeMassOscillator.mo"
CRANE_MO = ROOT / "fmus" / "src" / "DoublePendulumCrane" / "DoublePendulumCrane.mo"
OSC_FMU = ROOT / "fmus" / "ThreeMassOscillator.fmu"
CRANE_FMU = ROOT / "fmus" / "DoublePendulumCrane.fmu"

# the README, "The bundled plants": parameter defaults, states, outputs.
OSC_DEFAULTS = {"m1": 1.0, "m2": 1.0, "m3": 1.0, "k": 1.0, "kp": 5.0, "kd": 0.1}
OSC_STATES = ["x1", "x2", "x3", "v1", "v2", "v3"]
CRANE_DEFAULTS = {
    "m": 8.0, "m1": 0.5, "m2": 6.0, "l2": 0.3, "ratio": 5.0, "l1c": 0.1,
    "I1": 0.0008, "I2": 0.06, "a": 1.0, "g": 9.81, "kp": 10.0, "kd": 1.0,
}
CRANE_STATES = ["x", "theta1", "theta2", "v", "w1", "w2"]
OUTPUTS = ["y", "F", "E"]

# Tight rumoca settings used for every quantitative comparison (see module docstring).
TIGHT = {"solver": "rk-like", "rtol": 1e-10, "atol": 1e-10}

# Measured max abs errors (rumoca TIGHT vs closed form, 0..30 s, k = 0.6, 1, 1.4):
# states <= 2.6e-9 (velocities), positions <= 1.0e-9; bounds below leave ~4x margin.
TOL_CLOSED_FORM_TIGHT = 1e-8
# Default settings (BDF, atol 1e-6): measured 6.3e-4 (v1 at k = 1); bound 2e-3.
TOL_CLOSED_FORM_DEFAULT = 2e-3
# E(T) vs E(0) minus the dissipated energy (Simpson, dt = 0.01): measured <= 4.2e-9.
TOL_ENERGY_BALANCE = 1e-7
# rumoca TIGHT vs the independent Euler-Lagrange solution: measured <= 1.1e-8.
TOL_LAGRANGE = 1e-7


def tight():
    return rumoca.SimConfig(**TIGHT)


@pytest.fixture(scope="module")
def session():
    return rumoca.Session()


@pytest.fixture(scope="module")
def osc_step(session):
    return session.load(str(OSC_MO), model="ThreeMassOscillatorStep")


@pytest.fixture(scope="module")
def crane_step(session):
    return session.load(str(CRANE_MO), model="DoublePendulumCraneStep")


def columns(result, names):
    return {n: np.asarray(result[n], dtype=float) for n in names}


# ---------------------------------------------------------------------------------------------
# (a) compile, names and defaults
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize(
    "path, plant, defaults, states",
    [
        (OSC_MO, "ThreeMassOscillator", OSC_DEFAULTS, OSC_STATES),
        (CRANE_MO, "DoublePendulumCrane", CRANE_DEFAULTS, CRANE_STATES),
    ],
    ids=["oscillator", "crane"],
)
def test_compiles_with_the_documented_interface(session, path, plant, defaults, states):
    for name, r_is_free in [(plant, True), (plant + "Step", False)]:
        m = session.load(str(path), model=name)
        assert m.structure().is_balanced, name
        assert list(m.states.names) == states
        assert list(m.inputs.names) == ["r"]
        assert list(m.outputs.names) == OUTPUTS
        got = {p.name: p.value for p in m.parameters}
        for pname, value in defaults.items():
            assert pname in got, f"{name}: parameter {pname} missing"
            assert got[pname] == pytest.approx(value, rel=0, abs=0), (name, pname)
        if not r_is_free:
            assert got["r_final"] == 1.0
    if plant == "DoublePendulumCrane":
        # the documented calculated parameters exist (their values are bindings,
        # checked numerically in test_crane_calculated_lengths)
        assert {"l1", "L"} <= set(got)


def test_crane_calculated_lengths(crane_step):
    """l1 = ratio*l2 and L = l1 + l1c follow an overridden ratio: recover L from Eq. 42."""
    for ratio in (2.0, 8.0):
        res = crane_step.simulate(t=(0, 3), dt=0.05, params={"ratio": ratio}, config=tight())
        c = columns(res, ["theta1", "theta2", "y"])
        i = int(np.argmax(np.abs(c["theta1"])))
        L = (c["y"][i] - 0.3 * c["theta2"][i]) / c["theta1"][i]
        assert L == pytest.approx(ratio * 0.3 + 0.1, rel=1e-9)


# ---------------------------------------------------------------------------------------------
# (b) oscillator vs closed form
# ---------------------------------------------------------------------------------------------

def oscillator_closed_form(k, r, t, kp=5.0, kd=0.1):
    """States of Eq. 8 (unit masses) under u = kp*(r - x1) - kd*v1 for r stepped 0 -> r at t=0.

    With z = (x, xd): zd = A z + b r, A = [[0, I], [-(K + kp D D'), -kd D D']], b = (0, kp D).
    From z(0) = 0, z(t) = [e^{Aug t}]_{0:6, 6} r with Aug = [[A, b], [0, 0]].
    """
    K = k * np.array([[1.0, -1.0, 0.0], [-1.0, 2.0, -1.0], [0.0, -1.0, 1.0]])  # Eq. 8
    DDt = np.zeros((3, 3))
    DDt[0, 0] = 1.0
    aug = np.zeros((7, 7))
    aug[0:3, 3:6] = np.eye(3)
    aug[3:6, 0:3] = -(K + kp * DDt)
    aug[3:6, 3:6] = -kd * DDt
    aug[3, 6] = kp
    return np.array([expm(aug * ti)[:6, 6] * r for ti in t]).T


def oscillator_outputs(z, r, k, kp=5.0):
    x1, x2, x3, v1, v2, v3 = z
    return {
        "y": x3,
        "F": 0.5 * np.sqrt(v3**2 + (x3 - r) ** 2),  # Eq. 38
        "E": 0.5 * (v1**2 + v2**2 + v3**2)  # Eq. 33
        + 0.5 * k * ((x1 - x2) ** 2 + (x2 - x3) ** 2) + 0.5 * kp * (x1 - r) ** 2,
    }


@pytest.mark.parametrize("k, r_final", [(0.6, 1.0), (1.0, 1.0), (1.4, 1.0), (1.0, -0.5)])
def test_oscillator_matches_closed_form(osc_step, k, r_final):
    t_end, dt = 30.0, 0.05
    res = osc_step.simulate(t=(0, t_end), dt=dt, params={"k": k, "r_final": r_final},
                            config=tight())
    t = np.asarray(res.time)
    assert len(t) == round(t_end / dt) + 1 and t[-1] == pytest.approx(t_end)
    z = oscillator_closed_form(k, r_final, t)
    ref = dict(zip(OSC_STATES, z)) | oscillator_outputs(z, r_final, k)
    got = columns(res, OSC_STATES + OUTPUTS)
    tight_err = max(np.abs(got[n] - ref[n]).max() for n in ref)
    assert tight_err < TOL_CLOSED_FORM_TIGHT, tight_err

    # rumoca's default settings: within their documented (coarse) accuracy, and the tight
    # run is at least 1000x closer -- the remaining error is the solver's, not the model's.
    dflt = columns(osc_step.simulate(t=(0, t_end), dt=dt, params={"k": k, "r_final": r_final}),
                   OSC_STATES)
    dflt_err = max(np.abs(dflt[n] - ref[n]).max() for n in OSC_STATES)
    assert dflt_err < TOL_CLOSED_FORM_DEFAULT * abs(r_final), dflt_err
    assert tight_err < 1e-3 * dflt_err


def test_oscillator_energy_balance(osc_step):
    """Eq. 36: dE/dt = -kd v1^2 along the closed loop, so E(T) = E(0) - kd int v1^2 dt."""
    res = osc_step.simulate(t=(0, 20), dt=0.01, params={"k": 1.4}, config=tight())
    c = columns(res, ["v1", "E"])
    t = np.asarray(res.time)
    assert c["E"][0] == pytest.approx(0.5 * 5.0 * 1.0**2, abs=1e-12)  # all in the PD spring
    dissipated = 0.1 * simpson(c["v1"] ** 2, x=t)
    assert dissipated > 0.1  # a real test: a sizeable part of E(0) = 2.5 is dissipated
    # measured |residual| <= 4.2e-9 (solver + Simpson error)
    assert c["E"][-1] == pytest.approx(c["E"][0] - dissipated, abs=TOL_ENERGY_BALANCE)


# ---------------------------------------------------------------------------------------------
# crane: small-angle form is Eqs. 39-41, energy balance, and the nonlinearity matters
# ---------------------------------------------------------------------------------------------

def crane_linear(r, t, ratio=5.0, **over):
    """Eqs. 39-41 (small angles) with u = kp*(r - x) - kd*v, solved by DOP853, from rest."""
    p = CRANE_DEFAULTS | {"ratio": ratio} | over
    m, m1, m2, l2, g = p["m"], p["m1"], p["m2"], p["l2"], p["g"]
    l1 = ratio * l2
    L = l1 + p["l1c"]
    C = np.array([
        [m + m1 + m2, m1 * l1 + m2 * L, m2 * l2],                        # c11 c12 c13
        [m1 * l1 + m2 * L, m1 * l1**2 + m2 * L**2 + p["I1"], m2 * l2 * L],  # c21 c22 c23
        [m2 * l2, m2 * l2 * L, m2 * l2**2 + p["I2"]],                     # c31 c32 c33
    ])
    c24 = m1 * g * l1 + m2 * g * L
    c34 = m2 * g * l2
    Ci = np.linalg.inv(C)

    def rhs(_t, s):
        x, th1, th2, v, w1, w2 = s
        u = p["kp"] * (r - x) - p["kd"] * v
        acc = Ci @ np.array([u - p["a"] * v, -c24 * th1, -c34 * th2])  # Eqs. 39, 40, 41
        return [v, w1, w2, *acc]

    sol = solve_ivp(rhs, (0, t[-1]), np.zeros(6), t_eval=t, method="DOP853",
                    rtol=1e-11, atol=1e-13)
    return dict(zip(CRANE_STATES, sol.y))


def crane_run(crane_step, ratio, r_final, t_end=10.0, dt=0.05):
    res = crane_step.simulate(t=(0, t_end), dt=dt, params={"ratio": ratio, "r_final": r_final},
                              config=tight())
    return np.asarray(res.time), columns(res, CRANE_STATES + OUTPUTS)


@pytest.mark.parametrize("ratio", [2.0, 8.0])
def test_crane_small_angle_limit_is_eqs_39_41(crane_step, ratio):
    # 1 cm move: angles ~1e-3 rad. The large-angle terms are O(r^3), so the relative
    # difference max|nonlinear - linear| / r scales as r^2: measured 1.0e-2*r^2 .. 2.0e-2*r^2
    # for r = 0.01 .. 1 (2.0e-6 at r = 0.01, ratio 2). A wrong coefficient shows up at the
    # linear level: even dropping the tiny I1 = 0.0008 moves it by 3e-4 (ratio 8) .. 1.3e-2.
    r = 0.01
    t, nl = crane_run(crane_step, ratio, r)
    lin = crane_linear(r, t, ratio)
    err = max(np.abs(nl[n] - lin[n]).max() for n in CRANE_STATES) / r
    assert err < 1e-5, err


@pytest.mark.parametrize("ratio", [2.0, 5.0, 8.0])
def test_crane_nonlinearity_matters_for_1m_move(crane_step, ratio):
    # For the paper's 1 m move the large-angle terms shift the rates by ~1e-2 (measured:
    # 6.6e-3 .. 1.6e-2 in w2), ~1e6 times rumoca's error: the FMU comparison below separates
    # a nonlinear plant from a linearised one.
    t, nl = crane_run(crane_step, ratio, 1.0)
    lin = crane_linear(1.0, t, ratio)
    assert max(np.abs(nl[n] - lin[n]).max() for n in CRANE_STATES) > 5e-3


def documented_lagrangian(ratio):
    """T(q, qd) and V(q) as documented, literally: positions of the two centres of mass
    differentiated by hand, nothing else derived. Works on complex numbers (complex step)."""
    p = CRANE_DEFAULTS
    l2 = p["l2"]
    l1 = ratio * l2
    L = l1 + p["l1c"]

    def T(q, qd):
        _x, t1, t2 = q
        v, w1, w2 = qd
        # d/dt (x + l1 sin th1, -l1 cos th1) and d/dt (x + L sin th1 + l2 sin th2, -L cos th1 - ...)
        v1x, v1y = v + l1 * np.cos(t1) * w1, l1 * np.sin(t1) * w1
        v2x = v + L * np.cos(t1) * w1 + l2 * np.cos(t2) * w2
        v2y = L * np.sin(t1) * w1 + l2 * np.sin(t2) * w2
        return (0.5 * p["m"] * v**2 + 0.5 * p["m1"] * (v1x**2 + v1y**2) + 0.5 * p["I1"] * w1**2
                + 0.5 * p["m2"] * (v2x**2 + v2y**2) + 0.5 * p["I2"] * w2**2)

    def V(q):
        _x, t1, t2 = q
        return -p["m1"] * p["g"] * l1 * np.cos(t1) - p["m2"] * p["g"] * (L * np.cos(t1)
                                                                          + l2 * np.cos(t2))
    return T, V


def euler_lagrange_solution(ratio, r, t):
    """d/dt dT/dqd - dT/dq + dV/dq = (u - a v, 0, 0), evaluated numerically from T and V alone:
    M(q) by polarisation of the quadratic form T(q, .), and every partial derivative by the
    complex step (exact to rounding). Independent of the hand-derived equations in the .mo."""
    p = CRANE_DEFAULTS
    T, V = documented_lagrangian(ratio)
    eye = np.eye(3)
    h = 1e-30

    def mass(q):
        d = [T(q, eye[i]) for i in range(3)]
        return np.array([[2 * d[i] if i == j else T(q, eye[i] + eye[j]) - d[i] - d[j]
                          for j in range(3)] for i in range(3)])

    def rhs(_t, s):
        q, qd = s[:3], s[3:]
        mdot = mass(q + 1j * h * qd).imag / h  # dM/dt along the motion
        dT_dq = np.array([T(q + 1j * h * eye[k], qd).imag / h for k in range(3)])
        dV_dq = np.array([V(q + 1j * h * eye[k]).imag / h for k in range(3)])
        u = p["kp"] * (r - q[0]) - p["kd"] * qd[0]
        Q = np.array([u - p["a"] * qd[0], 0.0, 0.0])
        return np.concatenate([qd, np.linalg.solve(mass(q), Q - mdot @ qd + dT_dq - dV_dq)])

    sol = solve_ivp(rhs, (0, t[-1]), np.zeros(6), t_eval=t, method="DOP853",
                    rtol=1e-10, atol=1e-12)
    assert sol.success
    return dict(zip(CRANE_STATES, sol.y))


@pytest.mark.parametrize("ratio, r_final", [(2.0, 1.0), (5.0, 3.0)])
def test_crane_is_euler_lagrange_of_documented_lagrangian(crane_step, ratio, r_final):
    # 1 m: angles up to 0.13 rad; 3 m: up to 0.35 rad, where the large-angle terms are large.
    t, mo = crane_run(crane_step, ratio, r_final)
    ref = euler_lagrange_solution(ratio, r_final, t)
    assert np.abs(ref["theta2"]).max() > 0.1 * r_final
    err = max(np.abs(mo[n] - ref[n]).max() for n in CRANE_STATES)
    assert err < TOL_LAGRANGE * r_final, err


def crane_energy_terms(c, ratio, r):
    p = CRANE_DEFAULTS
    m, m1, m2, l2, g, I1, I2 = p["m"], p["m1"], p["m2"], p["l2"], p["g"], p["I1"], p["I2"]
    l1 = ratio * l2
    L = l1 + p["l1c"]
    th1, th2, v, w1, w2 = c["theta1"], c["theta2"], c["v"], c["w1"], c["w2"]
    # velocities straight from the documented Lagrangian (positions differentiated by hand)
    v1x, v1y = v + l1 * np.cos(th1) * w1, l1 * np.sin(th1) * w1
    dx2 = L * np.cos(th1) * w1 + l2 * np.cos(th2) * w2  # Eq. 45 differentiated
    dy2 = L * np.sin(th1) * w1 + l2 * np.sin(th2) * w2  # Eq. 46 differentiated
    T = (0.5 * m * v**2 + 0.5 * m1 * (v1x**2 + v1y**2) + 0.5 * I1 * w1**2
         + 0.5 * m2 * ((v + dx2) ** 2 + dy2**2) + 0.5 * I2 * w2**2)
    dV = m1 * g * l1 * (1 - np.cos(th1)) + m2 * g * (L * (1 - np.cos(th1)) + l2 * (1 - np.cos(th2)))
    PE = m2 * g * (L * (1 - np.cos(th1)) + l2 * (1 - np.cos(th2)))  # Eq. 43
    KE = 0.5 * (m2 * (dx2**2 + dy2**2) + I2 * w2**2)  # Eq. 44
    return {"y": L * th1 + l2 * th2,  # Eq. 42
            "F": KE + PE,
            "E": T + dV + 0.5 * p["kp"] * (c["x"] - r) ** 2}


@pytest.mark.parametrize("ratio, r_final", [(2.0, 1.0), (8.0, 0.7)])
def test_crane_outputs_and_energy_balance(crane_step, ratio, r_final):
    """Outputs are Eq. 42, Eqs. 43-46 and the documented E; and dE/dt = -(a + kd) v^2
    (the equations of motion conserve the T + V that make up E, up to the dissipation)."""
    t, c = crane_run(crane_step, ratio, r_final, t_end=8.0, dt=0.01)
    ref = crane_energy_terms(c, ratio, r_final)
    for n in OUTPUTS:
        assert np.abs(c[n] - ref[n]).max() < 1e-12 * max(1.0, np.abs(ref[n]).max()), n
    assert c["E"][0] == pytest.approx(0.5 * 10.0 * r_final**2, abs=1e-12)
    dissipated = (1.0 + 1.0) * simpson(c["v"] ** 2, x=t)
    assert dissipated > 0.4 * c["E"][0]
    # measured |residual| <= 4.2e-9 (solver + Simpson error)
    assert c["E"][-1] == pytest.approx(c["E"][0] - dissipated, abs=TOL_ENERGY_BALANCE)


# ---------------------------------------------------------------------------------------------
# (c) the Modelica models vs the bundled FMUs
# ---------------------------------------------------------------------------------------------

# Measured max abs differences rumoca(TIGHT) vs FMU (Co-Simulation at the FMU's default
# tolerance, 1e-8 relative, output every 0.05 s), over the six states and y, F, E:
#   oscillator, k = 0.6 / 1 / 1.4, 0..30 s:         2.6e-8 / 2.9e-8 / 2.9e-8  (v1, E)
#   crane, 0..10 s, ratio 2 / 5 / 8, 0.1 m step:    3.0e-9 / 1.2e-9 / 4.9e-10 (w2)
#                                    1 m step:      8.5e-8 / 6.4e-8 / 4.9e-8  (w2)
#                                    3 m step (r5): 2.1e-7                    (w2)
# The difference is the FMU's integration error: at relative_tolerance=1e-10 it falls to
# 8.9e-9 (ratio 2, 1 m), rumoca's own level against the Euler-Lagrange solution. It scales
# with the move, hence the crane bound per metre of move.
TOL_FMU_OSC = 1e-7
TOL_FMU_CRANE_PER_M = 3e-7


def fmu_run(path, start_values, r_final, t_end, dt, names, t_step=0.0):
    """FMU response to r = 0 before t_step, r_final from t_step on (fmpy input table)."""
    assert path.is_file(), f"{path} is missing: the bundled FMU has not been built"
    rows = [(0.0, r_final), (t_end, r_final)]
    if t_step > 0:
        rows = [(0.0, 0.0), (t_step, 0.0), (t_step, r_final), (t_end, r_final)]
    signal = np.array(rows, dtype=[("time", float), ("r", float)])
    res = fmpy.simulate_fmu(str(path), fmi_type="CoSimulation", start_values=start_values,
                            input=signal, output=names, stop_time=t_end, output_interval=dt)
    return np.asarray(res["time"]), {n: np.asarray(res[n], dtype=float) for n in names}


def compare(t_mo, mo, t_fmu, fm, names):
    assert len(t_fmu) == len(t_mo) and np.allclose(t_fmu, t_mo, atol=1e-9)
    return {n: float(np.abs(mo[n] - fm[n]).max()) for n in names}


@pytest.mark.parametrize(
    "path, mo_path, plant, defaults",
    [
        (OSC_FMU, OSC_MO, "ThreeMassOscillator", OSC_DEFAULTS),
        (CRANE_FMU, CRANE_MO, "DoublePendulumCrane", CRANE_DEFAULTS),
        (ROOT / "fmus" / "ThreeMassOscillatorPlant.fmu",
         ROOT / "fmus" / "src" / "ThreeMassOscillatorPlant" / "ThreeMassOscillatorPlant.mo",
         "ThreeMassOscillatorPlant", {k: OSC_DEFAULTS[k] for k in ("m1", "m2", "m3", "k")}),
        (ROOT / "fmus" / "DoublePendulumCranePlant.fmu",
         ROOT / "fmus" / "src" / "DoublePendulumCranePlant" / "DoublePendulumCranePlant.mo",
         "DoublePendulumCranePlant", {k: v for k, v in CRANE_DEFAULTS.items() if k not in ("kp", "kd")}),
    ],
    ids=["oscillator", "crane", "oscillator-plant", "crane-plant"],
)
def test_fmu_interface_matches_modelica(session, path, mo_path, plant, defaults):
    assert path.is_file(), f"{path} is missing: the bundled FMU has not been built"
    md = fmpy.read_model_description(str(path))
    mo = session.load(str(mo_path), model=plant)
    by_name = {v.name: v for v in md.modelVariables}
    params = {v.name: float(v.start) for v in md.modelVariables if v.causality == "parameter"}
    mo_values = {p.name: p.value for p in mo.parameters}
    assert params == {n: mo_values[n] for n in params} == defaults
    assert [v.name for v in md.modelVariables if v.causality == "input"] == list(mo.inputs.names)
    assert [v.name for v in md.modelVariables if v.causality == "output"] == list(mo.outputs.names)
    assert all(n in by_name for n in mo.states.names)
    assert [d.variable.name for d in md.derivatives] == [
        f"der({n})" for n in mo.states.names]


@pytest.mark.parametrize("k, r_final", [(0.6, 1.0), (1.0, 1.0), (1.4, 1.0), (1.0, -0.5)])
def test_oscillator_matches_fmu(osc_step, k, r_final):
    names = OSC_STATES + OUTPUTS
    t_end, dt = 30.0, 0.05
    res = osc_step.simulate(t=(0, t_end), dt=dt, params={"k": k, "r_final": r_final},
                            config=tight())
    t_fmu, fm = fmu_run(OSC_FMU, {"k": k}, r_final, t_end, dt, names)
    errs = compare(np.asarray(res.time), columns(res, names), t_fmu, fm, names)
    assert max(errs.values()) < TOL_FMU_OSC, errs


@pytest.mark.parametrize(
    "ratio, r_final",
    [(2.0, 0.1), (5.0, 0.1), (8.0, 0.1), (2.0, 1.0), (5.0, 1.0), (8.0, 1.0), (5.0, 3.0)],
)
def test_crane_matches_fmu(crane_step, ratio, r_final):
    # 1 m and 3 m: large-angle regime (see test_crane_nonlinearity_matters_for_1m_move:
    # a linearised plant would differ by > 5e-3, four orders of magnitude above the bound)
    names = CRANE_STATES + OUTPUTS
    t_end, dt = 10.0, 0.05
    t_mo, mo = crane_run(crane_step, ratio, r_final, t_end, dt)
    t_fmu, fm = fmu_run(CRANE_FMU, {"ratio": ratio}, r_final, t_end, dt, names)
    errs = compare(t_mo, mo, t_fmu, fm, names)
    assert max(errs.values()) < TOL_FMU_CRANE_PER_M * max(1.0, r_final), errs


def test_crane_fmu_step_mid_run(crane_step):
    """The FMU at rest until its input steps at t = 1 s: the rumoca step response, delayed.
    (At the sample t = 1 itself the FMU output still reports the old input, so F and E are
    compared from the next sample on.)"""
    names = CRANE_STATES + OUTPUTS
    t_mo, mo = crane_run(crane_step, 5.0, 1.0, 9.0, 0.05)
    t_fmu, fm = fmu_run(CRANE_FMU, {}, 1.0, 10.0, 0.05, names, t_step=1.0)
    i = int(np.searchsorted(t_fmu, 1.0 - 1e-9))
    assert t_fmu[i] == pytest.approx(1.0)
    assert np.allclose(t_fmu[i:] - 1.0, t_mo, atol=1e-9)
    for n in names:
        assert np.abs(fm[n][:i]).max() == 0.0, n  # at rest, r = 0: everything is zero
        j = 1 if n in ("F", "E") else 0
        err = np.abs(fm[n][i + j:] - mo[n][j:]).max()
        assert err < TOL_FMU_CRANE_PER_M, (n, err)


# ---------------------------------------------------------------------------------------------
# (d) the bare plants (no controller): fmus/src/*Plant/*.mo against their FMUs
# ---------------------------------------------------------------------------------------------

BARE = {
    "ThreeMassOscillatorPlant": (OSC_STATES, {"k": 1.4}, 0.0),
    "DoublePendulumCranePlant": (CRANE_STATES, {"ratio": 2.0}, 1.0),  # friction a = 1
}


@pytest.mark.parametrize("plant", list(BARE))
def test_bare_plant_push_matches_fmu_and_balances_work(plant):
    """A constant push f on the driven body from rest: rumoca's solution of the .mo against the
    FMU (both at 1e-10; measured <= 4.4e-9 over 6 s), and the plant's own energy E gains exactly
    the work of the push less the friction's, dE/dt = (f - a v) v (no controller spring in E)."""
    states, params, friction = BARE[plant]
    mo_path = ROOT / "fmus" / "src" / plant / f"{plant}.mo"
    model = rumoca.Session().load(str(mo_path), model=f"{plant}Push")
    f, t_end, dt = 2.0, 6.0, 0.01
    res = model.simulate(t=(0, t_end), dt=dt, params={**params, "f_push": f}, config=tight())
    names = states + ["y", "drive_pos", "drive_vel", "E"]
    mo = columns(res, names)
    fm = fmpy.simulate_fmu(str(ROOT / "fmus" / f"{plant}.fmu"), fmi_type="CoSimulation",
                           start_values={**params, "force": f}, output=names, stop_time=t_end,
                           output_interval=dt, relative_tolerance=1e-10)
    assert len(fm) == len(mo["E"])
    for n in names:
        assert np.abs(mo[n] - fm[n]).max() < 1e-7 * max(1.0, np.abs(fm[n]).max()), n
    np.testing.assert_array_equal(mo["drive_pos"], mo[states[0]])
    np.testing.assert_array_equal(mo["drive_vel"], mo[states[3]])
    v = mo["drive_vel"]
    work = simpson((f - friction * v) * v, x=np.asarray(res.time))
    assert mo["E"][0] == 0.0 and mo["E"][-1] > 1.0
    assert mo["E"][-1] == pytest.approx(work, abs=TOL_ENERGY_BALANCE * max(1.0, mo["E"][-1]))
