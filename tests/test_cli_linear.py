"""`cosim linearize` and `cosim modes` as a user runs them (README: the linearize --json object)."""

import json

import numpy as np
import pytest
from closed_form import oscillator_matrices
from conftest import CRANE, OSCILLATOR, cosim
from faulty import faulty_fmu


def order(values):
    return sorted(values, key=lambda z: (round(z.real, 6), z.imag))


def test_linearize_json_is_the_documented_object():
    result = cosim("linearize", OSCILLATOR, "--set", "k=1.4", "--energy", "E", "--json")
    assert result.returncode == 0, result.stderr
    document = json.loads(result.stdout)
    assert document["states"] == ["x1", "x2", "x3", "v1", "v2", "v3"]
    assert document["inputs"] == ["r"] and document["outputs"] == ["y", "F", "E"]
    A, B = oscillator_matrices(k=1.4)  # Eq. 8 with the PD of Eq. 35
    np.testing.assert_allclose(document["A"], A, atol=1e-6)
    np.testing.assert_allclose(document["B"], B, atol=1e-6)
    assert np.shape(document["C"]) == (3, 6) and np.shape(document["D"]) == (3, 1)
    eigenvalues = order(complex(re, im) for re, im in document["eigenvalues"])
    np.testing.assert_allclose(order(np.linalg.eigvals(A)), eigenvalues, atol=1e-6)
    assert document["positions"] == ["x1", "x2", "x3"]
    np.testing.assert_allclose(document["M"], np.eye(3), atol=1e-6)  # unit masses
    np.testing.assert_allclose(document["K"], [[1.4 + 5, -1.4, 0], [-1.4, 2.8, -1.4], [0, -1.4, 1.4]],
                               atol=1e-5)  # k's springs plus kp on mass 1 (Eq. 33)


def test_linearize_table_and_modes():
    result = cosim("linearize", CRANE, "--set", "ratio=5")
    assert result.returncode == 0, result.stderr
    assert "natural omega" in result.stdout and "damped omega" in result.stdout
    # each eigenvalue row: re, im, natural |lambda|, damped |Im lambda|, f, damping
    eigen = [line.split() for line in result.stdout.splitlines() if line.rstrip()[-1:].isdigit()
             and "j" in line]
    for re_, im, natural, damped, _, damping in eigen:
        value = complex(float(re_), float(im.rstrip("j")))
        assert float(natural) == pytest.approx(abs(value), rel=1e-5)
        assert float(damped) == pytest.approx(float(natural) * np.sqrt(1 - float(damping) ** 2),
                                              rel=1e-4)
    modes = cosim("modes", CRANE, "--output", "y", "--set", "ratio=5", "--energy", "E")
    assert modes.returncode == 0, modes.stderr
    assert "undamped omega" in modes.stdout and "damping left out" in modes.stdout
    rows = [line.split() for line in modes.stdout.splitlines() if line.strip()[:1].isdigit()]
    # the undamped first mode of M and K is not the damped loop's |lambda| (0.8054 vs 0.8060):
    # each is labelled for what it is
    assert float(rows[0][1]) == pytest.approx(0.805368, rel=1e-4)
    assert min(float(e[2]) for e in eigen) == pytest.approx(0.806035, rel=1e-4)
    alpha = [float(row[5]) for row in rows]
    gamma2 = [float(row[6]) for row in rows]
    # Fig. 15: the crane's second mode carries the largest weight, the third the smallest
    assert alpha.index(max(alpha)) == 1 and alpha.index(min(alpha)) == 2
    assert gamma2.index(max(gamma2)) == 1 and gamma2.index(min(gamma2)) == 2


@pytest.mark.parametrize("args, message", [
    (("modes", OSCILLATOR, "--output", "x9"), "'x9' is not an output"),
    (("modes", OSCILLATOR, "--output", "E"), "does not depend on the states to first order"),
    (("linearize", OSCILLATOR, "--set", "k=stiff"), "'stiff' is not a number"),
    (("linearize", OSCILLATOR, "--set", "kk=1"), "did you mean 'k'"),
    (("linearize", "missing.fmu"), "no such file"),
])
def test_bad_input_is_status_2_and_one_line(args, message):
    result = cosim(*args)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr


def test_a_co_simulation_only_fmu_cannot_be_linearized(tmp_path):
    fmu = faulty_fmu("FaultyError", tmp_path)
    result = cosim("linearize", fmu)
    assert result.returncode == 2
    assert "has no Model Exchange interface" in result.stderr
