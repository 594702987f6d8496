"""Modal analysis and the paper's modal weights (Kumar & Singh 2010, Sects. 3-5).

From a `LinearModel` (cosim.modes.linearize) at the equilibrium of the final reference:

- mass-normalised mode shapes Phi of the generalised eigenproblem K phi = omega^2 M phi, so that
  Phi^T M Phi = I and Phi^T K Phi = diag(omega^2) (Eqs. 19-22);
- the modal output row C_m = C_o Phi of one output (Eq. 24);
- the weights of the three design methods, in `METHODS` order:
  `energy` (all 1: Eq. 17 in modal form, Eq. 20), `modal` (alpha_i, Eq. 27) and
  `observability` (gamma_i^2, Eq. 30);
- the residual cost of a final state for each method (Eqs. 20, 28, 31).

No I/O. M and K here are the closed loop's (with the PD's kp in K), i.e. the Hessian of the
Lyapunov energy of Eq. 33, which is what the bundled FMUs' `E` output is.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cosim.errors import BadInput

METHODS = ("energy", "modal", "observability")

# A mode is rigid when omega_i^2 <= RIGID_TOLERANCE * max_j omega_j^2. K from a finite-difference
# Hessian carries ~1e-8 relative noise, so a true zero eigenvalue can show as ~1e-8.
RIGID_TOLERANCE = 1e-6

# The linearization's stiffness -M A[rates, positions] against the energy's K, relative; a larger
# difference means E is not the energy whose gradient drives the dynamics.
CONSISTENCY_TOLERANCE = 1e-5


@dataclass(frozen=True)
class Modes:
    """The modes of a linear model about one equilibrium, seen from one output.

    Modes are sorted by frequency, lowest first ("mode 1").

    - `frequencies`: undamped natural frequencies omega_i [rad/s] from K and M (Eq. 22); rigid
      modes are exactly 0 and flagged in `rigid`.
    - `shapes`: Phi, one mass-normalised column per mode (Phi^T M Phi = I, Eq. 21), each signed
      so that its largest-magnitude component is positive (the first of several equal ones).
    - `eigenvalues`, `damping`: the eigenvalue of the first-order A matched to each mode (the one
      with imaginary part >= 0 whose magnitude is nearest omega_i, one per mode) and its damping
      ratio -Re(lambda)/|lambda| (nan for a rigid mode). An overdamped mode gets a real eigenvalue
      and damping 1.
    - `modal_stiffness` Phi^T K Phi (~diag(omega^2)), `modal_damping` Phi^T C Phi with
      C = -M A[rates, rates], and `modal_input` Phi^T M B[rates, :]: the modal form
      y'' + modal_damping y' + modal_stiffness y = modal_input u of Eq. 37 (for the oscillator's
      input r, modal_input = Phi^T D kp).
    - `output_row` C_o, the output's row of C over the positions; `modal_output` C_m = C_o Phi
      (Eq. 24), whose entries are the c_i of Eq. 27.
    - `observability`: gamma_i of Eq. 30 (a cosine, in [0, 1]).
    - `weights[method]`: the factor on each mode's energy in the residual cost. None of them is
      renormalised, because the minimax design compares costs across parameter samples and a
      per-sample normalisation would change what "worst" means:
        energy: 1 for every mode (Eq. 20 = Eq. 17);
        modal: alpha_i = c_i^2 omega_1^2 / omega_i^2 (Eq. 27) with omega_1 the lowest nonzero
          frequency, so alpha_1 = c_1^2 and each alpha_i <= c_i^2; Eq. 27 is undefined for a
          rigid mode (the paper applies it after a collocated PD, Sect. 5), which gets c_i^2, the
          weight of a mode at omega_1;
        observability: gamma_i^2 (Eq. 31).
    - `notes`: anything the numbers above cannot say (a rate-dependent output, an energy that is
      inconsistent with the dynamics).
    """

    positions: list[str]
    output: str
    frequencies: np.ndarray
    rigid: np.ndarray
    shapes: np.ndarray
    eigenvalues: np.ndarray
    damping: np.ndarray
    mass: np.ndarray
    stiffness: np.ndarray
    modal_stiffness: np.ndarray
    modal_damping: np.ndarray
    modal_input: np.ndarray
    inputs: list[str]
    output_row: np.ndarray
    modal_output: np.ndarray
    observability: np.ndarray
    weights: dict[str, np.ndarray]
    notes: list[str] = field(default_factory=list)

    def modal_coordinates(
        self, positions: np.ndarray, rates: np.ndarray, target: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(y - y_f, y') of a state: y - y_f = Phi^T M (q - q_f), y' = Phi^T M q' (Eqs. 19, 23,
        with Phi^-1 = Phi^T M for mass-normalised Phi; the paper's Phi^T x of Eq. 23 is this for
        M = I). Arrays over `positions` on the last axis; leading axes (many states) broadcast."""
        projection = self.shapes.T @ self.mass
        dq = np.asarray(positions, dtype=float) - np.asarray(target, dtype=float)
        return dq @ projection.T, np.asarray(rates, dtype=float) @ projection.T

    def modal_energies(
        self, positions: np.ndarray, rates: np.ndarray, target: np.ndarray
    ) -> np.ndarray:
        """Each mode's residual energy 0.5 (y_i'^2 + omega_i^2 (y_i - y_i^f)^2), unweighted."""
        y, ydot = self.modal_coordinates(positions, rates, target)
        return 0.5 * (ydot**2 + self.frequencies**2 * y**2)

    def residual_cost(
        self, positions: np.ndarray, rates: np.ndarray, target: np.ndarray, method: str
    ) -> float | np.ndarray:
        """The residual cost of a final state for `method` (Eqs. 20, 28, 31):
        sum_i 0.5 (y_i'^2 + omega_i^2 (y_i - y_i^f)^2) w_i, with `target` the positions of the
        target equilibrium. For `energy` this equals Eq. 17, 0.5 v^T M v + 0.5 dq^T K dq (up to
        rounding, and up to the stiffness of rigid modes, which is taken as exactly 0). Given
        arrays of states (positions on the last axis), an array of costs."""
        if method not in self.weights:
            raise BadInput(f"unknown cost method {method!r}; expected one of {', '.join(METHODS)}")
        cost = self.modal_energies(positions, rates, target) @ self.weights[method]
        return float(cost) if np.ndim(cost) == 0 else cost

    def __str__(self) -> str:
        head = (f"{'mode':>4}  {'undamped omega':>14}  {'f [Hz]':>9}  {'damping':>8}  "
                f"{'c_i':>9}  {'alpha_i':>10}  {'gamma_i^2':>10}")
        units = f"{'':>4}  {'[rad/s]':>14}"
        lines = [f"modes of {', '.join(self.positions)} seen from output {self.output}", head,
                 units]
        for i, w in enumerate(self.frequencies):
            flag = "  rigid" if self.rigid[i] else ""
            lines.append(
                f"{i + 1:>4}  {w:>14.6g}  {w / (2 * np.pi):>9.4g}  {self.damping[i]:>8.4g}  "
                f"{self.modal_output[i]:>9.4g}  {self.weights['modal'][i]:>10.4g}  "
                f"{self.weights['observability'][i]:>10.4g}{flag}"
            )
        lines.append("mode shapes (columns, Phi^T M Phi = I):")
        for name, row in zip(self.positions, self.shapes):
            lines.append(f"  {name:>10}  " + "  ".join(f"{v:>9.4f}" for v in row))
        lines.append("undamped: the frequencies of K phi = omega^2 M phi (Eq. 19), damping left "
                     "out; damping: that of the closed loop's eigenvalue nearest each (cosim "
                     "linearize shows those eigenvalues, their natural and damped frequencies)")
        lines.extend(f"note: {note}" for note in self.notes)
        return "\n".join(lines)


