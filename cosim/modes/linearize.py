"""Linearization of a plant about the equilibrium of its reference.

Everything here works on a `ModelFunctions` object: plain functions of the continuous states and
the inputs. `cosim.fmi.plant` provides one over an FMU's Model Exchange interface; the tests provide
pure-Python ones. Nothing here touches fmpy or does I/O.

- `equilibrium(model, u)`: the state where dx/dt = 0 for constant inputs u.
- `linearize(model, u, x)`: the `control.StateSpace` (A, B, C, D) at that state, by central finite
  differences, or by the model's exact directional derivatives cross-checked against them.
- `mass_stiffness(model, u, x)`: M and K over the position states, the Hessian of the model's
  energy output (`E` of the bundled FMUs, the paper's Eq. 33) at the equilibrium.
- `linear_model(model, u, x)`: all of the above in one `LinearModel`; `json_document` turns it into
  the object `cosim linearize --json` prints.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from cosim.errors import BadInput, SimulationFailed

if TYPE_CHECKING:  # python-control and scipy.optimize take seconds to import: only when used
    import control

EPS = np.finfo(float).eps

# Central differences: truncation error ~ h^2 |f'''|, round-off ~ eps |f| / h, balanced at
# h ~ eps^(1/3) times the variable's scale. Second differences (the energy Hessian): truncation
# ~ h^2 |f''''|, round-off ~ eps |f| / h^2, balanced at h ~ eps^(1/4) times the scale.
FIRST_DERIVATIVE_STEP = EPS ** (1 / 3)
SECOND_DERIVATIVE_STEP = EPS ** (1 / 4)

# Relative disagreement (max-norm of the difference over the max-norm of the matrix) above which
# the FMU's directional derivatives are not trusted. Central differences at the step above are
# good to ~1e-9 relative on smooth models, so 1e-6 leaves room and still catches a wrong entry.
JACOBIAN_TOLERANCE = 1e-6

# The energy's position-rate cross block, relative to the larger diagonal block, above which E is
# not of the form T(rates) + V(positions) near the equilibrium.
CROSS_BLOCK_TOLERANCE = 1e-6

# Equilibrium: converged when max|dx/dt| <= EQUILIBRIUM_TOLERANCE * max(1, max|dx/dt| at the start).
EQUILIBRIUM_TOLERANCE = 1e-9


class LinearizationWarning(UserWarning):
    """Something about a linearization the user should know but that does not stop it."""


@runtime_checkable
class ModelFunctions(Protocol):
    """A plant as functions of its continuous states x and real inputs u (FMI Model Exchange).

    `positions[i]` and `rates[i]` are state names with der(positions[i]) = rates[i] (the FMU's
    ModelStructure/Derivatives); both empty when the model has no second-order structure.
    `energy_output` names an output that is the closed loop's energy about the equilibrium of the
    current inputs (`E` of the bundled FMUs), or is None.
    """

    states: list[str]
    inputs: list[str]
    outputs: list[str]
    positions: list[str]
    rates: list[str]
    energy_output: str | None
    nominals: np.ndarray
    start_states: np.ndarray

    def derivatives(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """dx/dt at states x and inputs u."""

    def output_values(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """All outputs, in `outputs` order, at states x and inputs u."""

    def directional_jacobians(
        self, x: np.ndarray, u: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """Exact (A, B, C, D) from the FMU's directional derivatives, or None if it has none."""


@dataclass(frozen=True)
class Equilibrium:
    """The result of `equilibrium`: states `x` with dx/dt = 0 at inputs `u`.

    `residual` is max|dx/dt| at `x`; `nfev` the number of derivative evaluations; `message` says
    how it was found. `A` is the state Jacobian by central differences that the solve ended with
    (at the root before its last Newton polish, which moves it by about the root's tolerance).
    """

    x: np.ndarray
    u: np.ndarray
    residual: float
    nfev: int
    message: str
    A: np.ndarray | None = None


