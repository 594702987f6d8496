"""A Co-Simulation-only FMU written with pythonfmu, for tests: three carts on a line coupled by two
equal springs, the first cart held on a setpoint by a spring-damper servo.

The physics is the bundled three-mass oscillator's (Kumar & Singh 2010, Eq. 8 with the collocated
PD of Eq. 35), under names of its own; its integrator is classical fourth-order Runge-Kutta with
equal sub-steps of at most MAX_SUBSTEP inside each communication step, the setpoint held. No
model exchange, no FMU state access, no energy output: a black box.
"""

import math

from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

#: longest Runge-Kutta sub-step (s). The fastest mode of the default carts is ~2.7 rad/s, so
#: h*w <= 0.014 and RK4's relative phase error over 12 s stays below 1e-8.
MAX_SUBSTEP = 0.005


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
        self._state = [0.0] * 6
        for name in ("cart_mass_1", "cart_mass_2", "cart_mass_3", "coupling"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))
        for name in ("servo_stiffness", "servo_damping"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))
        self.register_variable(Real("setpoint", causality=Fmi2Causality.input))
        self.register_variable(Real("tip", causality=Fmi2Causality.output))
        self.register_variable(Real("tip_speed", causality=Fmi2Causality.output))

    def _rates(self, s):
        p1, p2, p3, s1, s2, s3 = s
        c = self.coupling
        push = self.servo_stiffness * (self.setpoint - p1) - self.servo_damping * s1
        return (s1, s2, s3,
                (c * (p2 - p1) + push) / self.cart_mass_1,
                c * (p1 - 2.0 * p2 + p3) / self.cart_mass_2,
                c * (p2 - p3) / self.cart_mass_3)

    def _rk4(self, s, h):
        k1 = self._rates(s)
        k2 = self._rates([a + 0.5 * h * b for a, b in zip(s, k1)])
        k3 = self._rates([a + 0.5 * h * b for a, b in zip(s, k2)])
        k4 = self._rates([a + h * b for a, b in zip(s, k3)])
        return [a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)]

    def do_step(self, current_time, step_size):
        if step_size > 0.0:
            n = max(1, math.ceil(step_size / MAX_SUBSTEP - 1e-9))
            h = step_size / n
            s = self._state
            for _ in range(n):
                s = self._rk4(s, h)
            self._state = s
        self.tip = self._state[2]
        self.tip_speed = self._state[5]
        return True
