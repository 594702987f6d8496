"""Modes identified from a plant's own responses, for Co-Simulation-only black boxes.

A Co-Simulation-only FMU exposes neither its states nor its derivatives, so it cannot be
linearized. Its modes about the equilibrium of the final reference are identified instead:

1. co-simulate the unshaped step to the final reference r_f, hold it there for SETTLE final
   times so that the move's vibration dies away, then step on by +delta and by -delta, and
   sample the output every ``dt``; half their difference over delta is the step response of the
   plant linearized about the equilibrium of r_f (exact for a linear plant; for a nonlinear one
   the delta^2 terms cancel and what is left of the move's vibration perturbs it);
2. its first differences are the Markov parameters of the zero-order-hold discretization, from
   which python-control's ``eigensys_realization`` (ERA) builds a discrete model; the order is
   the number of Hankel singular values above ``ORDER_THRESHOLD`` of the largest;
3. the discrete eigenvalues mu give the continuous ones, lambda = log(mu) / dt.

The modal cost of a candidate then comes from the output after T (``fit_amplitudes``): the
identified modes, with a constant for y_f, are fitted to the co-simulated y(t) by linear least
squares, and each mode's residual amplitude goes into Eq. 28 (cosim.modes.output_modes.modal_cost).
No I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim.common.expression import REFERENCE, parse_expression
from cosim.errors import SimulationFailed
from cosim.modes.output_modes import OutputModes, lowest_frequency, modal_cost

__all__ = ["IdentificationFailed", "Identified", "identify", "fit_amplitudes", "fitted_cost",
           "window_times", "window_for_modes"]

ORDER_THRESHOLD = 1e-6  # Hankel singular values below this fraction of the largest are noise
MAX_ORDER = 24
ORDER_GAP = 10.0  # a drop of the Hankel singular values by this factor ends the model's order
UNEXPLAINED_LIMIT = 0.01  # an identified model leaving more of the response unexplained fails
PERTURBATION = 0.01  # delta, as a fraction of the move
SAMPLES_PER_T = 400  # sampling interval dt = T / SAMPLES_PER_T
HORIZON = 2.0  # the identification's responses run this many final times
SETTLE = 20.0  # ... after the move has had this many final times to die away
WINDOW_PERIODS = 3  # a fit's window after T: this many periods of the slowest identified mode
WINDOW_POINTS = 241
# An eigenvalue with |Im| below this fraction of |lambda| is real (cosim.modes.output_modes).
REAL_TOLERANCE = 1e-9


class IdentificationFailed(SimulationFailed):
    """The identification of a sample's modes did not converge or explains too little."""


@dataclass(frozen=True)
class Identified:
    """One sample's identified modes and how well they explain the response they came from."""

    modes: OutputModes
    order: int
    unexplained: float  # |h - h_model| / |h| over the Markov parameters
    dt: float
    singular_values: np.ndarray
    y_f: float  # the output at the equilibrium of the final reference, fitted


def _perturbed_response(plant, output: str, initial: float, final: float, delta: float,
                        settle: float, times: np.ndarray) -> np.ndarray:
    """The output (a variable or an expression) after the reference, moved to ``final`` at 0 and
    held there for ``settle`` seconds, steps on to ``final + delta``; at ``times`` past that."""
    from cosim.shapers.filter import Shaper

    expression = parse_expression(output)
    end = final + delta
    move = end - initial
    shaper = Shaper([(final - initial) / move, delta / move], [0.0, settle])
    trajectory = plant.run(shaper, stop_time=settle + float(times[-1]), initial=initial,
                           final=end, trajectory=settle + times).trajectory

    def look(name):
        return end if name == REFERENCE else trajectory[name]

    return np.broadcast_to(expression.evaluate(look), trajectory.shape).astype(float)


