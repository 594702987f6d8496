"""The spec's [controller] table (cosim.control.controller, cosim.spec.reader): what it reads, every bad input
refused with one line naming the key and its line, and the control law itself."""

from __future__ import annotations

import re

import numpy as np
import pytest
from conftest import ROOT, cosim

from cosim.control.controller import FILTER_N, Controller
from cosim.errors import BadInput
from cosim.fmi.plant import Plant
from cosim.spec.check import check_against
from cosim.spec.reader import load_spec

FMU = ROOT / "fmus" / "ThreeMassOscillatorPlant.fmu"

SPEC = """[plant]
fmu = "{fmu}"
{input}output = "y"
performance = "0.5*sqrt(v3**2 + (x3 - r)**2)"
energy = "E"

[controller]
{controller}

[uncertainty.parameters.{uncertain}]
range = [{low}, {high}]

[manoeuvre]
final_time = 12.0

[filter]
impulses = 4
"""
GOOD = """kind = "pd"
actuator = "force"
position = "drive_pos"
velocity = "drive_vel"
kp = 5.0
kd = 0.1"""


def write(tmp_path, controller=GOOD, uncertain="k", low=0.6, high=1.4, input_line=""):
    path = tmp_path / "spec.toml"
    path.write_text(SPEC.format(fmu=FMU.as_posix(), controller=controller, uncertain=uncertain,
                                low=low, high=high, input=input_line))
    return path


def line_of(path, text):
    return next(n for n, line in enumerate(path.read_text().splitlines(), 1) if text in line)


def test_the_bundled_plant_specs_read_their_controllers():
    spec = load_spec(ROOT / "specs" / "oscillator-plant.toml")
    assert spec.input is None
    assert spec.controller == Controller("pd", "force", "drive_pos", "drive_vel", 5.0, 0.1)
    crane = load_spec(ROOT / "specs" / "crane-plant.toml")
    assert (crane.controller.kp, crane.controller.kd) == (10.0, 1.0)  # the paper's Sect. 6.2


def test_an_uncertain_gain_is_left_to_the_samples(tmp_path):
    path = write(tmp_path, GOOD.replace("kp = 5.0\n", ""), uncertain="kp", low=4.0, high=6.0)
    controller = load_spec(path).controller
    assert controller.kp is None
    assert controller.with_gains({"kp": 4.5, "k": 1.0}).kp == 4.5
    with pytest.raises(BadInput, match="kp = None must be a positive number"):
        controller.check_gains()


BAD_SPEC = [
    ('kind = "pd"', 'kind = "p"', "kind", r"kind must be one of 'pd', 'pid', not 'p'"),
    ("kp = 5.0", "kp = -5.0", "kp", "must be positive, not -5.0"),
    ("kd = 0.1", "kd = 0", "kd", "must be positive, not 0"),
    ("kd = 0.1", 'kd = "fast"', "kd", "must be a finite number"),
    ("kd = 0.1", "kd = 0.1\nki = 1.0", "ki", 'a pd controller has no ki (use kind = "pid")'),
    ('kind = "pd"', 'kind = "pid"', None, "missing required key 'ki'"),
    ("kd = 0.1", "kd = 0.1\nstep = 13.0", "step", "13 s is longer than the manoeuvre"),
    ("kd = 0.1", "kd = 0.1\nlimit = -2", "limit", "must be positive"),
    ("kd = 0.1", "kd = 0.1\ngain = 2", "gain", "unknown key (known: kind, actuator"),
    ('actuator = "force"\n', "", None, "missing required key 'actuator'"),
    ('position = "drive_pos"', "position = 3", "position", "must be the name of a plant variable"),
]


@pytest.mark.parametrize("old, new, key, message", BAD_SPEC)
def test_a_bad_controller_table_names_its_key_and_line(tmp_path, old, new, key, message):
    path = write(tmp_path, GOOD.replace(old, new))
    with pytest.raises(BadInput) as caught:
        load_spec(path)
    text = str(caught.value)
    assert re.escape(message) and message in text
    if key is None:
        assert "[controller] (line " in text
    else:
        assert f"controller.{key} (line {line_of(path, key + ' =')})" in text


