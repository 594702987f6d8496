"""Classic shapers: residual vibration (Eqs. 1-3), closed forms, insensitivity, convolution, CLI."""

import math
import subprocess
import sys
import tomllib

import numpy as np
import pytest
from click.testing import CliRunner

from cosim.cli.group import Group as Group  # the main group's error handling
from cosim.cli.shaper import shaper_command
from cosim.errors import BadInput
from cosim.shapers.classic import (
    SHAPERS,
    classic,
    convolve,
    ei,
    multi_mode,
    residual_vibration,
    si,
    two_hump_ei,
    zv,
    zvd,
    zvdd,
)
from cosim.shapers.filter import Shaper, read_shaper

F = 2.0  # design frequency [Hz]
DAMPINGS = [0.0, 0.05, 0.2, 0.4]


def damped_period(f, z):
    return 1 / (f * math.sqrt(1 - z**2))


def test_residual_vibration_is_one_for_the_step_and_vectorised():
    f = np.linspace(0.1, 10, 7)
    np.testing.assert_allclose(residual_vibration(Shaper.step(), f, 0.1), np.ones(7), atol=1e-15)
    assert residual_vibration(zv(F), f).shape == (7,)
    # undamped ZV: V = |cos(pi f / 2 F)|
    np.testing.assert_allclose(residual_vibration(zv(F), f), np.abs(np.cos(np.pi * f / (2 * F))),
                               atol=1e-12)


@pytest.mark.parametrize("z", DAMPINGS)
@pytest.mark.parametrize("design", [zv, zvd, zvdd])
def test_zero_vibration_at_the_design_frequency(design, z):
    shaper = design(F, z)
    assert shaper.gain == pytest.approx(1.0, abs=1e-14)
    assert shaper.times[0] == 0.0
    assert residual_vibration(shaper, F, z) == pytest.approx(0.0, abs=1e-12)
    # and not elsewhere: a 20 % error leaves vibration
    assert residual_vibration(shaper, 1.2 * F, z) > 1e-3


@pytest.mark.parametrize("z", DAMPINGS)
def test_zv_closed_form(z):
    K = math.exp(-z * math.pi / math.sqrt(1 - z**2))
    shaper = zv(F, z)
    np.testing.assert_allclose(shaper.amplitudes, [1 / (1 + K), K / (1 + K)], rtol=1e-14)
    np.testing.assert_allclose(shaper.times, [0.0, damped_period(F, z) / 2], rtol=1e-14)


@pytest.mark.parametrize("z", DAMPINGS)
def test_zvd_lasts_one_damped_period_and_has_zero_derivative(z):
    shaper = zvd(F, z)
    assert shaper.final_time == pytest.approx(damped_period(F, z), rel=1e-14)
    # V = |z| has a corner at a simple zero, so compare one-sided differences: ZVD's vanish with
    # h (a double zero), ZV's do not
    h = 1e-4 * F
    for design, low, high in [(zvd, 0.0, 1e-3), (zv, 0.05, 10.0)]:
        for step in (h, -h):
            slope = (residual_vibration(design(F, z), F + step, z)
                     - residual_vibration(design(F, z), F, z)) / abs(step)
            assert low <= slope <= high, (design.__name__, step, slope)


@pytest.mark.parametrize("z", [0.0, 0.05, 0.1, 0.2, 0.3])
@pytest.mark.parametrize("vtol", [0.05, 0.1])
def test_ei_hump_of_vtol_between_two_zeros(z, vtol):
    shaper = ei(F, z, vtol=vtol)
    assert shaper.gain == pytest.approx(1.0, abs=1e-14)
    assert residual_vibration(shaper, F, z) == pytest.approx(vtol, abs=1e-9)
    f = np.linspace(0.5 * F, 1.5 * F, 20001)
    V = residual_vibration(shaper, f, z)
    minima = np.flatnonzero((V[1:-1] < V[:-2]) & (V[1:-1] < V[2:])) + 1
    assert len(minima) == 2
    assert f[minima[0]] < F < f[minima[1]]
    assert np.all(V[minima] < 1e-3)  # zeros, on a grid of spacing 5e-5 F
    # the hump at the design frequency is the largest V between the zeros
    between = V[minima[0]:minima[1] + 1]
    assert between.max() == pytest.approx(vtol, rel=1e-6)


