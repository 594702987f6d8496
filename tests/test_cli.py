"""The command line: exit statuses, one-line messages, files written whole (README: Commands)."""

import csv

import numpy as np
import pytest
from conftest import CRANE, OSCILLATOR, ROOT, cosim, cosim_process, one_line_error


@pytest.mark.parametrize("fmu", [OSCILLATOR, CRANE])
def test_info_lists_the_documented_names(fmu):
    result = cosim("info", fmu)
    assert result.returncode == 0, result.stderr
    out = result.stdout
    assert "FMI 2.0: CoSimulation, ModelExchange" in out
    for name in ("r ", "y ", "F ", "E ", "kp = ", "kd = "):
        assert name in out
    assert "stop time: " in out and "tolerance: 1e-08" in out


def test_simulate_writes_csv_and_plot(tmp_path):
    csv_file, png_file = tmp_path / "run.csv", tmp_path / "run.png"
    result = cosim("simulate", CRANE, "--set", "ratio=5", "--csv", csv_file, "--plot", png_file,
                   "--points", 61)
    assert result.returncode == 0, result.stderr
    with open(csv_file) as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == 61
    # each column headed with the FMU's unit
    assert list(rows[0]) == ["time [s]", "r [m]", "y [m]", "F [J]", "E [J]", "x [m]",
                             "theta1 [rad]", "theta2 [rad]", "v [m/s]", "w1 [rad/s]",
                             "w2 [rad/s]"]
    # a step ends at 0, so the run is the settle window: three periods of the slowest flexible
    # mode, 2 pi / |lambda| with |lambda| = 0.806035 rad/s at ratio 5 (cosim linearize)
    assert float(rows[-1]["time [s]"]) == pytest.approx(3 * 2 * np.pi / 0.806035, rel=1e-5)
    # y is Eq. 42's payload displacement, (l1 + l1c)*theta1 + l2*theta2, l1 = 5*0.3
    last = {k.split()[0]: float(v) for k, v in rows[-1].items()}
    assert last["y"] == pytest.approx(1.6 * last["theta1"] + 0.3 * last["theta2"], rel=1e-9)
    assert png_file.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "wrote" in result.stdout and "x " in result.stdout


def test_simulate_with_a_shaper_file(tmp_path):
    shaper = tmp_path / "half.toml"
    shaper.write_text("[shaper]\nmethod = 'zv'\namplitudes = [0.5, 0.5]\ntimes = [0.0, 2.0]\n")
    result = cosim("simulate", OSCILLATOR, "--shaper", shaper, "--csv", tmp_path / "s.csv",
                   "--points", 5, "--stop-time", 2)
    assert result.returncode == 0, result.stderr
    data = np.genfromtxt(tmp_path / "s.csv", delimiter=",", skip_header=1)
    np.testing.assert_allclose(data[:, 0], [0.0, 0.5, 1.0, 1.5, 2.0])
    np.testing.assert_allclose(data[:, 1], [0.5, 0.5, 0.5, 0.5, 1.0])


def test_simulate_runs_past_the_shaper_and_compares_with_the_step(tmp_path):
    """By default the run goes on past the shaper's end by the settle window; --compare-step
    adds the unshaped step at the same times, --plot-var picks what to draw."""
    shaper = ROOT / "specs" / "paper" / "table1-modal.toml"
    csv_file, png_file = tmp_path / "s.csv", tmp_path / "s.png"
    result = cosim("simulate", OSCILLATOR, "--shaper", shaper, "--compare-step", "--csv",
                   csv_file, "--plot", png_file, "--plot-var", "y", "--plot-var", "x1",
                   "--points", 401)
    assert result.returncode == 0, result.stderr
    with open(csv_file) as stream:
        rows = list(csv.DictReader(stream))
    # the oscillator's slowest flexible mode: |lambda| = 0.574754 rad/s (k = 1)
    window = 3 * 2 * np.pi / 0.574754
    assert float(rows[-1]["time [s]"]) == pytest.approx(12.0 + window, rel=1e-5)
    assert "3 periods of the slowest flexible mode" in result.stdout
    assert "r (step) [m]" in rows[0] and "y (step) [m]" in rows[0]
    assert all(float(row["r (step) [m]"]) == 1.0 for row in rows)  # the step: at 1 from t = 0
    after = [row for row in rows if float(row["time [s]"]) > 12.0]
    # past T the shaped output stays within Eq. 38's F of the move (Table 1's F ~ 0.03), the
    # step's keeps swinging by several times that
    shaped = max(abs(float(row["y [m]"]) - 1.0) for row in after)
    unshaped = max(abs(float(row["y (step) [m]"]) - 1.0) for row in after)
    assert shaped < 0.1 and unshaped > 3 * shaped
    assert png_file.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bad = cosim("simulate", OSCILLATOR, "--plot-var", "x33", "--plot", tmp_path / "x.png")
    one_line_error(bad, 2, "did you mean 'x3'")
    both = cosim("simulate", OSCILLATOR, "--stop-time", "5", "--settle-window", "3")
    one_line_error(both, 2, "not both")
    assert not (tmp_path / "x.png").exists()


@pytest.mark.parametrize(
    "args, status, message",
    [
        (("simulate", "missing.fmu"), 2, "no such file"),
        (("simulate", OSCILLATOR, "--set", "kk=1"), 2, "did you mean 'k'"),
        (("simulate", OSCILLATOR, "--set", "k=soft"), 2, "'soft' is not a number"),
        (("simulate", OSCILLATOR, "--set", "k"), 2, "expects NAME=VALUE"),
        (("simulate", OSCILLATOR, "--set", "y=1"), 2, "cannot be set"),
        (("simulate", OSCILLATOR, "--set", "m3=0"), 2, "the FMU said: [Error]"),
        (("simulate", OSCILLATOR, "--stop-time", "-1"), 2, "must be positive"),
        (("simulate", OSCILLATOR, "--shaper", "none.toml"), 2, "shaper file not found"),
        (("simulate", OSCILLATOR, "--csv", "/no/such/dir/x.csv"), 2, "does not exist"),
        (("simulate", OSCILLATOR, "--plot", "x.jpg"), 2, "ending in .png"),
        (("info", ROOT / "README.md"), 2, "not a ZIP archive"),
    ],
)
def test_bad_input_is_status_2_and_one_line(args, status, message, tmp_path):
    # the exit status and stderr of a real process, as a user runs the command
    result = cosim_process(*args, cwd=tmp_path, timeout=120)
    one_line_error(result, status, message)
    assert list(tmp_path.iterdir()) == []


def test_bad_shaper_leaves_no_output(tmp_path):
    shaper = tmp_path / "bad.toml"
    shaper.write_text("[shaper]\namplitudes = [0.5, 0.5]\ntimes = [2.0, 1.0]\n")
    result = cosim_process("simulate", OSCILLATOR, "--shaper", shaper, "--csv",
                           tmp_path / "out.csv", timeout=120)
    one_line_error(result, 2, "strictly ascending")
    assert not (tmp_path / "out.csv").exists()
