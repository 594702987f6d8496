"""The classic input shapers (ZV, ZVD, ZVDD, EI, two-hump EI, SI), their residual vibration
(Eqs. 1-3) and multi-mode shapers by convolution.

Each shaper is a pure function ``(frequency_hz, damping, **options) -> Shaper`` with amplitudes
summing to one and times from zero, and one row of ``SHAPERS``: adding a shaper is adding a
function and a row. ``frequency_hz`` is the mode's natural (undamped) frequency.

The residual vibration of a shaper at natural frequency omega and damping zeta is
``V = |sum_j A_j exp(omega mu (t_j - t_n))|`` with ``mu = zeta + i sqrt(1 - zeta^2)``, which is
Eqs. 1-3 written as one complex sum (c + i delta = sum_j A_j exp(omega mu t_j)). The designs below
work in units where the design frequency is 1 rad/s and scale the times at the end.
"""

from __future__ import annotations

import inspect
import math

import numpy as np
import scipy.optimize

from cosim.errors import BadInput
from cosim.shapers.filter import Shaper


def residual_vibration(shaper: Shaper, frequency_hz, damping=0.0):
    """Eqs. 1-3: the residual vibration V of ``shaper`` for a mode of natural frequency
    ``frequency_hz`` and ``damping``, relative to the unshaped step (V = 1 for ``Shaper.step()``);
    a fraction, 0.05 being 5 %. Vectorised: frequency and damping broadcast against each other."""
    frequency = np.asarray(frequency_hz, dtype=float)
    zeta = np.asarray(damping, dtype=float)
    if np.any(frequency < 0) or not np.all(np.isfinite(frequency)):
        raise BadInput("residual vibration needs finite frequencies >= 0")
    if np.any((zeta < 0) | (zeta >= 1)) or not np.all(np.isfinite(zeta)):
        raise BadInput("damping must lie in [0, 1)")
    times = np.asarray(shaper.times)
    return np.abs(_vector(shaper.amplitudes, times, 2 * np.pi * frequency, zeta)[0])


def _vector(amplitudes, times, omega, zeta):
    """The residual vector z(omega) = sum_j A_j exp(omega mu (t_j - t_n)) and dz/domega; written
    relative to the last impulse so that exp never overflows."""
    omega = np.asarray(omega, dtype=float)[..., None]
    mu = np.asarray(zeta, dtype=float)[..., None] + 1j * np.sqrt(1 - np.asarray(zeta)[..., None] ** 2)
    lag = np.asarray(times, dtype=float) - times[-1]
    terms = np.asarray(amplitudes, dtype=float) * np.exp(omega * mu * lag)
    return terms.sum(-1), (terms * mu * lag).sum(-1)


def _mode(frequency_hz, damping) -> tuple[float, float]:
    """``K = exp(-zeta pi / sqrt(1 - zeta^2))`` and the damped period [s] of one mode."""
    if not isinstance(frequency_hz, (int, float)) or not math.isfinite(frequency_hz) or frequency_hz <= 0:
        raise BadInput(f"frequency must be a positive number of Hz, not {frequency_hz!r}")
    if not isinstance(damping, (int, float)) or not 0 <= damping < 1:
        raise BadInput(f"damping must lie in [0, 1), not {damping!r}")
    root = math.sqrt(1 - damping**2)
    return math.exp(-damping * math.pi / root), 1 / (frequency_hz * root)


def _check_vtol(vtol) -> None:
    if not isinstance(vtol, (int, float)) or not 0 < vtol < 1:
        raise BadInput(f"the vibration tolerance must lie between 0 and 1 (a fraction: 0.05 is "
                       f"5 %), not {vtol!r}")


def _zv_power(frequency_hz, damping, n: int, method: str) -> Shaper:
    """ZV convolved with itself n times: binomial amplitudes K^j at half damped periods."""
    K, period = _mode(frequency_hz, damping)
    weights = [math.comb(n, j) * K**j for j in range(n + 1)]
    total = math.fsum(weights)
    return Shaper([w / total for w in weights], [j * period / 2 for j in range(n + 1)], method)


def zv(frequency_hz, damping=0.0) -> Shaper:
    """Zero vibration: A = [1, K] / (1 + K) at t = [0, T_d / 2]."""
    return _zv_power(frequency_hz, damping, 1, "zv")


