"""Pure-Python stand-ins for the bundled FMUs, implementing cosim.modes.linearize.ModelFunctions.

Same names, parameters and equations as the README documents: the three-mass oscillator with collocated PD
(paper Eq. 8, energy Eq. 33) and the double-pendulum crane with its nonlinear Lagrangian equations
of motion (small-angle form Eqs. 39-41). Their `directional_jacobians` are exact: closed form for
the linear oscillator, complex-step differentiation (no subtraction, exact to rounding) for the
crane, so they are independent of the finite differences under test.
"""

from __future__ import annotations

import numpy as np


class Oscillator:
    """Three masses, springs k between 1-2 and 2-3, u = kp (r - x1) - kd v1 on mass 1."""

    energy_output = "E"

    def __init__(self, k=1.0, kp=5.0, kd=0.1, m1=1.0, m2=1.0, m3=1.0, exact=True, start=None):
        self.states = ["x1", "x2", "x3", "v1", "v2", "v3"]
        self.inputs = ["r"]
        self.outputs = ["y", "F", "E"]
        self.positions = ["x1", "x2", "x3"]
        self.rates = ["v1", "v2", "v3"]
        self.k, self.kp, self.kd = k, kp, kd
        self.m = np.array([m1, m2, m3])
        self.exact = exact
        self.nominals = np.ones(6)
        self.start_states = np.zeros(6) if start is None else np.asarray(start, dtype=float)

    def stiffness(self):
        """The open-loop K of Eq. 8 (scaled by k)."""
        k = self.k
        return np.array([[k, -k, 0.0], [-k, 2 * k, -k], [0.0, -k, k]])

    def derivatives(self, x, u):
        q, v, r = x[:3], x[3:], u[0]
        force = -self.stiffness() @ q
        force[0] += self.kp * (r - q[0]) - self.kd * v[0]
        return np.concatenate([v, force / self.m])

    def output_values(self, x, u):
        q, v, r = x[:3], x[3:], u[0]
        F = 0.5 * np.sqrt(v[2] ** 2 + (q[2] - r) ** 2)
        E = (0.5 * self.m @ v**2 + 0.5 * self.k * ((q[0] - q[1]) ** 2 + (q[1] - q[2]) ** 2)
             + 0.5 * self.kp * (q[0] - r) ** 2)
        return np.array([q[2], F, E])

    def directional_jacobians(self, x, u):
        if not self.exact:
            return None
        A, B = self.closed_loop()
        q, v, r = x[:3], x[3:], u[0]
        dF = np.zeros(6)
        dF_r = 0.0
        rho = np.hypot(v[2], q[2] - r)
        if rho > 0:
            dF[2], dF[5], dF_r = 0.5 * (q[2] - r) / rho, 0.5 * v[2] / rho, -0.5 * (q[2] - r) / rho
        dE = np.concatenate([self.stiffness() @ q, self.m * v])
        dE[0] += self.kp * (q[0] - r)
        C = np.vstack([[0, 0, 1, 0, 0, 0], dF, dE])
        D = np.array([[0.0], [dF_r], [-self.kp * (q[0] - r)]])
        return A, B, C, D

    def closed_loop(self):
        """(A, B) of Eq. 8 with the PD, written out by hand."""
        Minv = np.diag(1 / self.m)
        K = self.stiffness() + np.diag([self.kp, 0, 0])
        Cd = np.diag([self.kd, 0, 0])
        A = np.block([[np.zeros((3, 3)), np.eye(3)], [-Minv @ K, -Minv @ Cd]])
        B = np.concatenate([np.zeros(3), Minv @ [self.kp, 0, 0]])[:, None]
        return A, B


CRANE_DEFAULTS = {"m": 8.0, "m1": 0.5, "m2": 6.0, "l2": 0.3, "ratio": 5.0, "l1c": 0.1,
                  "I1": 0.0008, "I2": 0.06, "a": 1.0, "g": 9.81, "kp": 10.0, "kd": 1.0}