def test_a_gain_given_twice_or_uncertain_below_zero_is_refused(tmp_path):
    with pytest.raises(BadInput, match=r"controller.kp \(line \d+\): kp is also an uncertain"):
        load_spec(write(tmp_path, uncertain="kp", low=4.0, high=6.0))
    with pytest.raises(BadInput, match=r"uncertainty.parameters.kp.range \(line \d+\): the "
                       r"controller gain kp must stay positive, not \[-1, 6\]"):
        load_spec(write(tmp_path, GOOD.replace("kp = 5.0\n", ""), uncertain="kp", low=-1, high=6))


def test_plant_input_and_controller_together_are_refused(tmp_path):
    path = write(tmp_path, input_line='input = "force"\n')
    with pytest.raises(BadInput, match=r"plant.input \(line 3\): with a \[controller\] the shaper "
                       "drives the controller's reference r; drop 'input'"):
        load_spec(path)


BAD_NAMES = [
    ('actuator = "force"', 'actuator = "drive_pos"', "actuator",
     "'drive_pos' in ThreeMassOscillatorPlant.fmu is an output variable, not an input (real "
     "inputs: force)"),
    ('actuator = "force"', 'actuator = "forse"', "actuator", "did you mean 'force'?"),
    ('position = "drive_pos"', 'position = "force"', "position",
     "'force' in ThreeMassOscillatorPlant.fmu is an input variable; the controller measures an "
     "output or a state (y, drive_pos, drive_vel, E, x1"),
    ('velocity = "drive_vel"', 'velocity = "m1"', "velocity",
     "'m1' in ThreeMassOscillatorPlant.fmu is a parameter variable"),
    ('velocity = "drive_vel"', 'velocity = "drive_velocity"', "velocity", "has no variable"),
]


@pytest.mark.parametrize("old, new, key, message", BAD_NAMES)
def test_controller_names_are_checked_against_the_fmu(tmp_path, old, new, key, message):
    path = write(tmp_path, GOOD.replace(old, new))
    spec = load_spec(path)
    with Plant(spec.fmu) as plant, pytest.raises(BadInput) as caught:
        check_against(spec, plant)
    assert f"controller.{key} (line {line_of(path, key + ' =')})" in str(caught.value)
    assert message in str(caught.value)


def test_the_command_line_refuses_a_bad_controller_with_exit_2_and_one_line(tmp_path):
    path = write(tmp_path, GOOD.replace('actuator = "force"', 'actuator = "y"'))
    done = cosim("design", path, "--out", tmp_path / "out")
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "controller.actuator (line" in lines[0] and "Traceback" not in done.stderr
    assert not (tmp_path / "out").exists()


def test_the_control_law_saturates_and_filters():
    c = Controller("pid", "force", "p", None, kp=4.0, kd=0.2, ki=0.5, limit=1.0)
    assert c.force(1.0, 0.9, 0.1, 0.2) == pytest.approx(4.0 * 0.1 - 0.2 * 0.1 + 0.5 * 0.2)
    assert c.force(1.0, 0.0, 0.0) == 1.0 and c.force(-1.0, 0.0, 0.0) == -1.0
    np.testing.assert_allclose(c.force(np.array([0.0, 0.1]), 0.0, 0.0), [0.0, 0.4])
    assert c.filter_time == pytest.approx(0.2 / (FILTER_N * 4.0))
    assert c.states == ["controller.integral", "controller.position_filtered",
                        "controller.velocity_filtered"]
    # at rest on the position the filter stays there; the integral grows with the error
    np.testing.assert_allclose(c.state_derivatives(1.0, 0.5, np.array([0.0, 0.5, 0.0])),
                               [0.5, 0.0, 0.0])
    assert c.virtual_spring(1.0, 0.5) == pytest.approx(0.5 * 4.0 * 0.25)  # Eq. 33's PD term