def test_ei_undamped_closed_form():
    v = 0.05
    shaper = ei(F, 0.0, vtol=v)
    np.testing.assert_allclose(shaper.amplitudes, [(1 + v) / 4, (1 - v) / 2, (1 + v) / 4], atol=1e-12)
    np.testing.assert_allclose(shaper.times, [0, 0.5 / F, 1 / F], atol=1e-12)


@pytest.mark.parametrize("z", [0.0, 0.1, 0.2])
def test_two_hump_ei_zero_at_design_and_two_humps_of_vtol(z):
    vtol = 0.05
    shaper = two_hump_ei(F, z, vtol=vtol)
    assert residual_vibration(shaper, F, z) == pytest.approx(0.0, abs=1e-9)
    f = np.linspace(0.5 * F, 1.5 * F, 20001)
    V = residual_vibration(shaper, f, z)
    maxima = np.flatnonzero((V[1:-1] > V[:-2]) & (V[1:-1] > V[2:])) + 1
    humps = maxima[V[maxima] < 0.5]  # ignore the rise towards V = 1 outside the band
    assert len(humps) == 2
    np.testing.assert_allclose(V[humps], vtol, rtol=1e-6)
    # wider than EI at the same tolerance
    low = f[V <= vtol]
    assert low.max() - low.min() > 1.5 * 0.4 * F


def test_two_hump_ei_undamped_matches_singhose():
    v = 0.05
    X = (v**2 * (math.sqrt(1 - v**2) + 1)) ** (1 / 3)
    a1 = (3 * X**2 + 2 * X + 3 * v**2) / (16 * X)
    shaper = two_hump_ei(F, 0.0, vtol=v)
    np.testing.assert_allclose(shaper.amplitudes, [a1, 0.5 - a1, 0.5 - a1, a1], atol=1e-10)
    np.testing.assert_allclose(shaper.times, np.arange(4) * 0.5 / F, atol=1e-10)


@pytest.mark.parametrize("z, insensitivity", [(0.0, 0.3), (0.0, 0.5), (0.1, 0.5), (0.0, 0.8)])
def test_si_keeps_vtol_over_its_band(z, insensitivity):
    vtol = 0.05
    shaper = si(F, z, vtol=vtol, insensitivity=insensitivity)
    assert shaper.gain == pytest.approx(1.0, abs=1e-12)
    assert min(shaper.amplitudes) > 0
    band = np.linspace(F * (1 - insensitivity / 2), F * (1 + insensitivity / 2), 5001)
    assert residual_vibration(shaper, band, z).max() <= vtol
    assert shaper.extra["design"]["max_residual"] <= vtol
    # it uses its band: the tolerance is reached inside it
    assert residual_vibration(shaper, band, z).max() > 0.99 * vtol


def test_si_narrower_than_ei_is_shorter_than_ei():
    assert si(F, 0.0, insensitivity=0.3).final_time < 0.97 * ei(F, 0.0).final_time


@pytest.mark.parametrize("z1, z2", [(0.0, 0.0), (0.05, 0.2)])
def test_convolution_cancels_both_frequencies(z1, z2):
    f1, f2 = 2.0, 4.5
    shaper = convolve(zv(f1, z1), zv(f2, z2))
    assert len(shaper.times) == 4
    assert shaper.gain == pytest.approx(1.0, abs=1e-14)
    assert residual_vibration(shaper, f1, z1) == pytest.approx(0.0, abs=1e-12)
    assert residual_vibration(shaper, f2, z2) == pytest.approx(0.0, abs=1e-12)
    assert shaper == multi_mode("zv", [(f1, z1), (f2, z2)])


