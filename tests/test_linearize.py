"""cosim.modes.linearize against closed forms (paper Eqs. 8, 39-41) on the pure-Python models."""

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from models import Crane, Oscillator, Wrapped, complex_step_jacobians

from cosim.errors import BadInput, SimulationFailed
from cosim.modes.linearize import (
    FIRST_DERIVATIVE_STEP,
    LinearizationWarning,
    ModelFunctions,
    equilibrium,
    finite_difference_jacobians,
    json_document,
    linear_model,
    linearize,
    mass_stiffness,
)

# A state far from equilibrium, large angles and rates, where every term of the crane's
# nonlinear equations matters.
GENERIC_X = np.array([0.3, 0.7, -0.9, 0.5, -1.2, 2.0])
GENERIC_U = np.array([0.4])


def relative(a, b):
    return np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(b))


def test_models_satisfy_the_protocol():
    assert isinstance(Oscillator(), ModelFunctions)
    assert isinstance(Crane(), ModelFunctions)


def test_oscillator_closed_loop_matches_eq8_by_finite_differences():
    model = Oscillator(k=1.0, kp=5.0, kd=0.1, exact=False)
    sys = linearize(model, [1.0])
    A, B = model.closed_loop()
    assert relative(sys.A, A) < 1e-6
    assert relative(sys.B, B) < 1e-6
    np.testing.assert_allclose(sys.C[0], [0, 0, 1, 0, 0, 0], atol=1e-9)
    assert list(sys.state_labels) == model.states
    assert list(sys.input_labels) == ["r"]
    assert list(sys.output_labels) == ["y", "F", "E"]


def test_equilibrium_of_the_reference_is_not_zero():
    eq = equilibrium(Oscillator(), [1.0])
    np.testing.assert_allclose(eq.x, [1, 1, 1, 0, 0, 0], atol=1e-12)
    assert eq.residual < 1e-12
    assert "hybr" in eq.message


def test_crane_equilibrium_from_a_swinging_start():
    # A nonlinear solve from swinging, displaced start states.
    model = Crane(start=[-0.5, 0.1, -0.05, 0.2, 0.1, -0.3])
    eq = equilibrium(model, [0.7])
    np.testing.assert_allclose(eq.x, [0.7, 0, 0, 0, 0, 0], atol=1e-12)
    assert eq.residual <= 1e-12
    assert "unstable" not in eq.message


def test_start_states_choose_among_equilibria_and_unstable_is_said():
    # From the payload nearly upside down the solver finds the inverted equilibrium.
    eq = equilibrium(Crane(start=[0, 0, 3.0, 0, 0, 0]), [0.7])
    np.testing.assert_allclose(eq.x, [0.7, 0, np.pi, 0, 0, 0], atol=1e-9)
    assert "unstable (an eigenvalue of A has real part" in eq.message


def test_open_loop_equilibrium_is_flagged_not_isolated():
    eq = equilibrium(Oscillator(kp=0.0, kd=0.0), [0.0])
    np.testing.assert_array_equal(eq.x, np.zeros(6))
    assert "not isolated" in eq.message


def test_equilibrium_that_does_not_exist_raises():
    # dx/dt = x^2 + 1 has no real root.
    model = Wrapped(Oscillator(), derivatives=lambda x, u: x**2 + 1.0)
    with pytest.raises(SimulationFailed, match=r"no equilibrium found at r=0\.5: .*max\|dx/dt\|"):
        equilibrium(model, [0.5])


@pytest.mark.parametrize("ratio", [2.0, 5.0, 8.0])
def test_crane_matches_small_angle_eqs_39_41(ratio):
    model = Crane(ratio=ratio, exact=False)
    lin = linear_model(model, [1.0])
    M, K, A, B = model.small_angle()
    np.testing.assert_allclose(lin.x, [1, 0, 0, 0, 0, 0], atol=1e-12)
    assert relative(lin.system.A, A) < 1e-5
    assert relative(lin.system.B, B) < 1e-5
    # M and K from the Hessian of E: the c_ij, with kp on x (second differences: ~1e-8).
    ms = lin.mass_stiffness
    assert ms.positions == ["x", "theta1", "theta2"]
    np.testing.assert_allclose(ms.M, M, rtol=1e-6, atol=1e-6 * np.max(M))
    np.testing.assert_allclose(ms.K, K, rtol=1e-6, atol=1e-6 * np.max(K))
    assert ms.cross_relative < 1e-7
    # The energy's stiffness is the one driving the dynamics: -M A[rates, positions] = K.
    assert relative(-ms.M @ lin.system.A[3:, :3], ms.K) < 1e-5


