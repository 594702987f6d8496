"""A Co-Simulation-only FMU written with pythonfmu, for tests: three carts on a line coupled by two
equal springs, the first cart held on a setpoint by a spring-damper servo.

The physics is the bundled three-mass oscillator's (Kumar & Singh 2010, Eq. 8 with the collocated
PD of Eq. 35), under names of its own. The equations are linear and the setpoint u is held over a
communication step, so a step of length h is exact:
    s <- exp(A h) s + A^-1 (exp(A h) - I) b u,
with exp(A h) = V diag(exp(lambda h)) V^-1 from the eigendecomposition A = V diag(lambda) V^-1
(numpy), kept per parameter set (A is invertible and its eigenvalues distinct for positive gains),
and the step's two real matrices kept per step length (a run repeats a few lengths many times).
No model exchange, no FMU state access, no energy output: a black box.
"""

import numpy as np
from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

#: eigendecompositions by parameter set, and steps by (parameter set, length), shared by the
#: instances of a process (fmi2Reset makes a new instance)
_MODES = {}
_STEPS = {}
_STEPS_KEPT = 4096


class CartChain(Fmi2Slave):
    author = "cosim tests"
    description = "Three carts, two springs, a servo on cart 1 (pythonfmu, Co-Simulation only)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=12.0, step_size=0.01)
        self.cart_mass_1 = 1.0
        self.cart_mass_2 = 1.0
        self.cart_mass_3 = 1.0
        self.coupling = 1.0
        self.servo_stiffness = 5.0
        self.servo_damping = 0.1
        self.setpoint = 0.0
        self.tip = 0.0
        self.tip_speed = 0.0
        # positions and speeds of the three carts
        self._state = np.zeros(6)
        for name in ("cart_mass_1", "cart_mass_2", "cart_mass_3", "coupling"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))
        for name in ("servo_stiffness", "servo_damping"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))
        self.register_variable(Real("setpoint", causality=Fmi2Causality.input))
        self.register_variable(Real("tip", causality=Fmi2Causality.output))
        self.register_variable(Real("tip_speed", causality=Fmi2Causality.output))

    def _modes(self):
        key = (self.cart_mass_1, self.cart_mass_2, self.cart_mass_3, self.coupling,
               self.servo_stiffness, self.servo_damping)
        found = _MODES.get(key)
        if found is None:
            m1, m2, m3, c, kp, kd = key
            a = np.zeros((6, 6))
            a[0:3, 3:6] = np.eye(3)
            a[3, 0:4] = [-(c + kp) / m1, c / m1, 0.0, -kd / m1]
            a[4, 0:3] = [c / m2, -2.0 * c / m2, c / m2]
            a[5, 1:3] = [c / m3, -c / m3]
            b = np.zeros(6)
            b[3] = kp / m1
            lam, v = np.linalg.eig(a)
            v_inv = np.linalg.inv(v)
            found = (lam, v, v_inv, v_inv @ b)
            _MODES[key] = found
        return key, found

    def _step(self, h):
        """(exp(A h), A^-1 (exp(A h) - I) b), both real."""
        key, (lam, v, v_inv, b_modal) = self._modes()
        found = _STEPS.get((key, h))
        if found is None:
            grow = np.exp(lam * h)
            found = ((v * grow) @ v_inv).real, (v @ ((grow - 1.0) / lam * b_modal)).real
            if len(_STEPS) >= _STEPS_KEPT:
                _STEPS.clear()
            _STEPS[(key, h)] = found
        return found

    def do_step(self, current_time, step_size):
        if step_size > 0.0:
            phi, gamma = self._step(step_size)
            self._state = phi @ self._state + gamma * self.setpoint
        self.tip = float(self._state[2])
        self.tip_speed = float(self._state[5])
        return True