def test_convolution_merges_coinciding_times():
    # ZV * ZV at one frequency is ZVD: the two middle impulses coincide
    shaper = convolve(zv(F, 0.1), zv(F, 0.1))
    np.testing.assert_allclose(shaper.amplitudes, zvd(F, 0.1).amplitudes, atol=1e-14)
    np.testing.assert_allclose(shaper.times, zvd(F, 0.1).times, atol=1e-14)


def test_registry_and_classic():
    assert set(SHAPERS) == {"zv", "zvd", "zvdd", "ei", "2hump_ei", "si"}
    assert classic("zvd", F, 0.1) == zvd(F, 0.1)
    assert classic("ei", F, vtol=0.1) == ei(F, 0.0, 0.1)


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: classic("zz", F), "unknown shaper 'zz'; known shapers: zv, zvd, zvdd, ei, 2hump_ei, si"),
        (lambda: classic("zv", 0.0), "frequency must be a positive number"),
        (lambda: classic("zv", -1.0), "frequency must be a positive number"),
        (lambda: classic("zvd", F, 1.0), "damping must lie in [0, 1)"),
        (lambda: classic("zvd", F, -0.1), "damping must lie in [0, 1)"),
        (lambda: classic("zv", F, vtol=0.1), "shaper 'zv' has no option vtol"),
        (lambda: classic("ei", F, vtol=0.0), "the vibration tolerance must lie between 0 and 1"),
        (lambda: classic("si", F, insensitivity=2.5), "insensitivity must lie in (0, 2)"),
        (lambda: multi_mode("zv", []), "at least one"),
        (lambda: residual_vibration(zv(F), F, 1.0), "damping must lie in [0, 1)"),
    ],
)
def test_bad_input_says_what_is_wrong(call, message):
    with pytest.raises(BadInput) as error:
        call()
    assert message in str(error.value)


def run(*args):
    return CliRunner().invoke(Group(commands=[shaper_command]), ["shaper", *args])


@pytest.fixture
def terminal(monkeypatch):
    """stdout is a terminal, as for a person typing the command."""
    monkeypatch.setattr("cosim.cli.shaper.stdout_is_terminal", lambda: True)


def test_cli_prints_the_shaper(terminal):
    result = run("zvd", "--frequency", "2", "--damping", "0.1")
    assert result.exit_code == 0, result.output
    assert result.output == str(zvd(2.0, 0.1)) + "\n"


@pytest.mark.parametrize("args", [(), ("-o", "-")], ids=["not-a-terminal", "dash"])
def test_cli_writes_toml_to_stdout_and_the_summary_to_stderr(args, monkeypatch):
    """Without -o and stdout not a terminal, or with -o - (even in a terminal), stdout is the
    shaper file's TOML; the summary goes to stderr."""
    monkeypatch.setattr("cosim.cli.shaper.stdout_is_terminal", lambda: bool(args))
    result = run("zvd", "--frequency", "0.5", *args)
    assert result.exit_code == 0, result.output
    document = tomllib.loads(result.stdout)
    # ZVD at 0.5 Hz undamped: 1/4, 1/2, 1/4 at 0, T/2, T with the period T = 2 s
    np.testing.assert_allclose(document["shaper"]["amplitudes"], [0.25, 0.5, 0.25], rtol=1e-15)
    np.testing.assert_allclose(document["shaper"]["times"], [0.0, 1.0, 2.0], rtol=1e-15)
    assert document["provenance"]["classic"] == "zvd"
    assert result.stderr == str(zvd(0.5)) + "\n"


