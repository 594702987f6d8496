"""The controller cosim closes around a bare plant (the paper's Sect. 5): a collocated PD or PID
loop whose reference ``r`` the shaper drives.

    u = kp (r - position) - kd velocity + ki integral(r - position),  saturated at +-limit

``velocity`` is a plant variable, or, where the spec names none, the derivative of ``position``
through a critically damped second-order filter s / (1 + tau s)^2 with tau = kd / (FILTER_N kp)
(a strictly proper filter: the control law then feeds back states only, so the closed loop's
stiffness is still kp and M, K follow from the energy as for a measured rate).

This module holds the spec's ``[controller]`` table (``Controller``, ``read_controller``) and the
control law; the coupling with the FMU is cosim.control.loop's. No I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from cosim.errors import BadInput

__all__ = ["Controller", "read_controller", "GAINS", "KINDS", "REFERENCE"]

KINDS = ("pd", "pid")
GAINS = ("kp", "kd", "ki")
# The name the shaped reference has in the closed loop (expressions may use it).
REFERENCE = "r"
# The derivative filter's time constant is the derivative time kd/kp over this (Astrom and
# Hagglund's N, usually 5-20; 20 keeps the filter's poles well above the loop's own).
FILTER_N = 20.0
# The controller's own states, named so that they cannot clash with an FMU's variables.
INTEGRAL_STATE = "controller.integral"
FILTER_STATES = ("controller.position_filtered", "controller.velocity_filtered")

_NUMBER = (int, float)
_KEYS = ("kind", "actuator", "position", "velocity", "kp", "kd", "ki", "limit", "step")


@dataclass(frozen=True)
class Controller:
    """A PD or PID loop on one actuator (the spec's ``[controller]`` table).

    ``kp``, ``kd``, ``ki`` are None where the gain is an uncertain parameter, set per sample with
    ``with_gains``; ``limit`` None means no saturation; ``step`` None means the default
    communication step of Co-Simulation plants (cosim.control.loop.default_step)."""

    kind: str
    actuator: str
    position: str
    velocity: str | None
    kp: float | None
    kd: float | None
    ki: float | None = None
    limit: float | None = None
    step: float | None = None

    def with_gains(self, values: dict[str, float]) -> Controller:
        """This controller with the gains among ``values`` (a sample's parameters) set."""
        gains = {k: float(v) for k, v in values.items() if k in GAINS}
        return replace(self, **gains) if gains else self

    def check_gains(self) -> None:
        """BadInput unless every gain the kind needs is set and positive."""
        needed = GAINS if self.kind == "pid" else GAINS[:2]
        for name in needed:
            value = getattr(self, name)
            if value is None or not (value > 0 and math.isfinite(value)):
                raise BadInput(f"controller gain {name} = {value} must be a positive number")

    @property
    def filtered(self) -> bool:
        """Whether the velocity is the filtered derivative of the position."""
        return self.velocity is None

    @property
    def filter_time(self) -> float:
        """tau of the derivative filter s / (1 + tau s)^2."""
        return self.kd / (FILTER_N * self.kp)

    @property
    def states(self) -> list[str]:
        """The controller's own states, after the plant's in the closed loop's state vector."""
        names = [INTEGRAL_STATE] if self.kind == "pid" else []
        return names + (list(FILTER_STATES) if self.filtered else [])

    def force(self, r, position, velocity, integral=0.0):
        """The actuator force u (saturated at +-limit where there is a limit); arrays broadcast."""
        u = self.kp * (r - position) - self.kd * velocity
        if self.kind == "pid":
            u = u + self.ki * integral
        if self.limit is not None:
            u = np.clip(u, -self.limit, self.limit)
        return u

    def virtual_spring(self, r, position):
        """The controller's potential energy 0.5 kp (position - r)^2 (Eq. 33's PD term)."""
        return 0.5 * self.kp * (position - r) ** 2

    def state_derivatives(self, r: float, position: float, states: np.ndarray) -> np.ndarray:
        """d/dt of the controller's states (``states`` in ``self.states`` order)."""
        out = []
        i = 0
        if self.kind == "pid":
            out.append(r - position)
            i = 1
        if self.filtered:
            tau = self.filter_time
            pf, vf = states[i], states[i + 1]
            out += [vf, (position - pf - 2.0 * tau * vf) / tau**2]
        return np.array(out, dtype=float)

    def measured_velocity(self, velocity_value: float | None, states: np.ndarray) -> float:
        """The rate the law uses: the plant's, or the filter's output."""
        if not self.filtered:
            return velocity_value
        return float(states[-1])

    def integral(self, states: np.ndarray) -> float:
        return float(states[0]) if self.kind == "pid" else 0.0

    def describe(self) -> str:
        gains = f"kp = {self.kp:g}, kd = {self.kd:g}"
        if self.kind == "pid":
            gains += f", ki = {self.ki:g}"
        rate = self.velocity or f"d/dt {self.position} (filtered, tau = {self.filter_time:.3g} s)"
        limit = f", |{self.actuator}| <= {self.limit:g}" if self.limit is not None else ""
        return (f"{self.kind.upper()} on {self.actuator} from {self.position} and {rate}: "
                f"{gains}{limit}")


def read_controller(raw, fail, uncertain: set[str], final_time: float) -> Controller:
    """The ``[controller]`` table ``raw`` checked on its own (names are checked against the FMU
    later, cosim.control.loop.check_controller). ``fail(key, message)`` raises the spec's
    BadInput naming the key and its line; ``uncertain`` are the spec's uncertain parameters (a
    gain among them is set per sample and must not be given here too)."""
    if not isinstance(raw, dict):
        fail(None, "must be a table")
    for key in raw:
        if key not in _KEYS:
            fail(key, f"unknown key (known: {', '.join(_KEYS)})")
    kind = raw.get("kind")
    if kind not in KINDS:
        fail("kind" if "kind" in raw else None,
             f"kind must be one of {', '.join(repr(k) for k in KINDS)}, not {kind!r}")
    names = {}
    for key in ("actuator", "position", "velocity"):
        value = raw.get(key)
        if value is None:
            if key != "velocity":
                fail(None, f"missing required key {key!r} (the plant's "
                     f"{'real input the controller drives' if key == 'actuator' else 'measured position'})")
            names[key] = None
            continue
        if not isinstance(value, str) or not value:
            fail(key, f"must be the name of a plant variable, not {value!r}")
        names[key] = value
    numbers = {}
    needed = GAINS if kind == "pid" else GAINS[:2]
    for key in (*GAINS, "limit", "step"):
        value = raw.get(key)
        if key in GAINS and key not in needed:
            if value is not None:
                fail(key, f"a {kind} controller has no {key} (use kind = \"pid\")")
            continue
        if key in GAINS and key in uncertain:
            if value is not None:
                fail(key, f"{key} is also an uncertain parameter ([uncertainty.parameters.{key}]); "
                     "give it in one place")
            numbers[key] = None
            continue
        if value is None:
            if key in GAINS:
                fail(None, f"missing required key {key!r} (a positive gain, or an uncertain "
                     f"parameter [uncertainty.parameters.{key}])")
            numbers[key] = None
            continue
        if isinstance(value, bool) or not isinstance(value, _NUMBER) or not math.isfinite(value):
            fail(key, f"must be a finite number, not {value!r}")
        if not value > 0:
            fail(key, f"must be positive, not {value!r}")
        numbers[key] = float(value)
    if numbers.get("step") is not None and numbers["step"] > final_time:
        fail("step", f"{numbers['step']:g} s is longer than the manoeuvre (final_time = "
             f"{final_time:g} s)")
    for gain in set(needed) & uncertain:
        numbers[gain] = None
    return Controller(kind=kind, actuator=names["actuator"], position=names["position"],
                      velocity=names["velocity"], kp=numbers.get("kp"), kd=numbers.get("kd"),
                      ki=numbers.get("ki"), limit=numbers.get("limit"), step=numbers.get("step"))