def zvd(frequency_hz, damping=0.0) -> Shaper:
    """Zero vibration and derivative: A = [1, 2K, K^2] / (1 + K)^2 over one damped period."""
    return _zv_power(frequency_hz, damping, 2, "zvd")


def zvdd(frequency_hz, damping=0.0) -> Shaper:
    """Zero vibration and two derivatives: A = [1, 3K, 3K^2, K^3] / (1 + K)^3 over 1.5 T_d."""
    return _zv_power(frequency_hz, damping, 3, "zvdd")


def ei(frequency_hz, damping=0.0, vtol=0.05) -> Shaper:
    """Extra insensitive (Singhose): three impulses with V = vtol and dV/domega = 0 at the design
    frequency and V = 0 at one frequency below it and one above it.

    Undamped, A = [(1 + v)/4, (1 - v)/2, (1 + v)/4] at t = [0, T/2, T]. Damped, the same six
    conditions (on A_1, A_2, t_2, t_3 and the two zeros) are solved exactly, by continuation in
    damping from the undamped form."""
    _mode(frequency_hz, damping)
    _check_vtol(vtol)
    low = math.acos(-(1 - vtol) / (1 + vtol)) / math.pi  # the undamped zeros, omega / omega_m
    seed = [(1 + vtol) / 4, (1 - vtol) / 2, math.pi, 2 * math.pi, low, 2 - low]

    def conditions(x, zeta):
        a1, a2, t2, t3, w1, w2 = x
        amplitudes, times = [a1, a2, 1 - a1 - a2], [0.0, t2, t3]
        z, dz = _vector(amplitudes, times, 1.0, zeta)
        zeros = _vector(amplitudes, times, [w1, w2], zeta)[0]
        return [abs(z) ** 2 - vtol**2, (z.conjugate() * dz).real, *zeros.real, *zeros.imag]

    a1, a2, t2, t3, _, _ = _solve(conditions, seed, damping, "ei")
    times = np.array([0.0, t2, t3]) / (2 * math.pi * frequency_hz)
    return _designed([a1, a2, 1 - a1 - a2], times, "ei")


def two_hump_ei(frequency_hz, damping=0.0, vtol=0.05) -> Shaper:
    """Two-hump extra insensitive (Singhose): four impulses with V = 0 at the design frequency and
    at one frequency on either side, and between the zeros two humps of height vtol (V = vtol,
    dV/domega = 0).

    Undamped, with X = (v^2 (sqrt(1 - v^2) + 1))^(1/3): A_1 = A_4 = (3X^2 + 2X + 3v^2) / (16X),
    A_2 = A_3 = 1/2 - A_1 at half periods. Damped, the ten conditions (on A_1..A_3, t_2..t_4, the
    two humps and the two outer zeros) are solved exactly, by continuation in damping from the
    undamped form."""
    _mode(frequency_hz, damping)
    _check_vtol(vtol)
    X = (vtol**2 * (math.sqrt(1 - vtol**2) + 1)) ** (1 / 3)
    a1 = (3 * X**2 + 2 * X + 3 * vtol**2) / (16 * X)
    # undamped V = 2|4 a1 c^3 + (a2 - 3 a1) c| with c = cos(pi omega / 2 omega_m): zeros where
    # c^2 = (3 a1 - a2) / (4 a1), humps where c^2 = (3 a1 - a2) / (12 a1)
    hump = 2 / math.pi * math.acos(math.sqrt((4 * a1 - 0.5) / (12 * a1)))
    zero = 2 / math.pi * math.acos(math.sqrt((4 * a1 - 0.5) / (4 * a1)))
    seed = [a1, 0.5 - a1, 0.5 - a1, math.pi, 2 * math.pi, 3 * math.pi, hump, 2 - hump, zero, 2 - zero]

    def conditions(x, zeta):
        a1, a2, a3, t2, t3, t4, wa, wb, w1, w2 = x
        amplitudes, times = [a1, a2, a3, 1 - a1 - a2 - a3], [0.0, t2, t3, t4]
        zeros = _vector(amplitudes, times, [1.0, w1, w2], zeta)[0]
        humps, slopes = _vector(amplitudes, times, [wa, wb], zeta)
        return [*zeros.real, *zeros.imag, *(abs(humps) ** 2 - vtol**2),
                *(humps.conjugate() * slopes).real]

    a1, a2, a3, t2, t3, t4, *_ = _solve(conditions, seed, damping, "2hump_ei")
    times = np.array([0.0, t2, t3, t4]) / (2 * math.pi * frequency_hz)
    return _designed([a1, a2, a3, 1 - a1 - a2 - a3], times, "2hump_ei")