@dataclass(frozen=True)
class MassStiffness:
    """Mass and stiffness matrices over `positions`, from the Hessian of the energy output.

    `M` is the rates block and `K` the positions block of the Hessian of `energy_output` at
    states `x`, inputs `u`, both symmetrised. `cross` is the position-rate block, ~0 when the
    energy is T(rates) + V(positions) near `x`; `cross_relative` is its max-norm over the larger
    of the max-norms of M and K.
    """

    positions: list[str]
    rates: list[str]
    M: np.ndarray
    K: np.ndarray
    cross: np.ndarray
    cross_relative: float
    energy_output: str
    x: np.ndarray
    u: np.ndarray


@dataclass(frozen=True)
class LinearModel:
    """Everything the modal analysis needs about a plant at one operating point.

    `system` is the `control.StateSpace` with the model's state, input and output names;
    `jacobian_source` says whether the Jacobians came from the model's directional derivatives
    or from finite differences (or, row by row, which rows fell back to finite differences);
    `jacobian_discrepancy` holds the largest relative disagreement between the two over the
    state-derivative rows [A B] ("derivatives") and the output rows [C D] ("outputs"), empty when
    the model has no directional derivatives (nan when they returned a non-finite number).
    `mass_stiffness` is None
    when the model lacks an energy output or second-order structure, and `notes` then says why.
    """

    system: control.StateSpace
    x: np.ndarray
    u: np.ndarray
    equilibrium: Equilibrium | None
    positions: list[str]
    rates: list[str]
    mass_stiffness: MassStiffness | None
    jacobian_source: str
    jacobian_discrepancy: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def states(self) -> list[str]:
        return list(self.system.state_labels)

    @property
    def inputs(self) -> list[str]:
        return list(self.system.input_labels)

    @property
    def outputs(self) -> list[str]:
        return list(self.system.output_labels)

    def __str__(self) -> str:
        lines = [
            (f"linear model at {_assignments(self.inputs, self.u)}: {len(self.states)} states, "
             f"Jacobians by {self.jacobian_source}"),
            f"  x = {_assignments(self.states, self.x)}",
        ]
        if self.equilibrium is not None:
            lines.append(f"  equilibrium: {self.equilibrium.message}")
        lines.append("  eigenvalues: " + ", ".join(f"{v:.6g}" for v in eigenvalues(self.system)))
        if self.mass_stiffness is not None:
            ms = self.mass_stiffness
            lines.append(f"  positions: {', '.join(ms.positions)}")
            lines.append(f"  M = {np.array2string(ms.M, precision=6, prefix='  M = ')}")
            lines.append(f"  K = {np.array2string(ms.K, precision=6, prefix='  K = ')}")
        lines.extend(f"  note: {note}" for note in self.notes)
        return "\n".join(lines)