def identify(plant, parameters: dict[str, float], output: str, initial: float, final: float,
             final_time: float, describe: str = "", before_run=None) -> Identified:
    """Identify the modes of ``plant`` (a cosim.fmi.plant.Plant, any interface) at ``parameters``
    about the equilibrium of the reference ``final``, as seen from ``output``.

    ``before_run``: called before each of the two co-simulations (a worker's watchdog counts
    its time limit per run). Raises IdentificationFailed (naming ``describe``, the sample) when
    the responses show no
    dynamics, the identified model is unstable, or it leaves more than UNEXPLAINED_LIMIT of the
    response unexplained.
    """
    import control

    plant.set_parameters(parameters)
    move = final - initial
    delta = PERTURBATION * (abs(move) if move != 0 else 1.0)
    dt = final_time / SAMPLES_PER_T
    count = int(round(HORIZON * SAMPLES_PER_T))
    times = dt * np.arange(count + 1)
    settle = SETTLE * final_time
    responses = []
    for sign in (1.0, -1.0):
        if before_run is not None:
            before_run()
        responses.append(_perturbed_response(plant, output, initial, final, sign * delta,
                                             settle, times))
    up, down = responses
    step = (up - down) / (2 * delta)
    markov = np.concatenate([[step[0]], np.diff(step)])
    where = f" at {describe}" if describe else ""
    scale = float(np.linalg.norm(markov[1:]))
    if not np.isfinite(scale) or scale == 0.0:
        raise IdentificationFailed(f"identification{where}: the output does not respond to the "
                                   "input, so no mode can be identified")
    half = (len(markov) - 1) // 2
    _, singular = control.eigensys_realization(markov, 1, m=half, n=half, dt=True)
    order = model_order(np.asarray(singular))
    # dt=True: python-control would otherwise scale B by dt (a unit-area impulse)
    system, singular = control.eigensys_realization(markov, order, m=half, n=half, dt=True)
    model = _markov(system, len(markov))
    unexplained = float(np.linalg.norm(model[1:] - markov[1:]) / scale)
    if not unexplained <= UNEXPLAINED_LIMIT:
        raise IdentificationFailed(
            f"identification{where} leaves {unexplained:.1%} of the step response unexplained "
            f"with {order} states (at most {UNEXPLAINED_LIMIT:.0%})")
    mu = np.linalg.eigvals(np.asarray(system.A, dtype=float))
    lam = np.log(mu.astype(complex)) / dt
    if np.any(lam.real > 1e-6 * np.abs(lam) + 1e-9):
        raise IdentificationFailed(f"identification{where} gives an unstable model (eigenvalue "
                                   f"{lam[np.argmax(lam.real)]:.4g}); it did not converge")
    modes = _as_modes(lam, output)
    # half the sum of the two responses is the move's remnant about the final equilibrium (to
    # second order in delta): the identified modes and a constant fitted to it give y_f
    _, y_f, _ = fit_amplitudes(modes, times, 0.5 * (up + down))
    return Identified(modes, order, unexplained, dt, np.asarray(singular), float(y_f))


def model_order(singular: np.ndarray) -> int:
    """The ERA order: the Hankel singular values up to the last drop by ORDER_GAP or more among
    those above ORDER_THRESHOLD of the largest (dynamics before it; rounding, or what is left of
    a nonlinearity, after), at most MAX_ORDER; all of those values where none drops so much."""
    head = singular[: MAX_ORDER + 1]
    significant = int(np.count_nonzero(head > ORDER_THRESHOLD * head[0]))
    drops = np.flatnonzero(head[:-1] / np.maximum(head[1:], 1e-300) >= ORDER_GAP) + 1
    drops = drops[drops <= min(significant, MAX_ORDER)]
    return int(drops[-1]) if drops.size else max(1, min(significant, MAX_ORDER))


def _markov(system, count: int) -> np.ndarray:
    A, B = np.asarray(system.A), np.asarray(system.B)
    C, D = np.asarray(system.C), np.asarray(system.D)
    out, x = [float(D[0, 0])], B[:, 0]
    for _ in range(count - 1):
        out.append(float(C[0] @ x))
        x = A @ x
    return np.array(out)


def _as_modes(lam: np.ndarray, output: str) -> OutputModes:
    magnitude = np.abs(lam)
    real = np.abs(lam.imag) <= REAL_TOLERANCE * np.maximum(magnitude, 1e-300)
    keep = np.flatnonzero(real | (lam.imag > 0))
    keep = keep[np.lexsort((lam[keep].imag, magnitude[keep]))]
    chosen = np.where(real[keep], lam[keep].real + 0j, lam[keep])
    size = np.abs(chosen)
    with np.errstate(invalid="ignore", divide="ignore"):
        damping = np.where(size > 0, -chosen.real / size, np.nan)
    return OutputModes(output=output, eigenvalues=chosen, frequencies=size, damping=damping,
                       oscillatory=~real[keep], source="identified")


