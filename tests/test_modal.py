"""cosim.modes.modal against the paper: Eqs. 9, 11-12, 17, 37 and the weight orderings of Figs. 8, 15."""

import numpy as np
import pytest
from models import Crane, Oscillator, Wrapped

from cosim.errors import BadInput
from cosim.modes.linearize import linear_model
from cosim.modes.modal import METHODS, match_eigenvalues, modal_analysis, modal_weights, mode_shapes

K_RANGE = np.linspace(0.6, 1.4, 9)  # Sect. 6.1's uncertainty in k
RATIO_RANGE = np.linspace(2.0, 8.0, 13)  # Sect. 6.2's uncertainty in l1/l2


def oscillator_modes(k=1.0, exact=True, **kw):
    return modal_analysis(linear_model(Oscillator(k=k, exact=exact, **kw), [1.0]), "y")


def crane_modes(ratio=5.0, exact=True):
    return modal_analysis(linear_model(Crane(ratio=ratio, exact=exact), [1.0]), "y")


def test_mass_normalised_shapes_eqs_21_22():
    for modes in (oscillator_modes(0.7), crane_modes(3.0)):
        Phi, M, K = modes.shapes, modes.mass, modes.stiffness
        np.testing.assert_allclose(Phi.T @ M @ Phi, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(Phi.T @ K @ Phi, np.diag(modes.frequencies**2),
                                   atol=1e-10 * np.max(K))
        assert np.all(np.diff(modes.frequencies) > 0)
        assert not modes.rigid.any()


def test_oscillator_modal_form_eq37():
    """Eq. 37: modal stiffness diag(0.33, 2.42, 6.24), modal damping and input Phi^T D kp.

    The paper's modes are ours with the signs (+, -, -): with them, Eq. 37's damping matrix
    and input are reproduced entry by entry, except the first input, 0.484 in the paper, which
    Phi^T D kp gives as 0.488 (we take 0.484 as a slip; the other five entries agree to the
    digits printed, 1 %)."""
    modes = oscillator_modes(1.0, exact=False)
    np.testing.assert_allclose(np.diag(modes.modal_stiffness), [0.33, 2.42, 6.24], atol=0.007)
    off = modes.modal_stiffness - np.diag(np.diag(modes.modal_stiffness))
    assert np.max(np.abs(off)) < 1e-8
    signs = np.sign(modes.modal_input[:, 0]) * np.sign([0.484, -1.115, -4.85])
    S = np.diag(signs)
    np.testing.assert_allclose(S @ modes.modal_input[:, 0], [0.484, -1.115, -4.85], rtol=1e-2)
    np.testing.assert_allclose(S @ modes.modal_input[:, 0], [0.48836, -1.11493, -4.84958],
                               rtol=1e-4)
    np.testing.assert_allclose(np.diag(signs), np.diag([1, -1, -1]))
    paper_damping = [[0.001, -0.002, -0.01], [-0.002, 0.005, 0.022], [-0.01, 0.022, 0.094]]
    np.testing.assert_allclose(S @ modes.modal_damping @ S, paper_damping, atol=6e-4)


def test_open_loop_oscillator_modes_eq9():
    # kp = kd = 0: a continuum of equilibria, so linearize about a given state on it.
    lin = linear_model(Oscillator(kp=0.0, kd=0.0), [0.0], x=[0.5, 0.5, 0.5, 0, 0, 0])
    modes = modal_analysis(lin, "y")
    np.testing.assert_allclose(modes.frequencies, [0, 1, np.sqrt(3)], atol=1e-6)
    np.testing.assert_array_equal(modes.rigid, [True, False, False])
    eq9 = np.array([[0.5774, 0.5774, 0.5774], [-0.7071, 0, 0.7071], [0.4082, -0.8165, 0.4082]]).T
    for j in range(3):
        shape = modes.shapes[:, j] * np.sign(modes.shapes[:, j] @ eq9[:, j])
        np.testing.assert_allclose(shape, eq9[:, j], atol=1e-4)
    # Eqs. 11-12 up to the sign of each mode: modal input and modal output row.
    np.testing.assert_allclose(np.abs(modes.modal_output), [0.5774, 0.7071, 0.4082], atol=1e-4)
    assert np.isnan(modes.damping[0])
    np.testing.assert_allclose(modes.damping[1:], 0, atol=1e-9)
    # Eq. 27 with omega_1 the lowest nonzero frequency (1): alpha = c^2 (1, 1, 1/3); the rigid
    # mode gets c_1^2.
    np.testing.assert_allclose(modes.weights["modal"], [1 / 3, 1 / 2, 1 / 18], rtol=1e-6)


def test_energy_cost_is_eq17():
    rng = np.random.default_rng(3)
    for modes in (oscillator_modes(1.3), crane_modes(6.0)):
        q, v, target = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
        dq = q - target
        eq17 = 0.5 * v @ modes.mass @ v + 0.5 * dq @ modes.stiffness @ dq
        assert modes.residual_cost(q, v, target, "energy") == pytest.approx(eq17, rel=1e-12)
        # Many states at once: one cost each.
        many = modes.residual_cost(np.stack([q, target]), np.stack([v, 0 * v]), target, "energy")
        np.testing.assert_allclose(many, [eq17, 0.0], rtol=1e-12, atol=1e-300)


def test_weighted_costs_eqs_28_31_weight_each_mode():
    modes = crane_modes(5.0)
    target = np.array([1.0, 0, 0])
    for i in range(3):
        # A state in mode i alone: every method's cost is that mode's energy times its weight.
        q = target + 0.01 * modes.shapes[:, i]
        v = 0.02 * modes.shapes[:, i]
        energy_i = 0.5 * (0.02**2 + modes.frequencies[i] ** 2 * 0.01**2)
        for method in METHODS:
            assert modes.residual_cost(q, v, target, method) == pytest.approx(
                modes.weights[method][i] * energy_i, rel=1e-10)


def test_modal_weights_eq27():
    modes = oscillator_modes(1.0)
    c, w = modes.modal_output, modes.frequencies
    np.testing.assert_allclose(modes.weights["modal"], c**2 * w[0] ** 2 / w**2, rtol=1e-12)
    assert modes.weights["modal"][0] == pytest.approx(c[0] ** 2)
    np.testing.assert_allclose(modal_weights(np.zeros(2), [0.5, 2.0], np.array([True, True])),
                               [0.25, 4.0])


def test_observability_matches_modes_by_frequency():
    modes = crane_modes(5.0)
    np.testing.assert_allclose(np.abs(modes.eigenvalues), modes.frequencies, rtol=0.01)
    assert np.all((modes.observability >= 0) & (modes.observability <= 1))
    # Hermitian inner product: the conjugate eigenvector gives the same gamma.
    assert list(match_eigenvalues(np.array([-1 + 3j, -1 - 3j, -0.1 + 1j, -0.1 - 1j]), [1, 3])) == [2, 0]


OSCILLATOR_WEIGHTS = {  # k: (alpha, gamma^2), Eq. 27 and Eq. 30 on the closed loop of Sect. 6.1
    0.6: ([7.004521e-01, 4.167730e-02, 9.361097e-06], [5.788679e-01, 1.193090e-01, 3.787065e-05]),
    1.0: ([6.838072e-01, 4.282246e-02, 1.098629e-04], [5.140115e-01, 9.173526e-02, 2.864240e-04]),
    1.4: ([6.668654e-01, 4.381721e-02, 4.890244e-04], [4.641700e-01, 7.664200e-02, 9.780000e-04]),
}


def test_oscillator_weights_fig8():
    """Fig. 8: both weightings put the most on mode 1 and the least on mode 3, over 0.6 <= k <= 1.4;
    the observability weights vary more with k than alpha does (as the paper says)."""
    print("\n   k   alpha_1..3                        gamma^2_1..3")
    alphas, gammas = [], []
    for k in K_RANGE:
        modes = oscillator_modes(k)
        a, g = modes.weights["modal"], modes.weights["observability"]
        print(f"{k:4.2f}  {a}  {g}")
        for w in (a, g):
            assert np.argmax(w) == 0 and np.argmin(w) == 2
        alphas.append(a)
        gammas.append(g)
    for k, (a, g) in OSCILLATOR_WEIGHTS.items():
        modes = oscillator_modes(k)
        np.testing.assert_allclose(modes.weights["modal"], a, rtol=1e-4)
        np.testing.assert_allclose(modes.weights["observability"], g, rtol=1e-3)
    spread_alpha, spread_gamma = np.ptp(np.array(alphas)[:, 0]), np.ptp(np.array(gammas)[:, 0])
    assert spread_gamma > 3 * spread_alpha


CRANE_WEIGHTS = {  # l1/l2: (alpha, gamma^2), output y = L theta1 + l2 theta2 (Eq. 42)
    2.0: ([3.455347e-04, 1.047638e-02, 4.456368e-06], [5.457323e-03, 3.906841e-02, 8.977378e-07]),
    5.0: ([1.250069e-03, 1.840915e-02, 5.307373e-07], [4.655275e-03, 4.271768e-02, 2.910303e-08]),
    8.0: ([2.706866e-03, 2.522330e-02, 3.423230e-06], [4.558569e-03, 3.898382e-02, 8.341703e-08]),
}


def test_crane_weights_fig15():
    """Fig. 15: both weightings put the most on mode 2 and the least on mode 3 over 2 <= l1/l2 <= 8.
    Mode 1 is the closed loop's lowest (the trolley under its PD, ~0.8 rad/s)."""
    print("\nratio  omega_1..3  alpha_1..3  gamma^2_1..3")
    alphas, gammas = [], []
    for ratio in RATIO_RANGE:
        modes = crane_modes(ratio)
        a, g = modes.weights["modal"], modes.weights["observability"]
        print(f"{ratio:4.1f}  {modes.frequencies}  {a}  {g}")
        for w in (a, g):
            assert np.argmax(w) == 1 and np.argmin(w) == 2
        alphas.append(a[1])
        gammas.append(g[1])
    # As the paper says of Fig. 15: alpha varies more than gamma^2 (relative, on mode 2).
    assert np.ptp(alphas) / np.mean(alphas) > 5 * np.ptp(gammas) / np.mean(gammas)
    for ratio, (a, g) in CRANE_WEIGHTS.items():
        modes = crane_modes(ratio, exact=False)
        np.testing.assert_allclose(modes.weights["modal"], a, rtol=1e-4)
        # gamma_3^2 ~ 1e-8 is the tiny projection of a stiff mode: compare it absolutely.
        np.testing.assert_allclose(modes.weights["observability"], g, rtol=1e-4, atol=1e-9)


def test_crane_mode_frequencies_and_damping():
    modes = crane_modes(5.0)
    np.testing.assert_allclose(modes.frequencies, [0.805368, 3.162526, 14.706122], rtol=1e-5)
    np.testing.assert_allclose(modes.damping, [7.547445e-02, 2.009824e-02, 4.307612e-05], rtol=1e-3)


def test_modes_print_themselves():
    text = str(crane_modes(5.0))
    assert "alpha_i" in text and "gamma_i^2" in text and "theta1" in text
    assert "3.16253" in text


def test_errors():
    lin = linear_model(Crane(), [1.0])
    with pytest.raises(BadInput, match="'z' is not an output of the model; outputs: y, F, E"):
        modal_analysis(lin, "z")
    with pytest.raises(BadInput, match="output 'E' does not depend on the states to first order"):
        modal_analysis(lin, "E")
    with pytest.raises(BadInput, match="unknown cost method 'minimax'"):
        modal_analysis(lin, "y").residual_cost(np.zeros(3), np.zeros(3), np.zeros(3), "minimax")
    no_energy = linear_model(Wrapped(Crane(), energy_output=None), [1.0])
    with pytest.raises(BadInput, match="modal weights need M and K: .*no energy output"):
        modal_analysis(no_energy, "y")
    with pytest.raises(BadInput, match="mass matrix is not positive definite"):
        mode_shapes(-np.eye(2), np.eye(2))