def equilibrium(model: ModelFunctions, u: np.ndarray | None = None) -> Equilibrium:
    """Solve dx/dt = f(x, u) = 0 for x at constant inputs u, starting from `model.start_states`.

    Uses scipy.optimize.root (MINPACK's hybrid Powell method, then Levenberg-Marquardt if that
    fails) on the states scaled by their nominals. Converged when max|f| is at most
    EQUILIBRIUM_TOLERANCE * max(1, max|f(start)|). A nonlinear model can have several equilibria
    (the crane's angles modulo 2 pi, its inverted pendulums); the start states choose among them,
    and `message` says when the one found is unstable. On a continuum of equilibria (a rigid-body
    mode, singular Jacobian) it returns one of them, and says so in `message`.

    Raises SimulationFailed naming the inputs and the residual reached when it does not converge.
    """
    u = _inputs(model, u)
    x0 = np.asarray(model.start_states, dtype=float)
    scale = np.maximum(np.abs(np.asarray(model.nominals, dtype=float)), np.finfo(float).tiny)
    nfev = 0

    def residual(z: np.ndarray) -> np.ndarray:
        nonlocal nfev
        nfev += 1
        return np.asarray(model.derivatives(z * scale, u), dtype=float)

    f0 = residual(x0 / scale)
    tolerance = EQUILIBRIUM_TOLERANCE * max(1.0, float(np.max(np.abs(f0), initial=0.0)))
    if np.max(np.abs(f0), initial=0.0) <= tolerance:
        x, how = x0, "the start states are an equilibrium"
    else:
        x, how = None, ""
        import scipy.optimize

        for method in ("hybr", "lm"):
            sol = scipy.optimize.root(residual, x0 / scale, method=method)
            candidate = sol.x * scale
            if np.max(np.abs(model.derivatives(candidate, u))) <= tolerance:
                x, how = candidate, f"scipy.optimize.root ({method})"
                break
        if x is None:
            worst = float(np.max(np.abs(model.derivatives(candidate, u))))
            raise SimulationFailed(
                f"no equilibrium found at {_assignments(model.inputs, u)}: scipy.optimize.root "
                f"stopped after {nfev} evaluations with max|dx/dt| = {worst:.3g} "
                f"(needed <= {tolerance:.3g}; {sol.message.strip()})"
            )
    f = np.asarray(model.derivatives(x, u), dtype=float)
    A = _central_jacobian(lambda xx: model.derivatives(xx, u), x, _steps(model, x))
    nfev += 2 * len(x) + 1
    rank = np.linalg.matrix_rank(A)
    if rank == len(x) and np.any(f != 0):
        # One Newton step polishes the root scipy's tolerance left (~1e-10 on the crane).
        polished = x - np.linalg.solve(A, f)
        f_polished = np.asarray(model.derivatives(polished, u), dtype=float)
        nfev += 1
        if np.max(np.abs(f_polished)) < np.max(np.abs(f)):
            x, f = polished, f_polished
    res = float(np.max(np.abs(f), initial=0.0))
    message = f"{how}, max|dx/dt| = {res:.3g} after {nfev} evaluations"
    growth = float(np.max(np.linalg.eigvals(A).real, initial=-np.inf))
    if growth > 1e-9 * max(1.0, float(np.max(np.abs(A)))):
        message += f"; unstable (an eigenvalue of A has real part {growth:.3g})"
    if rank < len(x):
        message += (
            f"; not isolated (rank of A is {rank} of {len(x)}, e.g. a rigid-body mode): "
            "one of a continuum of equilibria"
        )
    return Equilibrium(x=np.array(x, dtype=float), u=u, residual=res, nfev=nfev, message=message,
                       A=A)