def _solve(conditions, seed, damping: float, method: str) -> np.ndarray:
    """Solve ``conditions(x, damping) = 0`` stepping the damping up from 0, where ``seed`` is
    exact, in steps of at most 0.02."""
    x, solved = np.asarray(seed, dtype=float), 0.0
    for zeta in np.linspace(0, damping, math.ceil(damping / 0.02) + 1)[1:]:
        solution = scipy.optimize.root(conditions, x, args=(zeta,), method="hybr",
                                       options={"xtol": 1e-13})
        if not solution.success or np.max(np.abs(conditions(solution.x, zeta))) > 1e-10:
            # the solver's own text speaks of its iterations; the user needs the damping
            raise BadInput(f"no {method} shaper exists at damping {damping:g} (its conditions "
                           f"could be met up to damping {solved:.2f} here); lower the damping "
                           "or choose zv, zvd or zvdd, which exist at any damping below 1")
        x, solved = solution.x, float(zeta)
    return x


def _designed(amplitudes, times, method: str) -> Shaper:
    if min(amplitudes) <= 0:
        raise BadInput(f"the {method} design has a negative amplitude; lower the damping or vtol")
    return Shaper(amplitudes, times, method)


def si(frequency_hz, damping=0.0, vtol=0.05, insensitivity=0.5) -> Shaper:
    """Specified insensitivity (Singhose): the shortest shaper with positive amplitudes whose
    residual vibration stays at or below ``vtol`` over the band of natural frequencies
    ``frequency * (1 -+ insensitivity / 2)``.

    For n = 3, 4, ... 9 impulses, scipy.optimize.minimize (SLSQP) minimises the final time subject
    to V <= vtol (1 - 1e-4) at 201 frequencies of the band, amplitudes >= 0 summing to one and
    spacings up to T_d, starting from ZV convolved n - 1 times; the first n whose result keeps
    V <= vtol on 2001 frequencies of the band is returned (more impulses might shorten it a
    little). ``extra["design"]`` records the band, the worst V and the optimiser's report."""
    _mode(frequency_hz, damping)
    _check_vtol(vtol)
    if not isinstance(insensitivity, (int, float)) or not 0 < insensitivity < 2:
        raise BadInput(f"insensitivity must lie in (0, 2), not {insensitivity!r}")
    omega = 2 * math.pi * frequency_hz
    band = 1 - insensitivity / 2, 1 + insensitivity / 2
    grid, fine = np.linspace(*band, 201), np.linspace(*band, 2001)
    target = (vtol * (1 - 1e-4)) ** 2  # a margin for the peaks between the points of the grid
    for n in range(3, 10):
        amplitudes, times, result = _shortest(n, grid, target, damping)
        worst = float(np.max(np.abs(_vector(amplitudes, times, fine, damping)[0])))
        if result.success and worst <= vtol:
            design = {"band_hz": [band[0] * frequency_hz, band[1] * frequency_hz], "vtol": vtol,
                      "max_residual": worst, "impulses": len(times), "message": result.message,
                      "nit": int(result.nit), "nfev": int(result.nfev)}
            return Shaper(amplitudes, times / omega, "si", {"design": design})
    raise BadInput(f"no si shaper with up to 9 impulses keeps V <= {vtol:g} over an insensitivity "
                   f"of {insensitivity:g}")


