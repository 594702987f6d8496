"""A session opens its plant as the workers do (cosim.control.loop.open_plant), checking the spec
against the bare plant first: a controller that does not fit is refused with the spec's file,
key and line, word for word what cosim.spec.check.check_against says, and nothing is started."""

from __future__ import annotations

import multiprocessing

import pytest
from test_controller import BAD_NAMES, GOOD, write

from cosim.errors import BadInput
from cosim.fmi.plant import Plant
from cosim.spec.check import check_against, modes_route
from cosim.spec.reader import load_spec
from cosim.study.session import Session


@pytest.mark.parametrize("old, new, key, message", BAD_NAMES)
def test_a_controller_that_does_not_fit_is_refused_naming_the_spec_line(tmp_path, old, new, key,
                                                                        message):
    spec = load_spec(write(tmp_path, GOOD.replace(old, new)))
    with Plant(spec.fmu) as plant, pytest.raises(BadInput) as checked:
        check_against(spec, plant, ("direct",))
    before = set(multiprocessing.active_children())
    with pytest.raises(BadInput) as refused:
        Session(spec, workers=1, need_modes=False)
    assert str(refused.value) == str(checked.value)
    assert f"controller.{key} (line " in str(refused.value) and message in str(refused.value)
    assert set(multiprocessing.active_children()) == before  # no worker was started


def test_a_fitting_controller_closes_the_loop_around_the_checked_plant(tmp_path):
    spec = load_spec(write(tmp_path))
    with Session(spec, workers=1, need_modes=False) as session, Plant(spec.fmu) as bare:
        assert session.plant.closed_loop
        assert session.plant.plant.name == bare.name == "ThreeMassOscillatorPlant.fmu"
        assert session.plant.kinds == bare.kinds
        assert session.route == modes_route(spec, bare) == "linearized"