@pytest.mark.parametrize("model", [Oscillator(k=0.8), Crane(ratio=3.0)], ids=["oscillator", "crane"])
def test_finite_differences_agree_with_analytic_jacobians(model):
    exact = model.directional_jacobians(GENERIC_X, GENERIC_U)
    fd = finite_difference_jacobians(model, GENERIC_X, GENERIC_U)
    for name, e, f in zip("ABCD", exact, fd):
        assert relative(f, e) < 1e-6, name


def test_step_sweep_chosen_step_on_the_flat_part():
    """Error of the central differences against the complex-step Jacobian, h from 1e-10 to 1e-1
    relative: round-off dominates on the left, truncation on the right; the chosen eps^(1/3) sits
    in the valley between."""
    model = Crane(ratio=5.0)
    exact = complex_step_jacobians(model, GENERIC_X, GENERIC_U)

    def error(h):
        fd = finite_difference_jacobians(model, GENERIC_X, GENERIC_U, relative_step=h)
        return max(relative(f, e) for f, e in zip(fd[:3], exact[:3]))

    steps = np.logspace(-10, -1, 19)
    errors = np.array([error(h) for h in steps])
    chosen = error(FIRST_DERIVATIVE_STEP)
    print("\nh        error")
    for h, e in zip(steps, errors):
        print(f"{h:.1e}  {e:.2e}")
    print(f"chosen h = {FIRST_DERIVATIVE_STEP:.2e}: error {chosen:.2e}")
    assert errors[0] > 100 * errors.min()  # round-off branch
    assert errors[-1] > 100 * errors.min()  # truncation branch
    assert chosen < 10 * errors.min()
    assert chosen < 1e-9


def test_step_at_the_equilibrium_is_accurate():
    # At an equilibrium f ~ 0, so there is no round-off branch; truncation alone is ~h^2.
    model = Crane(ratio=5.0)
    x, u = np.array([1.0, 0, 0, 0, 0, 0]), np.array([1.0])
    exact = complex_step_jacobians(model, x, u)
    fd = finite_difference_jacobians(model, x, u)
    assert relative(fd[0], exact[0]) < 1e-8


def test_directional_derivatives_used_when_they_agree():
    lin = linear_model(Crane(), [1.0])
    assert lin.jacobian_source == "directional derivatives"
    assert lin.jacobian_discrepancy["derivatives"] < 1e-8
    assert lin.notes == []


def test_disagreeing_directional_derivatives_warn_and_fall_back():
    crane = Crane(exact=False)

    def wrong(x, u):
        A, B, C, D = complex_step_jacobians(crane, x, u)
        A = A.copy()
        A[3, 1] *= 1.01  # d(dv/dt)/d(theta1) off by 1 %
        return A, B, C, D

    model = Wrapped(crane, directional_jacobians=wrong)
    with pytest.warns(LinearizationWarning, match=r"der\(v\)"):
        lin = linear_model(model, [1.0])
    assert lin.jacobian_source == "directional derivatives (finite differences for der(v))"
    assert relative(lin.system.A, crane.small_angle()[2]) < 1e-5


def test_non_finite_directional_derivatives_fall_back():
    crane = Crane(exact=False)

    def nan_output(x, u):
        A, B, C, D = complex_step_jacobians(crane, x, u)
        C = C.copy()
        C[1, :] = np.nan  # d sqrt(0) in an FMU's generated code
        return A, B, C, D

    with pytest.warns(LinearizationWarning, match=r"in F \(nan\)"):
        lin = linear_model(Wrapped(crane, directional_jacobians=nan_output), [1.0])
    assert np.isfinite(lin.system.C).all()


def test_oscillator_kink_in_F_uses_finite_differences_for_that_row():
    # F = 0.5 sqrt(v3^2 + (x3 - r)^2) is not differentiable at the equilibrium; a rounding error
    # away from it the exact derivative is a unit vector that central differences average away.
    with pytest.warns(LinearizationWarning, match=r"in F "):
        lin = linear_model(Oscillator(), [1.0], x=[1, 1, 1 + 1e-14, 0, 0, 0])
    assert lin.jacobian_source == "directional derivatives (finite differences for F)"
    np.testing.assert_allclose(lin.system.C[1], 0.0, atol=1e-9)