def test_cli_redirected_to_a_file_gives_a_shaper_file_cosim_reads(tmp_path):
    """``cosim shaper zvd --frequency 0.5 > zvd.toml`` in a real process: a shaper file."""
    path = tmp_path / "zvd.toml"
    with open(path, "w") as stream:
        done = subprocess.run([sys.executable, "-m", "cosim.cli", "shaper", "zvd", "--frequency",
                               "0.5", "--damping", "0.05"], stdout=stream, stderr=subprocess.PIPE,
                              text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "3 impulses" in done.stderr
    expected = zvd(0.5, 0.05)
    read = read_shaper(path)
    assert read.method == "zvd"
    np.testing.assert_allclose(read.amplitudes, expected.amplitudes, rtol=1e-15)
    np.testing.assert_allclose(read.times, expected.times, rtol=1e-15)


def test_cli_writes_a_multi_mode_file_with_provenance(tmp_path):
    path = tmp_path / "s.toml"
    result = run("zv", "--frequency", "2", "--frequency", "4.5", "--damping", "0.05", "-o", str(path))
    assert result.exit_code == 0, result.output
    document = tomllib.loads(path.read_text())
    expected = multi_mode("zv", [(2.0, 0.05), (4.5, 0.05)])
    np.testing.assert_allclose(document["shaper"]["amplitudes"], expected.amplitudes, rtol=1e-15)
    np.testing.assert_allclose(document["shaper"]["times"], expected.times, rtol=1e-15)
    assert document["provenance"] == {"classic": "zv", "frequencies": [2.0, 4.5], "dampings": [0.05, 0.05]}


@pytest.mark.parametrize(
    "args, message",
    [
        (["zz", "--frequency", "2"], "unknown shaper 'zz'; known shapers: zv, zvd"),
        (["zv", "--frequency", "2", "--frequency", "3", "--damping", "0", "--damping", "0",
          "--damping", "0"], "give one --damping or one per --frequency (2), not 3"),
        (["zv", "--frequency", "-2"], "--frequency -2: must lie between"),
        (["zv", "--frequency", "2", "-o", "s.txt"], "expected a file ending in .toml"),
        # a shaper whose conditions have no solution at that damping: one line, no solver text
        (["ei", "--frequency", "1", "--damping", "0.9"], "no ei shaper exists at damping 0.9"),
        (["2hump_ei", "--frequency", "1", "--damping", "0.6"],
         "no 2hump_ei shaper exists at damping 0.6"),
        (["ei", "--frequency", "1", "--tolerance", "1.5"],
         "the vibration tolerance must lie between 0 and 1"),
        (["zvd", "--frequency", "1", "--tolerance", "0.1"],
         "--tolerance applies to ei, 2hump_ei, si only"),
    ],
)
def test_cli_bad_input_exits_2_with_one_line(args, message):
    result = CliRunner().invoke(shaper_command, args, standalone_mode=False)
    assert isinstance(result.exception, BadInput)
    result = run(*args)
    assert result.exit_code == 2
    assert message in result.output
    assert result.output.count("\n") == 1
    assert "iteration" not in result.output  # scipy's words for its solver's trouble


def test_cli_tolerance_sets_the_vibration_limit_of_ei_and_si(terminal):
    """--tolerance is Singhose's V_tol: EI's residual vibration at the design frequency
    (Eq. of the EI conditions: V = vtol there), SI's bound over its band."""
    result = run("ei", "--frequency", "2", "--tolerance", "0.1")
    assert result.exit_code == 0, result.output
    assert result.output == str(ei(2.0, 0.0, 0.1)) + "\n"
    assert residual_vibration(ei(2.0, 0.0, 0.1), 2.0) == pytest.approx(0.1, abs=1e-9)
    si_shaper = si(2.0, 0.0, vtol=0.02)
    assert run("si", "--frequency", "2", "--tolerance", "0.02").output == str(si_shaper) + "\n"
    band = np.linspace(2.0 * 0.75, 2.0 * 1.25, 401)
    assert np.max(residual_vibration(si_shaper, band)) <= 0.02 + 1e-9
