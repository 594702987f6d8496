"""Shaper files and the staircase reference of Eq. 16."""

import math

import numpy as np
import pytest

from cosim.errors import BadInput
from cosim.shapers.filter import Shaper, read_shaper, write_shaper

# Table 1 of the paper, "Modal disp. scaled" column (oscillator, T = 12 s).
TABLE1_MODAL = ((0.20, 0.12, 0.33, 0.12, 0.04, 0.19), (0.0, 3.24, 5.87, 8.08, 9.91, 12.0))


def test_reference_is_the_running_sum_of_amplitudes():
    shaper = Shaper(*TABLE1_MODAL, method="modal")
    t = np.array([0.0, 1.0, 3.24, 3.25, 6.0, 11.99, 12.0, 20.0])
    expected = np.array([0.20, 0.20, 0.32, 0.32, 0.65, 0.81, 1.00, 1.00])
    np.testing.assert_allclose(shaper.reference(t), expected, atol=1e-12)
    # from 2 to -1: the same staircase, scaled by the move and shifted by the start
    np.testing.assert_allclose(shaper.reference(t, 2.0, -1.0), 2.0 - 3.0 * expected, atol=1e-12)
    assert shaper.final_time == 12.0
    assert shaper.gain == pytest.approx(1.0, abs=1e-12)


def test_round_trip_keeps_values_and_extra_tables(tmp_path):
    shaper = Shaper(*TABLE1_MODAL, method="modal")
    path = tmp_path / "s.toml"
    write_shaper(shaper, path, costs={"worst": 0.05})
    back = read_shaper(path)
    assert back == shaper
    assert back.method == "modal"
    assert back.extra == {"costs": {"worst": 0.05}}
    assert not list(tmp_path.glob("*.tmp"))


@pytest.mark.parametrize(
    "body, message",
    [
        ("[shaper]\namplitudes = [0.5, 0.5]\ntimes = [0.0]\n", "has 2 values but 'times' has 1"),
        ("[shaper]\namplitudes = [0.5, 0.5]\ntimes = [1.0, 0.5]\n", "strictly ascending"),
        ("[shaper]\namplitudes = [0.5, 0.5]\ntimes = [0.0, 0.0]\n", "strictly ascending"),
        ("[shaper]\namplitudes = [1.0]\ntimes = [-1.0]\n", "must not be negative"),
        ("[shaper]\namplitudes = []\ntimes = []\n", "no impulses"),
        ("[shaper]\namplitudes = ['a']\ntimes = [0.0]\n", "list of numbers"),
        ("[shaper]\namplitudes = [1.0]\ntimes = 0.0\n", "list of numbers"),
        ("[shaper]\namplitudes = [1.0]\ntimes = [0.0]\nmethod = 3\n", "method must be a string"),
        ("[other]\nx = 1\n", "no [shaper] table"),
        ("[shaper\namplitudes = [1.0]\n", "not valid TOML"),
        ("[shaper]\namplitudes = [nan]\ntimes = [0.0]\n", "finite"),
    ],
)
def test_bad_shaper_files_name_the_problem(tmp_path, body, message):
    path = tmp_path / "bad.toml"
    path.write_text(body)
    with pytest.raises(BadInput, match=message.replace("[", r"\[")):
        read_shaper(path)


def test_missing_shaper_file(tmp_path):
    with pytest.raises(BadInput, match="not found"):
        read_shaper(tmp_path / "nope.toml")


def test_written_files_get_the_usual_permissions(tmp_path):
    import os

    mask = os.umask(0o022)
    try:
        write_shaper(Shaper.step(), tmp_path / "s.toml")
    finally:
        os.umask(mask)
    assert (tmp_path / "s.toml").stat().st_mode & 0o777 == 0o644


def test_level_is_reference_at_one_time_bit_for_bit():
    shaper = Shaper(*TABLE1_MODAL)
    for t in [0.0, 1.0, 3.24, 3.2400001, 5.87, 11.999, 12.0, 13.0]:
        for initial, final in [(0.0, 1.0), (2.0, -1.0), (0.3, 0.7)]:
            assert shaper.level(t, initial, final) == float(shaper.reference(t, initial, final))


def test_negligible_impulses_are_dropped_and_the_gain_kept():
    """Below 1e-9 of the move an impulse moves nothing: dropped, its amplitude added to the
    largest so that G(0) = sum A_i stays; a negligible first impulse makes the move start at
    the next one's time."""
    shaper = Shaper((0.3, 4e-10, 0.5, 0.2 - 4e-10), (0.0, 1.0, 2.0, 3.0), "direct")
    clean = shaper.without_negligible()
    assert clean.times == (0.0, 2.0, 3.0) and clean.method == "direct"
    assert math.fsum(clean.amplitudes) == math.fsum(shaper.amplitudes)
    assert clean.amplitudes[1] == pytest.approx(0.5, abs=1e-9)
    late = Shaper((1e-12, 0.4, 0.6 - 1e-12), (0.0, 1.5, 3.0)).without_negligible()
    assert late.times == (1.5, 3.0) and late.gain == pytest.approx(1.0, abs=1e-15)
    assert Shaper((0.5, 0.5), (0.0, 1.0)).without_negligible() == Shaper((0.5, 0.5), (0.0, 1.0))
