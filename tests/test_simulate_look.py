"""``cosim simulate`` on the bundled bare plants (no equilibrium under a constant force) and the
input panel of its plot (the step drawn as a step, from its rest before t = 0)."""

import csv

import numpy as np
import pytest
from conftest import FMUS, OSCILLATOR, cosim

OSCILLATOR_PLANT = FMUS / "ThreeMassOscillatorPlant.fmu"
CRANE_PLANT = FMUS / "DoublePendulumCranePlant.fmu"


def crane_plant_slowest_period(m=8.0, m1=0.5, m2=6.0, l2=0.3, ratio=5.0, l1c=0.1, I1=0.0008,
                               I2=0.06, a=1.0, g=9.81):
    """2 pi / |lambda| of the slowest oscillatory eigenvalue of the crane plant linearized at
    rest, from the equations of fmus/src/DoublePendulumCranePlant (Eqs. 39-41 with the force
    as input and the trolley's friction a), independently of cosim."""
    l1 = ratio * l2
    L = l1 + l1c
    M = np.array([[m + m1 + m2, m1 * l1 + m2 * L, m2 * l2],
                  [m1 * l1 + m2 * L, m1 * l1**2 + m2 * L**2 + I1, m2 * l2 * L],
                  [m2 * l2, m2 * l2 * L, m2 * l2**2 + I2]])
    K = np.diag([0.0, m1 * g * l1 + m2 * g * L, m2 * g * l2])
    D = np.diag([a, 0.0, 0.0])
    A = np.block([[np.zeros((3, 3)), np.eye(3)],
                  [-np.linalg.solve(M, K), -np.linalg.solve(M, D)]])
    eigenvalues = np.linalg.eigvals(A)
    oscillatory = eigenvalues[np.abs(eigenvalues.imag) > 1e-6]
    return 2 * np.pi / np.abs(oscillatory).min(), M[0]


def last_row(path):
    with open(path) as stream:
        rows = list(csv.DictReader(stream))
    return len(rows), {key.split()[0]: float(value) for key, value in rows[-1].items()}


def test_the_bare_oscillator_simulates_without_an_equilibrium(tmp_path):
    """A force of 1 N on the free three-mass chain (m = 1 kg each, k = 1 N/m) has no
    equilibrium: the run is sized from the modes at rest (omega^2 = 0, 1, 3 (rad/s)^2, so the
    slowest period is 2 pi s and the run 3 periods, 6 pi s), and the centre of mass moves as
    F t^2 / (2 * 3 m) with the momentum F t; the plant's energy is the work F x1."""
    csv_file = tmp_path / "run.csv"
    result = cosim("simulate", OSCILLATOR_PLANT, "--csv", csv_file, "--points", 101)
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    notes = [line for line in result.stdout.splitlines() if "equilibrium" in line]
    assert len(notes) == 1, result.stdout
    assert "no equilibrium found at force=1" in notes[0]
    assert "about the rest at force=0 (6.283 s)" in notes[0] and "ran 18.85 s" in notes[0]
    count, last = last_row(csv_file)
    assert count == 101
    t = last["time"]
    assert t == pytest.approx(6 * np.pi, rel=1e-9)
    assert (last["x1"] + last["x2"] + last["x3"]) / 3 == pytest.approx(t**2 / 6, rel=1e-6)
    assert last["v1"] + last["v2"] + last["v3"] == pytest.approx(t, rel=1e-6)
    assert last["E"] == pytest.approx(last["x1"], rel=1e-6)


def test_the_bare_crane_simulates_without_an_equilibrium(tmp_path):
    """A force of 1 N on the crane's free trolley: no equilibrium. The run lasts 3 periods of
    the slowest pendulum mode at rest (computed here from the plant's equations); the
    horizontal momentum c11 v + c12 cos(th1) w1 + c13 cos(th2) w2 grows as F t - a x."""
    csv_file = tmp_path / "run.csv"
    result = cosim("simulate", CRANE_PLANT, "--csv", csv_file, "--points", 41)
    assert result.returncode == 0, result.stderr
    notes = [line for line in result.stdout.splitlines() if "equilibrium" in line]
    assert len(notes) == 1 and "no equilibrium found at force=1" in notes[0], result.stdout
    period, (c11, c12, c13) = crane_plant_slowest_period()
    _, last = last_row(csv_file)
    assert last["time"] == pytest.approx(3 * period, rel=1e-6)
    assert f"({period:.4g} s)" in notes[0]
    momentum = (c11 * last["v"] + c12 * np.cos(last["theta1"]) * last["w1"]
                + c13 * np.cos(last["theta2"]) * last["w2"])
    assert momentum == pytest.approx(last["time"] - 1.0 * last["x"], rel=1e-6)
    assert last["x"] > 0.5  # it moved: the force was applied


@pytest.fixture
def figures(monkeypatch):
    """The figures ``cosim simulate --plot`` draws, kept instead of written as PNG."""
    import cosim.report.figures

    kept = []
    monkeypatch.setattr(cosim.report.figures, "png_bytes",
                        lambda figure: kept.append(figure) or b"\x89PNG\r\n\x1a\n")
    yield kept
    import matplotlib.pyplot as plt

    for figure in kept:
        plt.close(figure)


def input_line(axis):
    lines = axis.get_lines()
    return [(np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float))
            for line in lines if len(line.get_xdata()) > 2]


def test_the_plot_shows_the_step_of_the_input(tmp_path, figures):
    """The input panel of a step goes from its rest 0 before t = 0 to 1, limits around both,
    not a flat line at 1 inside 0.96-1.04; the outputs start at t = 0."""
    result = cosim("simulate", OSCILLATOR, "--plot", tmp_path / "s.png", "--points", 201)
    assert result.returncode == 0, result.stderr
    (figure,) = figures
    r_axis, y_axis = figure.axes[:2]
    assert r_axis.get_ylabel() == "r [m]"
    ((time, r),) = input_line(r_axis)
    assert time[0] < 0 and r[0] == 0.0
    assert r[time >= 0].min() == 1.0 and r.max() == 1.0
    low, high = r_axis.get_ylim()
    assert low < 0.0 and high > 1.0 and high - low < 1.3  # both levels inside, with a margin
    left, right = r_axis.get_xlim()
    assert left < time[0] < 0.0 and right >= time[-1]
    ((time_y, y),) = input_line(y_axis)
    assert np.isnan(y[time_y < 0]).all() and np.isfinite(y[time_y >= 0]).all()
    assert y[time_y >= 0][0] == pytest.approx(0.0, abs=1e-12)  # at rest at t = 0


def test_the_plot_shows_a_shaped_input_and_the_step_beside_it(tmp_path, figures):
    """A shaped reference and --compare-step: both staircases start from the rest at 0."""
    shaper = tmp_path / "half.toml"
    shaper.write_text("[shaper]\nmethod = 'zv'\namplitudes = [0.5, 0.5]\ntimes = [0.0, 2.0]\n")
    result = cosim("simulate", OSCILLATOR, "--shaper", shaper, "--compare-step", "--plot",
                   tmp_path / "s.png", "--points", 201, "--stop-time", 8)
    assert result.returncode == 0, result.stderr
    (figure,) = figures
    step, shaped = input_line(figure.axes[0])
    for time, r in (step, shaped):
        assert time[0] == pytest.approx(-0.04 * 8) and r[0] == 0.0
    assert set(np.unique(shaped[1])) == {0.0, 0.5, 1.0}
    assert set(np.unique(step[1])) == {0.0, 1.0}