def window_times(modes: OutputModes) -> np.ndarray:
    """Seconds after T at which a fit reads the output: WINDOW_PERIODS periods of the slowest
    oscillating mode (or time constants of the slowest real one)."""
    slowest = lowest_frequency(modes.frequencies, modes.oscillatory)
    return np.linspace(0.0, WINDOW_PERIODS * 2 * np.pi / slowest, WINDOW_POINTS)


def _basis(modes: OutputModes, t: np.ndarray) -> np.ndarray:
    columns = [np.ones_like(t)]
    for lam, oscillating in zip(modes.eigenvalues, modes.oscillatory):
        decay = np.exp(lam.real * t)
        if oscillating:
            columns += [decay * np.cos(lam.imag * t), decay * np.sin(lam.imag * t)]
        else:
            columns.append(decay)
    return np.stack(columns, axis=-1)


def fit_amplitudes(modes: OutputModes, t: np.ndarray, y: np.ndarray):
    """(amplitudes, y_f, unexplained) of the output ``y`` at times ``t`` after T (the last axis;
    leading axes: many responses): y(t) = y_f + sum_i exp(s_i t) (a_i cos w_i t + b_i sin w_i t)
    fitted by linear least squares, amplitude_i = sqrt(a_i^2 + b_i^2) at T (|a_i| for a real
    eigenvalue); ``unexplained`` is |residual| / |y - y_f| of the fit."""
    basis = _basis(modes, np.asarray(t, dtype=float))
    y = np.asarray(y, dtype=float)
    flat = y.reshape(-1, y.shape[-1])
    coefficients, *_ = np.linalg.lstsq(basis, flat.T, rcond=None)
    fitted = (basis @ coefficients).T
    y_f = coefficients[0]
    amplitudes, k = [], 1
    for oscillating in modes.oscillatory:
        if oscillating:
            amplitudes.append(np.hypot(coefficients[k], coefficients[k + 1]))
            k += 2
        else:
            amplitudes.append(np.abs(coefficients[k]))
            k += 1
    amplitudes = np.stack(amplitudes, axis=-1) if amplitudes else np.zeros((flat.shape[0], 0))
    moving = np.linalg.norm(flat - y_f[:, None], axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        unexplained = np.linalg.norm(flat - fitted, axis=-1) / moving
    shape = y.shape[:-1]
    return (amplitudes.reshape(*shape, -1), y_f.reshape(shape), unexplained.reshape(shape))


def fitted_cost(modes: OutputModes, t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Eq. 28 of responses ``y`` after T from the identified modes' fitted amplitudes."""
    amplitudes, _, _ = fit_amplitudes(modes, t, y)
    return modal_cost(amplitudes, modes.frequencies, modes.oscillatory)


# A fit needs few points per period of the fastest mode (its frequency is known); every point of
# a Co-Simulation-only window is a communication step, so few points keep the runs cheap. The
# residual's peak read from them is refined by a parabola (cosim.run.settle.measure).
FIT_POINTS = 12


def window_for_modes(modes: OutputModes, output: str, band: float,
                     duration: float | None = None, y_f: float | None = None):
    """The settle window of a sample with identified ``modes``: ``duration`` seconds (default
    WINDOW_PERIODS periods of the slowest mode), FIT_POINTS per period of the fastest, every point
    co-simulated, y - ``y_f`` recorded (y itself without it, y_f then fitted per run), the modes
    attached for the fit."""
    from cosim.run.settle import Window

    slowest = 2 * np.pi / lowest_frequency(modes.frequencies, modes.oscillatory)
    fastest = 2 * np.pi / float(np.max(modes.frequencies[modes.frequencies > 0],
                                       initial=2 * np.pi / slowest))
    duration = float(duration) if duration is not None else WINDOW_PERIODS * slowest
    points = max(8, int(np.ceil(FIT_POINTS * duration / fastest)))
    return Window(output, duration, duration / points, points, y_f, band, modes=modes)