def _shortest(n: int, grid, target: float, damping: float):
    """SLSQP for ``si``: the n impulses of least final time with |z|^2 <= target on ``grid``
    (frequencies relative to the design one); x = [A_1..A_n, t_2 - t_1, .., t_n - t_(n-1)]."""
    half = math.pi / math.sqrt(1 - damping**2)
    mu = damping + 1j * math.sqrt(1 - damping**2)

    def unpack(x):
        return x[:n], np.concatenate([[0.0], np.cumsum(x[n:])])

    def margins(x):
        return target - np.abs(_vector(*unpack(x), grid, damping)[0]) ** 2

    def margins_jacobian(x):
        amplitudes, times = unpack(x)
        phasors = np.exp(grid[:, None] * mu * (times - times[-1]))
        z = phasors @ amplitudes
        dz_dt = grid[:, None] * mu * amplitudes * phasors
        dz_dt[:, -1] -= grid * mu * z
        dz_dd = np.cumsum(dz_dt[:, :0:-1], axis=1)[:, ::-1]  # d_k moves t_(k+1) .. t_n
        return -2 * (z.conjugate()[:, None] * np.concatenate([phasors, dz_dd], axis=1)).real

    seed = np.concatenate([_zv_power(1 / (2 * math.pi), damping, n - 1, "").amplitudes,
                           np.full(n - 1, half)])
    result = scipy.optimize.minimize(
        lambda x: x[n:].sum(), seed, method="SLSQP",
        jac=lambda x: np.concatenate([np.zeros(n), np.ones(n - 1)]),
        bounds=[(0, 1)] * n + [(0, 2 * half)] * (n - 1),
        constraints=[{"type": "ineq", "fun": margins, "jac": margins_jacobian},
                     {"type": "eq", "fun": lambda x: x[:n].sum() - 1}],
        options={"maxiter": 500, "ftol": 1e-12},
    )
    return *_tidy(*unpack(result.x)), result


def _tidy(amplitudes, times, tolerance=1e-9):
    """Impulses sorted, coincident times (within ``tolerance`` of the duration) merged, zero
    amplitudes dropped, amplitudes rescaled to sum exactly to one."""
    order = np.argsort(times, kind="stable")
    amplitudes, times = np.asarray(amplitudes, float)[order], np.asarray(times, float)[order]
    gap = tolerance * max(times[-1] - times[0], 1e-300)
    merged_a, merged_t = [amplitudes[0]], [times[0]]
    for a, t in zip(amplitudes[1:], times[1:]):
        if t - merged_t[-1] <= gap:
            merged_a[-1] += a
        else:
            merged_a.append(a)
            merged_t.append(t)
    keep = np.abs(merged_a) > 1e-12
    merged_a, merged_t = np.asarray(merged_a)[keep], np.asarray(merged_t)[keep]
    return merged_a / math.fsum(merged_a), merged_t


def convolve(a: Shaper, b: Shaper) -> Shaper:
    """``a`` followed by ``b`` (G_a(s) G_b(s)): every product A_i B_j at time t_i + u_j, impulses
    at coinciding times merged. The result cancels what each of them cancels."""
    amplitudes = np.outer(a.amplitudes, b.amplitudes).ravel()
    times = np.add.outer(a.times, b.times).ravel()
    amplitudes, times = _tidy(amplitudes, times)
    return Shaper(amplitudes * (a.gain * b.gain), times, f"{a.method}*{b.method}")


SHAPERS = {
    "zv": zv,
    "zvd": zvd,
    "zvdd": zvdd,
    "ei": ei,
    "2hump_ei": two_hump_ei,
    "si": si,
}


def classic(name: str, frequency, damping=0.0, **options) -> Shaper:
    """The classic shaper ``name`` (a key of ``SHAPERS``) for one mode; ``options`` such as
    ``vtol`` go to the shaper's function."""
    function = SHAPERS.get(name)
    if function is None:
        raise BadInput(f"unknown shaper {name!r}; known shapers: {', '.join(SHAPERS)}")
    known = list(inspect.signature(function).parameters)[2:]
    unknown = [option for option in options if option not in known]
    if unknown:
        raise BadInput(f"shaper {name!r} has no option {', '.join(unknown)} "
                       f"(its options: {', '.join(known) or 'none'})")
    return function(frequency, damping, **options)


def multi_mode(name: str, modes, **options) -> Shaper:
    """One ``name`` shaper per mode ``(frequency_hz, damping)``, convolved into one."""
    modes = list(modes)
    if not modes:
        raise BadInput("a multi-mode shaper needs at least one (frequency, damping) pair")
    shaper = classic(name, *modes[0], **options)
    for frequency, damping in modes[1:]:
        shaper = convolve(shaper, classic(name, frequency, damping, **options))
    return shaper