def test_no_energy_output():
    model = Wrapped(Oscillator(), energy_output=None)
    with pytest.raises(BadInput, match="no energy output"):
        mass_stiffness(model, [1.0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LinearizationWarning)
        lin = linear_model(model, [1.0])
    assert lin.mass_stiffness is None
    assert "no energy output" in lin.notes[-1]
    assert "M" not in json_document(lin)


def test_no_second_order_structure():
    model = Wrapped(Crane(), positions=[], rates=[])
    with pytest.raises(BadInput, match="no second-order structure"):
        mass_stiffness(model, [1.0])


def test_energy_with_position_rate_coupling_warns():
    osc = Oscillator(exact=False)

    def coupled(x, u):
        y = osc.output_values(x, u)
        y[2] += 0.1 * (x[0] - u[0]) * x[3]
        return y

    with pytest.warns(LinearizationWarning, match="couples positions and rates"):
        ms = mass_stiffness(Wrapped(osc, output_values=coupled), [1.0])
    assert ms.cross[0, 0] == pytest.approx(0.1, rel=1e-6)


def test_bad_input_vector():
    with pytest.raises(BadInput, match=r"expected 1 input values \(r\), got 2"):
        linearize(Oscillator(), [1.0, 2.0])


def test_json_document():
    lin = linear_model(Crane(ratio=5.0), [1.0])
    out = json.loads(json.dumps(json_document(lin)))
    assert out["states"] == ["x", "theta1", "theta2", "v", "w1", "w2"]
    assert out["inputs"] == ["r"] and out["outputs"] == ["y", "F", "E"]
    assert np.shape(out["A"]) == (6, 6) and np.shape(out["B"]) == (6, 1)
    assert np.shape(out["C"]) == (3, 6) and np.shape(out["D"]) == (3, 1)
    assert out["positions"] == ["x", "theta1", "theta2"]
    np.testing.assert_allclose(out["K"], Crane(ratio=5.0).small_angle()[1], rtol=1e-6, atol=1e-5)
    eig = np.array([complex(re, im) for re, im in out["eigenvalues"]])
    np.testing.assert_allclose(np.sort_complex(eig),
                               np.sort_complex(np.linalg.eigvals(lin.system.A)), atol=1e-12)
    assert all(eig.real < 0)
    assert "eigenvalues" in str(lin)


# -- the bundled FMUs through cosim.fmi.plant (skipped where the plant layer or the FMUs are missing)

FMUS = Path(__file__).resolve().parent.parent / "fmus"


def _fmu_model(name, **parameters):
    plant_module = pytest.importorskip("cosim.fmi.plant")
    path = FMUS / f"{name}.fmu"
    if not path.exists():
        pytest.skip(f"{path} not built")
    plant = plant_module.Plant(path)
    plant.set_parameters(parameters)
    return plant, plant.model_functions("E")


@pytest.mark.parametrize(
    "name, parameters, reference",
    [("ThreeMassOscillator", {"k": 0.8}, Oscillator(k=0.8)),
     ("DoublePendulumCrane", {"ratio": 3.0}, Crane(ratio=3.0))],
    ids=["oscillator", "crane"],
)
def test_fmu_finite_differences_agree_with_directional_derivatives(name, parameters, reference):
    plant, model = _fmu_model(name, **parameters)
    try:
        exact = model.directional_jacobians(GENERIC_X, GENERIC_U)
        if exact is None:
            pytest.skip(f"{name} provides no directional derivatives")
        fd = finite_difference_jacobians(model, GENERIC_X, GENERIC_U)
        for label, e, f in zip("AB", exact, fd):
            assert relative(f, e) < 1e-6, label
        # The FMU's y and E rows (F has a kink only at rest, not at GENERIC_X).
        assert relative(fd[2], exact[2]) < 1e-6
        # And the FMU is the model of tests/models.py.
        assert relative(exact[0], reference.directional_jacobians(GENERIC_X, GENERIC_U)[0]) < 1e-9
    finally:
        model.close()
        plant.close()


@pytest.mark.parametrize("ratio", [2.0, 5.0, 8.0])
def test_fmu_crane_linear_model(ratio):
    plant, model = _fmu_model("DoublePendulumCrane", ratio=ratio)
    try:
        lin = linear_model(model, [1.0])
    finally:
        model.close()
        plant.close()
    M, K, A, _ = Crane(ratio=ratio).small_angle()
    assert relative(lin.system.A, A) < 1e-5
    np.testing.assert_allclose(lin.mass_stiffness.M, M, rtol=1e-6, atol=1e-6 * np.max(M))
    np.testing.assert_allclose(lin.mass_stiffness.K, K, rtol=1e-6, atol=1e-6 * np.max(K))