def mode_shapes(M: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(omega, Phi, rigid) of K phi = omega^2 M phi (Eqs. 19-22) by scipy.linalg.eigh(K, M).

    omega ascending in rad/s; Phi's columns mass-normalised and signed so that the largest-
    magnitude component is positive; rigid flags omega_i^2 <= RIGID_TOLERANCE * max omega^2, and
    those omega_i are set to exactly 0. Raises BadInput if M is not symmetric positive definite.
    """
    M = np.asarray(M, dtype=float)
    K = np.asarray(K, dtype=float)
    import scipy.linalg

    try:
        omega2, Phi = scipy.linalg.eigh(K, M)
    except np.linalg.LinAlgError as err:
        raise BadInput(
            "the mass matrix is not positive definite, so the energy output is not a kinetic "
            f"energy in the rates ({err})"
        ) from err
    top = max(float(np.max(np.abs(omega2))), np.finfo(float).tiny)
    rigid = omega2 <= RIGID_TOLERANCE * top
    omega = np.where(rigid, 0.0, np.sqrt(np.clip(omega2, 0.0, None)))
    for j in range(Phi.shape[1]):
        magnitude = np.abs(Phi[:, j])
        lead = int(np.argmax(magnitude >= magnitude.max() * (1 - 1e-9)))
        if Phi[lead, j] < 0:
            Phi[:, j] = -Phi[:, j]
    return omega, Phi, rigid


def modal_weights(frequencies: np.ndarray, modal_output: np.ndarray, rigid: np.ndarray) -> np.ndarray:
    """alpha_i = c_i^2 omega_1^2 / omega_i^2 (Eq. 27), omega_1 the lowest nonzero frequency.

    Not normalised (alpha_1 = c_1^2). Rigid modes get c_i^2 (see `Modes`); with no flexible mode
    at all every alpha_i is c_i^2."""
    c2 = np.asarray(modal_output, dtype=float) ** 2
    flexible = ~np.asarray(rigid, dtype=bool)
    if not flexible.any():
        return c2
    omega = np.asarray(frequencies, dtype=float)
    omega_1 = omega[flexible].min()
    ratio = np.ones_like(omega)
    ratio[flexible] = omega_1**2 / omega[flexible] ** 2
    return c2 * ratio


def match_eigenvalues(eigenvalues: np.ndarray, frequencies: np.ndarray) -> np.ndarray:
    """For each second-order mode, the index of the first-order eigenvalue that is it.

    Candidates are the eigenvalues with imaginary part >= 0 (one of each conjugate pair, every
    real one); each mode gets a different candidate, minimising the total |abs(lambda) - omega_i|
    (scipy.optimize.linear_sum_assignment)."""
    eigenvalues = np.asarray(eigenvalues)
    size = max(1.0, float(np.max(np.abs(eigenvalues), initial=0.0)))
    candidates = np.flatnonzero(eigenvalues.imag >= -1e-9 * size)
    if len(candidates) < len(frequencies):
        raise BadInput(
            f"A has {len(candidates)} modes for {len(frequencies)} second-order modes"
        )
    cost = np.abs(np.abs(eigenvalues[candidates])[None, :] - np.asarray(frequencies)[:, None])
    import scipy.optimize

    rows, cols = scipy.optimize.linear_sum_assignment(cost)
    matched = np.empty(len(frequencies), dtype=int)
    matched[rows] = candidates[cols]
    return matched


def observability(
    A: np.ndarray, state_output_row: np.ndarray, frequencies: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(gamma, lambda): gamma_i = |<C_o, p_i>| / (|C_o| |p_i|) (Eq. 30) for each second-order mode.

    p_i is the right eigenvector of the first-order A whose eigenvalue lambda_i is matched to the
    mode by `match_eigenvalues`; <a, b> = a^H b (Hermitian), C_o is the output's row over the
    full state vector. A conjugate pair gives the same gamma, so either may be matched.
    """
    values, vectors = np.linalg.eig(np.asarray(A, dtype=float))
    index = match_eigenvalues(values, frequencies)
    row = np.asarray(state_output_row, dtype=float)
    p = vectors[:, index]
    gamma = np.abs(row @ p) / (np.linalg.norm(row) * np.linalg.norm(p, axis=0))
    return gamma, values[index]


def modal_analysis(lin, output: str, row: np.ndarray | None = None) -> Modes:
    """The `Modes` of a `cosim.modes.linearize.LinearModel`, seen from the output named `output`
    (or, given `row`, from that row of C over the states, such as an expression's, which
    `output` then only labels).

    Raises BadInput when `output` is not an output, when the model has no M and K (no energy
    output or no second-order structure; the message says which), or when the output does not
    depend on the states to first order (e.g. an energy, whose gradient vanishes at the
    equilibrium).
    """
    if lin.mass_stiffness is None:
        why = "; ".join(lin.notes) or "the model has no mass and stiffness matrices"
        raise BadInput(f"modal weights need M and K: {why}")
    if row is None and output not in lin.outputs:
        raise BadInput(f"{output!r} is not an output of the model; outputs: {', '.join(lin.outputs)}")
    ms = lin.mass_stiffness
    states = lin.states
    pos = [states.index(n) for n in ms.positions]
    rat = [states.index(n) for n in ms.rates]
    A = np.asarray(lin.system.A, dtype=float)
    B = np.asarray(lin.system.B, dtype=float)
    C = np.asarray(lin.system.C, dtype=float)
    row = C[lin.outputs.index(output)] if row is None else np.asarray(row, dtype=float)
    size = np.max(np.abs(row), initial=0.0)
    # Finite differences leave ~1e-16 relative noise on a zero row (an energy's gradient at its
    # minimum); a row that small next to the other outputs' is zero.
    if size <= np.sqrt(np.finfo(float).eps) * np.max(np.abs(C)) or size == 0.0:
        raise BadInput(
            f"output {output!r} does not depend on the states to first order at the equilibrium "
            "(its row of C is zero), so no mode shows in it; choose a displacement output"
        )
    notes = []
    others = np.delete(row, pos)
    if np.max(np.abs(others), initial=0.0) > 1e-9 * size:
        notes.append(
            f"output {output} depends on states other than the positions; C_m and alpha use "
            "only its position part, gamma its whole row"
        )
    M, K = ms.M, ms.K
    K_dynamics = -M @ A[np.ix_(rat, pos)]
    mismatch = np.max(np.abs(K_dynamics - K)) / max(np.max(np.abs(K)), np.finfo(float).tiny)
    if mismatch > CONSISTENCY_TOLERANCE:
        notes.append(
            f"the energy's K differs from the dynamics' stiffness -M A[rates, positions] by "
            f"{mismatch:.2g} relative: {ms.energy_output} may not be the energy of these dynamics"
        )
    omega, Phi, rigid = mode_shapes(M, K)
    C_o = row[pos]
    c = C_o @ Phi
    gamma, lam = observability(A, row, omega)
    with np.errstate(invalid="ignore", divide="ignore"):
        damping = np.where(rigid | (np.abs(lam) == 0), np.nan, -lam.real / np.abs(lam))
    weights = {
        "energy": np.ones_like(omega),
        "modal": modal_weights(omega, c, rigid),
        "observability": gamma**2,
    }
    return Modes(
        positions=list(ms.positions),
        output=output,
        frequencies=omega,
        rigid=rigid,
        shapes=Phi,
        eigenvalues=lam,
        damping=damping,
        mass=M,
        stiffness=K,
        modal_stiffness=Phi.T @ K @ Phi,
        modal_damping=Phi.T @ (-M @ A[np.ix_(rat, rat)]) @ Phi,
        modal_input=Phi.T @ M @ B[rat, :],
        inputs=lin.inputs,
        output_row=C_o,
        modal_output=c,
        observability=gamma,
        weights=weights,
        notes=notes,
    )