def newton_view(model: ModelFunctions, u: np.ndarray, outputs: list[str] | None = None,
                iterations: int = 8) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(x, A, C) at the equilibrium of inputs ``u`` by Newton's method on the model's
    directional derivatives (n + 1 calls per Jacobian; one step for a linear plant), or None
    where the model has none, the Jacobian is singular, Newton does not converge within
    ``iterations`` to `equilibrium`'s tolerance, or the derivatives disagree with central
    differences along a direction through all states (then `equilibrium` and differences serve).
    Where a Newton step lands at rest, the Jacobian it was taken with stands for the one there
    if it passes that check (a linear plant's is the same everywhere), else it is made anew.
    Rows of C are checked for ``outputs`` alone (default: all), those a caller reads.
    """
    u = _inputs(model, u)
    x = np.asarray(model.start_states, dtype=float).copy()
    f = np.asarray(model.derivatives(x, u), dtype=float)
    tolerance = EQUILIBRIUM_TOLERANCE * max(1.0, float(np.max(np.abs(f), initial=0.0)))
    stale = False  # A and C are the previous iterate's (checked at x below, else made anew)
    for step in range(iterations + 1):
        found = _directional(model, x, u)
        if found is None:
            return None
        A, C = found
        if np.max(np.abs(f), initial=0.0) <= tolerance:
            break
        try:
            x = x - np.linalg.solve(A, f)
        except np.linalg.LinAlgError:
            return None
        f = np.asarray(model.derivatives(x, u), dtype=float)
        if step < iterations and np.max(np.abs(f), initial=0.0) <= tolerance:
            stale = True  # (a linear plant's Jacobian is the same here: one Jacobian in all)
            break
    else:
        return None
    rows = [i for i, name in enumerate(model.outputs) if outputs is None or name in outputs]
    if not _agrees(model, x, u, A, C, rows):
        if not stale:
            return None
        found = _directional(model, x, u)
        if found is None or not _agrees(model, x, u, *found, rows):
            return None
        A, C = found
    return x, A, C


def _directional(model: ModelFunctions, x: np.ndarray, u: np.ndarray):
    """(A, C) from the model's directional derivatives at (x, u); None without them or where
    they are not finite."""
    found = model.directional_jacobians(x, u)
    if found is None:
        return None
    A, _, C, _ = (np.asarray(m, dtype=float) for m in found)
    if not (np.isfinite(A).all() and np.isfinite(C).all()):
        return None
    return A, C


def _agrees(model: ModelFunctions, x: np.ndarray, u: np.ndarray, A: np.ndarray, C: np.ndarray,
            rows: list[int]) -> bool:
    """Whether A and the ``rows`` of C agree with central differences of the derivatives and
    outputs at (x, u) along one direction through every state, to JACOBIAN_TOLERANCE: a wrong
    entry shows, a right Jacobian agrees to the differences' error."""
    direction = _steps(model, x) * np.where(np.arange(len(x)) % 2, 1.0, -1.0) * (
        1.0 + np.arange(len(x)) / max(1, len(x)))
    for exact, fun, keep in ((A, model.derivatives, slice(None)),
                             (C, model.output_values, rows)):
        central = (np.asarray(fun(x + direction, u), dtype=float)
                   - np.asarray(fun(x - direction, u), dtype=float))[keep] / 2
        predicted = (exact @ direction)[keep]
        size = max(float(np.max(np.abs(predicted), initial=0.0)),
                   float(np.max(np.abs(central), initial=0.0)), np.finfo(float).tiny)
        if not np.max(np.abs(predicted - central), initial=0.0) <= JACOBIAN_TOLERANCE * size:
            return False
    return True


def output_jacobian(model: ModelFunctions, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """C = d outputs / d x at states x and inputs u, by central differences with the step
    `linearize` uses (the settle window's output row, without the rest of a linearization)."""
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    return _central_jacobian(lambda xx: model.output_values(xx, u), x, _steps(model, x))


def linearize(
    model: ModelFunctions, u: np.ndarray | None = None, x: np.ndarray | None = None
) -> control.StateSpace:
    """The state-space model (A, B, C, D) of `model` at states x and inputs u.

    u defaults to zeros (the model has no notion of start inputs); x defaults to the equilibrium
    for u (`equilibrium`). Give x when the equilibrium is not unique (e.g. the open-loop
    oscillator), since the linearization then depends on which one.

    Jacobians: when the model provides directional derivatives they are used, after a check
    against central finite differences row by row (each state derivative's row of [A B], each
    output's row of [C D]); in a row where the two disagree by more than JACOBIAN_TOLERANCE
    relative to the row's size, or the directional derivative is not finite, a
    LinearizationWarning names the row and the finite differences are used there, since they
    describe the function an integrator actually sees (e.g. the oscillator's F = 0.5 sqrt(...)
    has a kink at the equilibrium, where the two legitimately differ). Otherwise
    central differences with step h_i = eps^(1/3) * max(|x_i|, nominal_i) per state (and
    eps^(1/3) * max(|u_j|, 1) per input: inputs carry no nominal here), each rounded so that
    x_i + h_i - x_i is exactly h_i.
    """
    return linear_model(model, u, x, energy=False).system


def mass_stiffness(
    model: ModelFunctions, u: np.ndarray | None = None, x: np.ndarray | None = None
) -> MassStiffness:
    """M and K over the positions: the Hessian of the energy output at the equilibrium for u.

    With z = (positions, rates) and the other states held at x, H = d^2 E / dz^2 by central second
    differences with step eps^(1/4) * max(|z_i|, nominal_i) (E's error is then ~sqrt(eps)
    relative). M is the rates block and K the positions block, each symmetrised as (H + H^T)/2.
    If the cross block exceeds CROSS_BLOCK_TOLERANCE relative to M and K, E is not separable into
    kinetic and potential parts near x; M and K are still returned, with a LinearizationWarning.

    Raises BadInput when the model has no energy output or no second-order structure.
    """
    _require_second_order(model)
    u = _inputs(model, u)
    if x is None:
        x = equilibrium(model, u).x
    x = np.asarray(x, dtype=float)
    index = {name: i for i, name in enumerate(model.states)}
    z_index = [index[name] for name in (*model.positions, *model.rates)]
    e_index = list(model.outputs).index(model.energy_output)

    def energy(z: np.ndarray) -> float:
        xx = x.copy()
        xx[z_index] = z
        return float(model.output_values(xx, u)[e_index])

    z = x[z_index]
    scale = np.maximum(np.abs(z), np.asarray(model.nominals, dtype=float)[z_index])
    h = _exact_steps(z, SECOND_DERIVATIVE_STEP * scale)
    H = _central_hessian(energy, z, h)
    n = len(model.positions)
    K, M, cross = H[:n, :n], H[n:, n:], H[:n, n:]
    K, M = 0.5 * (K + K.T), 0.5 * (M + M.T)
    size = max(np.max(np.abs(M)), np.max(np.abs(K)), np.finfo(float).tiny)
    cross_relative = float(np.max(np.abs(cross)) / size)
    if cross_relative > CROSS_BLOCK_TOLERANCE:
        warnings.warn(
            f"the Hessian of {model.energy_output} couples positions and rates "
            f"(cross block {cross_relative:.2g} of M and K): it is not T(rates) + V(positions) "
            "at this state, so M and K describe it only in part",
            LinearizationWarning,
            stacklevel=2,
        )
    return MassStiffness(
        positions=list(model.positions),
        rates=list(model.rates),
        M=M,
        K=K,
        cross=cross,
        cross_relative=cross_relative,
        energy_output=model.energy_output,
        x=x,
        u=u,
    )


def linear_model(
    model: ModelFunctions,
    u: np.ndarray | None = None,
    x: np.ndarray | None = None,
    energy: bool = True,
) -> LinearModel:
    """`linearize` and, when the model allows it and `energy` is true, `mass_stiffness`, at the
    same operating point (the equilibrium for u unless x is given), in one `LinearModel`.

    A model without an energy output or second-order structure still gets its linearization; the
    `notes` say why M and K are missing.
    """
    u = _inputs(model, u)
    eq = None
    if x is None:
        eq = equilibrium(model, u)
        x = eq.x
    x = np.asarray(x, dtype=float)
    import control

    A, B, C, D, source, discrepancy = _jacobians(model, x, u)
    system = control.StateSpace(
        A, B, C, D, states=list(model.states), inputs=list(model.inputs),
        outputs=list(model.outputs),
    )
    notes = []
    if source.startswith("directional derivatives ("):
        notes.append(f"Jacobians by {source}: the two disagree in those rows")
    ms = None
    if energy:
        try:
            ms = mass_stiffness(model, u, x)
        except BadInput as err:
            notes.append(str(err))
    return LinearModel(
        system=system,
        x=x,
        u=u,
        equilibrium=eq,
        positions=list(model.positions),
        rates=list(model.rates),
        mass_stiffness=ms,
        jacobian_source=source,
        jacobian_discrepancy=discrepancy,
        notes=notes,
    )


def eigenvalues(system: control.StateSpace) -> np.ndarray:
    """The eigenvalues of A, sorted by magnitude, then imaginary part (a stable order to print)."""
    values = np.linalg.eigvals(np.asarray(system.A, dtype=float))
    return values[np.lexsort((values.imag, np.abs(values)))]


def json_document(lin: LinearModel) -> dict:
    """The object `cosim linearize --json` prints (README: Commands): names, A, B, C, D as nested lists
    of rows, eigenvalues as [re, im] pairs, and positions, M, K when the energy gave them."""
    sys = lin.system
    out = {
        "states": lin.states,
        "inputs": lin.inputs,
        "outputs": lin.outputs,
        "A": np.asarray(sys.A, dtype=float).tolist(),
        "B": np.asarray(sys.B, dtype=float).tolist(),
        "C": np.asarray(sys.C, dtype=float).tolist(),
        "D": np.asarray(sys.D, dtype=float).tolist(),
        "eigenvalues": [[float(v.real), float(v.imag)] for v in eigenvalues(sys)],
    }
    if lin.mass_stiffness is not None:
        out["positions"] = list(lin.mass_stiffness.positions)
        out["M"] = lin.mass_stiffness.M.tolist()
        out["K"] = lin.mass_stiffness.K.tolist()
    return out


def finite_difference_jacobians(
    model: ModelFunctions, x: np.ndarray, u: np.ndarray, relative_step: float = FIRST_DERIVATIVE_STEP
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C, D) by central differences with step relative_step * max(|v|, nominal) per state
    and relative_step * max(|v|, 1) per input. The default step is the one `linearize` uses;
    other values are for studying the step (tests/test_linearize.py sweeps it)."""
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    hx = _steps(model, x, relative_step)
    hu = _exact_steps(u, relative_step * np.maximum(np.abs(u), 1.0))
    A = _central_jacobian(lambda xx: model.derivatives(xx, u), x, hx)
    B = _central_jacobian(lambda uu: model.derivatives(x, uu), u, hu)
    C = _central_jacobian(lambda xx: model.output_values(xx, u), x, hx)
    D = _central_jacobian(lambda uu: model.output_values(x, uu), u, hu)
    return A, B, C, D


def _jacobians(model, x, u):
    """(A, B, C, D, source, discrepancy): the directional derivatives where they agree with central
    differences, row by row (a state derivative or an output), finite differences elsewhere."""
    fd = finite_difference_jacobians(model, x, u)
    exact = model.directional_jacobians(x, u)
    if exact is None:
        return (*fd, "finite differences", {})
    exact = [np.asarray(m, dtype=float).reshape(f.shape) for m, f in zip(exact, fd)]
    names = [f"der({s})" for s in model.states] + list(model.outputs)
    e_rows = np.vstack([np.hstack(exact[:2]), np.hstack(exact[2:])])
    f_rows = np.vstack([np.hstack(fd[:2]), np.hstack(fd[2:])])
    relative = _row_discrepancy(e_rows, f_rows, len(model.states))
    bad = ~(relative <= JACOBIAN_TOLERANCE)  # nan (a non-finite derivative) is bad too
    rows = np.where(bad[:, None], f_rows, e_rows)
    n = len(model.states)
    A, B, C, D = rows[:n, :n], rows[:n, n:], rows[n:, :n], rows[n:, n:]
    discrepancy = {
        "derivatives": float(np.max(relative[:n], initial=0.0)),
        "outputs": float(np.max(relative[n:], initial=0.0)),
    }
    source = "directional derivatives"
    if bad.any():
        which = [name for name, b in zip(names, bad) if b]
        detail = ", ".join(f"{name} ({r:.2g})" for name, r, b in zip(names, relative, bad) if b)
        warnings.warn(
            f"the model's directional derivatives disagree with central finite differences in "
            f"{detail}, relative (tolerance {JACOBIAN_TOLERANCE:g}; a non-smooth function at this "
            "point?): using the finite differences there",
            LinearizationWarning,
            stacklevel=3,
        )
        source = ("finite differences" if bad.all()
                  else f"directional derivatives (finite differences for {', '.join(which)})")
    return A, B, C, D, source, discrepancy


def _row_discrepancy(exact, fd, n_states):
    """max|exact - fd| per row over the row's size; rows much smaller than their block (state
    derivatives, outputs) count as zero-sized, so rounding noise on a zero row is no disagreement."""
    out = np.empty(exact.shape[0])
    for block in (slice(0, n_states), slice(n_states, exact.shape[0])):
        e, f = exact[block], fd[block]
        if e.size == 0:
            continue
        finite = np.isfinite(e).all(axis=1)
        floor = np.sqrt(EPS) * max(np.max(np.abs(np.where(np.isfinite(e), e, 0.0))),
                                   np.max(np.abs(f)), np.finfo(float).tiny)
        size = np.maximum(np.maximum(np.max(np.abs(np.where(np.isfinite(e), e, 0.0)), axis=1,
                                            initial=0.0),
                                     np.max(np.abs(f), axis=1, initial=0.0)), floor)
        with np.errstate(invalid="ignore"):
            rel = np.max(np.abs(e - f), axis=1, initial=0.0) / size
        out[block] = np.where(finite, rel, np.nan)
    return out


def _require_second_order(model) -> None:
    if model.energy_output is None:
        raise BadInput(
            "the model has no energy output (such as the bundled FMUs' `E`): the mass and stiffness "
            "matrices cannot be recovered, so the modal and observability weights and the "
            "residual energy cannot be computed"
        )
    if model.energy_output not in model.outputs:
        raise BadInput(f"energy output {model.energy_output!r} is not among the model's outputs")
    if not model.positions or not model.rates:
        raise BadInput(
            "the model has no second-order structure (no state is declared the derivative of "
            "another): positions and rates are unknown, so M and K cannot be recovered"
        )
    if len(model.positions) != len(model.rates):
        raise BadInput(
            f"the model has {len(model.positions)} positions but {len(model.rates)} rates"
        )
    unknown = [n for n in (*model.positions, *model.rates) if n not in model.states]
    if unknown:
        raise BadInput(f"positions/rates name unknown states: {', '.join(unknown)}")


def _inputs(model, u) -> np.ndarray:
    if u is None:
        return np.zeros(len(model.inputs))
    u = np.atleast_1d(np.asarray(u, dtype=float))
    if u.shape != (len(model.inputs),):
        raise BadInput(f"expected {len(model.inputs)} input values ({', '.join(model.inputs)}), "
                       f"got {u.size}")
    return u


def _steps(model, x, relative_step=FIRST_DERIVATIVE_STEP) -> np.ndarray:
    nominal = np.abs(np.asarray(model.nominals, dtype=float))
    return _exact_steps(x, relative_step * np.maximum(np.abs(x), nominal))


def _exact_steps(v, h) -> np.ndarray:
    # The step actually taken is (v + h) - v after rounding; dividing by it removes that error.
    v = np.asarray(v, dtype=float)
    h = np.where(h > 0, h, FIRST_DERIVATIVE_STEP)
    return (v + h) - v


def _central_jacobian(fun, v, h) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    columns = []
    for i in range(len(v)):
        up, down = v.copy(), v.copy()
        up[i] += h[i]
        down[i] -= h[i]
        columns.append((np.asarray(fun(up), dtype=float) - np.asarray(fun(down), dtype=float))
                       / (2 * h[i]))
    if not columns:
        return np.zeros((len(np.atleast_1d(fun(v))), 0))
    return np.column_stack(columns)


def _central_hessian(fun, z, h) -> np.ndarray:
    n = len(z)
    H = np.zeros((n, n))
    f0 = fun(z)

    def at(steps):
        zz = z.copy()
        for i, s in steps:
            zz[i] += s * h[i]
        return fun(zz)

    for i in range(n):
        H[i, i] = (at([(i, 1)]) - 2 * f0 + at([(i, -1)])) / h[i] ** 2
        for j in range(i):
            H[i, j] = H[j, i] = (
                at([(i, 1), (j, 1)]) - at([(i, 1), (j, -1)])
                - at([(i, -1), (j, 1)]) + at([(i, -1), (j, -1)])
            ) / (4 * h[i] * h[j])
    return H


def _assignments(names, values) -> str:
    return ", ".join(f"{n}={v:.6g}" for n, v in zip(names, values)) or "no inputs"