class Crane:
    """Double-pendulum gantry crane, nonlinear (the documented Lagrangian), PD on the trolley."""

    energy_output = "E"

    def __init__(self, exact=True, start=None, **parameters):
        self.states = ["x", "theta1", "theta2", "v", "w1", "w2"]
        self.inputs = ["r"]
        self.outputs = ["y", "F", "E"]
        self.positions = ["x", "theta1", "theta2"]
        self.rates = ["v", "w1", "w2"]
        p = {**CRANE_DEFAULTS, **parameters}
        self.p = p
        self.l1 = p["ratio"] * p["l2"]
        self.L = self.l1 + p["l1c"]
        self.exact = exact
        self.nominals = np.ones(6)
        self.start_states = np.zeros(6) if start is None else np.asarray(start, dtype=float)

    def mass_matrix(self, th1, th2):
        p, l1, L = self.p, self.l1, self.L
        a12 = p["m1"] * l1 + p["m2"] * L
        b = p["m2"] * p["l2"]
        c = p["m2"] * L * p["l2"]
        m12, m13, m23 = a12 * np.cos(th1), b * np.cos(th2), c * np.cos(th1 - th2)
        return np.array([
            [p["m"] + p["m1"] + p["m2"], m12, m13],
            [m12, p["m1"] * l1**2 + p["m2"] * L**2 + p["I1"], m23],
            [m13, m23, p["m2"] * p["l2"] ** 2 + p["I2"]],
        ])

    def derivatives(self, x, u):
        p, l1, L = self.p, self.l1, self.L
        _, th1, th2, v, w1, w2 = x
        a12 = p["m1"] * l1 + p["m2"] * L
        b = p["m2"] * p["l2"]
        c = p["m2"] * L * p["l2"]
        s1, s2, s12 = np.sin(th1), np.sin(th2), np.sin(th1 - th2)
        force = p["kp"] * (u[0] - x[0]) - p["kd"] * v
        # M(q) q'' = Q - (velocity terms of d/dt dT/dq' - dT/dq) - dV/dq
        rhs = np.array([
            force - p["a"] * v + a12 * s1 * w1**2 + b * s2 * w2**2,
            -c * s12 * w2**2 - p["g"] * a12 * s1,
            c * s12 * w1**2 - p["g"] * b * s2,
        ])
        qdd = np.linalg.solve(self.mass_matrix(th1, th2), rhs)
        return np.concatenate([[v, w1, w2], qdd])

    def output_values(self, x, u):
        p, l1, L, l2 = self.p, self.l1, self.L, self.p["l2"]
        xt, th1, th2, v, w1, w2 = x
        qd = np.array([v, w1, w2])
        T = 0.5 * qd @ self.mass_matrix(th1, th2) @ qd
        V = -p["m1"] * p["g"] * l1 * np.cos(th1) - p["m2"] * p["g"] * (L * np.cos(th1) + l2 * np.cos(th2))
        V0 = -p["m1"] * p["g"] * l1 - p["m2"] * p["g"] * (L + l2)
        E = T + V - V0 + 0.5 * p["kp"] * (xt - u[0]) ** 2
        # Eqs. 43-46: the payload's energy, velocities relative to the trolley
        xdot = L * np.cos(th1) * w1 + l2 * np.cos(th2) * w2
        ydot = L * np.sin(th1) * w1 + l2 * np.sin(th2) * w2
        PE = p["m2"] * p["g"] * (L * (1 - np.cos(th1)) + l2 * (1 - np.cos(th2)))
        KE = 0.5 * (p["m2"] * (xdot**2 + ydot**2) + p["I2"] * w2**2)
        return np.array([L * th1 + l2 * th2, KE + PE, E])

    def directional_jacobians(self, x, u):
        if not self.exact:
            return None
        return complex_step_jacobians(self, x, u)

    def small_angle(self):
        """(M, K, A, B) of Eqs. 39-41 with the PD: c_ij, K = diag(kp, c24, c34)."""
        p, l1, L, l2 = self.p, self.l1, self.L, self.p["l2"]
        c11 = p["m"] + p["m1"] + p["m2"]
        c12 = p["m1"] * l1 + p["m2"] * L
        c13 = p["m2"] * l2
        c22 = p["m1"] * l1**2 + p["m2"] * L**2 + p["I1"]
        c23 = p["m2"] * l2 * L
        c24 = p["m1"] * p["g"] * l1 + p["m2"] * p["g"] * L
        c33 = p["m2"] * l2**2 + p["I2"]
        c34 = p["m2"] * p["g"] * l2
        M = np.array([[c11, c12, c13], [c12, c22, c23], [c13, c23, c33]])
        K = np.diag([p["kp"], c24, c34])
        Cd = np.diag([p["a"] + p["kd"], 0.0, 0.0])
        Minv = np.linalg.inv(M)
        A = np.block([[np.zeros((3, 3)), np.eye(3)], [-Minv @ K, -Minv @ Cd]])
        B = np.concatenate([np.zeros(3), Minv @ [p["kp"], 0, 0]])[:, None]
        return M, K, A, B


def complex_step_jacobians(model, x, u, h=1e-30):
    """(A, B, C, D) by complex-step differentiation: J e_i = Im f(v + i h e_i) / h, exact to
    rounding for functions analytic in each variable (no subtractive cancellation)."""
    x = np.asarray(x, dtype=complex)
    u = np.asarray(u, dtype=complex)

    def jac(fun, v):
        cols = []
        for i in range(len(v)):
            dv = v.copy()
            dv[i] += 1j * h
            cols.append(np.imag(fun(dv)) / h)
        return np.column_stack(cols)

    return (jac(lambda xx: model.derivatives(xx, u), x), jac(lambda uu: model.derivatives(x, uu), u),
            jac(lambda xx: model.output_values(xx, u), x), jac(lambda uu: model.output_values(x, uu), u))


class Wrapped:
    """A model with some attributes or methods replaced (error-path tests)."""

    def __init__(self, model, **overrides):
        self._model = model
        self.__dict__.update(overrides)

    def __getattr__(self, name):
        return getattr(self._model, name)
