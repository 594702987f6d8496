"""The plant layer: opening FMUs, names, parameters, shaped runs, reuse, bad archives."""

import shutil
import stat
import zipfile
from pathlib import Path

import numpy as np
import pytest
from closed_form import oscillator_matrices, shaped_response

from cosim.errors import BadInput, SimulationFailed
from cosim.fmi.instance import FmuFailed
from cosim.fmi.plant import Plant
from cosim.shapers.filter import Shaper

ROOT = Path(__file__).resolve().parents[1]
OSCILLATOR = ROOT / "fmus" / "ThreeMassOscillator.fmu"
CRANE = ROOT / "fmus" / "DoublePendulumCrane.fmu"
STATES = ["x1", "x2", "x3", "v1", "v2", "v3"]

# Table 1 of the paper, "Modal disp. scaled" column, rescaled to sum to one.
TABLE1_MODAL = Shaper(
    np.array([0.20, 0.12, 0.33, 0.12, 0.04, 0.19]) / 1.00,
    (0.0, 3.24, 5.87, 8.08, 9.91, 12.0),
    method="modal",
)


@pytest.fixture(scope="module")
def oscillator():
    with Plant(OSCILLATOR) as plant:
        yield plant


def test_describes_the_documented_variables(oscillator):
    assert oscillator.fmi_version == "2.0"
    assert set(oscillator.kinds) == {"CoSimulation", "ModelExchange"}
    assert oscillator.states == STATES
    assert {v.name for v in oscillator.parameters} >= {"m1", "m2", "m3", "k", "kp", "kd"}
    assert oscillator.input.name == "r"
    assert [v.name for v in oscillator.outputs] == ["y", "F", "E"]
    assert oscillator.variables["kp"].start == 5.0
    assert oscillator.default_experiment["stop_time"] == 12.0


def test_unknown_name_suggests_close_matches(oscillator):
    with pytest.raises(BadInput, match=r"no variable 'kpp'; did you mean 'kp'"):
        oscillator.set_parameters({"kpp": 1.0})
    with pytest.raises(BadInput, match="is a output variable"):
        oscillator.variable("F", causality="parameter")


def test_parameters_are_checked_before_any_run(oscillator):
    with pytest.raises(BadInput, match="cannot be set"):
        oscillator.set_parameters({"F": 1.0})
    with pytest.raises(BadInput, match="must be a number"):
        oscillator.set_parameters({"k": "soft"})
    with pytest.raises(BadInput, match="finite"):
        oscillator.set_parameters({"k": float("nan")})
    assert "k" not in oscillator.parameter_values


def test_calculated_parameter_cannot_be_set():
    with Plant(CRANE) as crane:
        with pytest.raises(BadInput, match="calculated parameter"):
            crane.set_parameters({"l1": 1.0})


@pytest.mark.parametrize("interface", ["CoSimulation", "ModelExchange"])
@pytest.mark.parametrize("k", [0.6, 1.0, 1.4])
def test_shaped_run_matches_closed_form(interface, k):
    """The final state of the Table 1 shaper's manoeuvre equals the exact solution of the linear
    closed loop of Eq. 8 + PD (Eq. 37's model) to 1e-6: the FMU integrates to a 1e-8 relative
    tolerance and the state is O(1)."""
    A, B = oscillator_matrices(k=k)
    exact = shaped_response(A, B, TABLE1_MODAL.amplitudes, TABLE1_MODAL.times, 12.0)
    with Plant(OSCILLATOR, interface=interface) as plant:
        plant.set_parameters({"k": k})
        result = plant.run(TABLE1_MODAL)
    assert result.time == 12.0
    assert result.reference == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose([result.states[n] for n in STATES], exact, atol=1e-6)
    # F of Eq. 38 from the exact state, with r at its final value
    F = 0.5 * np.hypot(exact[5], exact[2] - 1.0)
    assert result.outputs["F"] == pytest.approx(F, abs=1e-6)


def test_communication_points_only_at_switching_times(oscillator, monkeypatch):
    calls = []
    instance_class = type(oscillator._ready_instance())
    original = instance_class.do_step

    def counting(self, t, h):
        calls.append((t, h))
        return original(self, t, h)

    monkeypatch.setattr(instance_class, "do_step", counting)
    oscillator.run(TABLE1_MODAL)
    starts = [t for t, _ in calls]
    ends = [t + h for t, h in calls]
    np.testing.assert_allclose(starts, TABLE1_MODAL.times[:-1], atol=1e-12)
    np.testing.assert_allclose(ends, TABLE1_MODAL.times[1:], atol=1e-12)


def test_reused_instance_repeats_runs_exactly(oscillator):
    oscillator.set_parameters({"k": 0.8})
    first = oscillator.run(TABLE1_MODAL)
    instance = oscillator._instance
    oscillator.set_parameters({"k": 1.2})
    other = oscillator.run(TABLE1_MODAL)
    oscillator.set_parameters({"k": 0.8})
    again = oscillator.run(TABLE1_MODAL)
    assert oscillator._instance is instance
    assert again.states == first.states and again.outputs == first.outputs
    assert other.states != first.states


def test_failing_reset_falls_back_to_fresh_instances(monkeypatch):
    with Plant(OSCILLATOR) as plant:
        first = plant.run(TABLE1_MODAL)
        monkeypatch.setattr(type(plant._instance), "reset", lambda self: False)
        with pytest.warns(RuntimeWarning, match="Reset failed") as record:
            second = plant.run(TABLE1_MODAL)
            third = plant.run(TABLE1_MODAL)
        assert len(record) == 1
        assert second.states == first.states == third.states


def test_trajectory_records_reference_outputs_and_states(oscillator):
    result = oscillator.run(TABLE1_MODAL, trajectory=121)
    trajectory = result.trajectory
    assert trajectory.dtype.names == ("time", "r", "y", "F", "E", *STATES)
    np.testing.assert_allclose(trajectory["time"], np.linspace(0, 12, 121))
    np.testing.assert_allclose(trajectory["r"], TABLE1_MODAL.reference(trajectory["time"]))
    np.testing.assert_allclose(trajectory["y"], trajectory["x3"])
    assert trajectory["x3"][-1] == result.states["x3"]


def test_trajectory_is_none_unless_asked_for_and_takes_times(oscillator):
    """As Plant.run's docstring says: no recording by default; an array of times records those
    inside [0, stop_time] only, at the same values as the evenly spaced recording."""
    plain = oscillator.run(TABLE1_MODAL)
    assert plain.trajectory is None
    assert plain.residual is None
    evenly = oscillator.run(TABLE1_MODAL, trajectory=121).trajectory
    times = np.array([-1.0, 0.0, 3.0, 6.5, 12.0, 13.0])
    picked = oscillator.run(TABLE1_MODAL, trajectory=times).trajectory
    np.testing.assert_array_equal(picked["time"], [0.0, 3.0, 6.5, 12.0])
    for t in (0.0, 3.0, 6.5, 12.0):
        row = int(round(t * 10))
        np.testing.assert_allclose(picked["x3"][picked["time"] == t], evenly["x3"][row],
                                   rtol=1e-6, atol=1e-9)


def test_step_past_the_shaper_and_other_moves(oscillator):
    """A move from 2 to 3 is the move from 0 to 1 shifted by 2 (the plant is linear, Eq. 8)."""
    oscillator.set_parameters({"k": 1.0})
    base = oscillator.run(Shaper.step(), stop_time=5.0)
    shifted = oscillator.run(Shaper.step(), stop_time=5.0, initial=2.0, final=3.0)
    assert base.time == 5.0
    # the FMU starts at rest at its start values (0); the shift shows in the closed loop only
    # through r, so compare against the closed form with the same initial state
    A, B = oscillator_matrices()
    exact = shaped_response(A, B, [1.0], [0.0], 5.0, initial=2.0, final=3.0)
    np.testing.assert_allclose([shifted.states[n] for n in STATES], exact, atol=1e-6)
    assert base.states != shifted.states


def test_model_functions_give_derivatives_and_structure():
    with Plant(OSCILLATOR) as plant:
        plant.set_parameters({"k": 1.4})
        model = plant.model_functions("E")
        A, B = oscillator_matrices(k=1.4)
        rng = np.random.default_rng(1)
        x, r = rng.normal(size=6), 0.3
        np.testing.assert_allclose(model.derivatives(x, [r]), A @ x + B[:, 0] * r, rtol=1e-12)
        outputs = dict(zip(model.outputs, model.output_values(x, [r])))
        assert outputs["y"] == x[2]
        assert model.positions == ["x1", "x2", "x3"]
        assert model.rates == ["v1", "v2", "v3"]
        assert model.energy_output == "E"
        model.close()


def test_missing_binary_is_built_from_shipped_sources(tmp_path):
    stripped = tmp_path / "NoBinary.fmu"
    with zipfile.ZipFile(OSCILLATOR) as source, zipfile.ZipFile(stripped, "w") as target:
        for entry in source.infolist():
            if not entry.filename.startswith("binaries/"):
                target.writestr(entry, source.read(entry))
    with Plant(stripped) as plant:
        plant.set_parameters({"k": 1.0})
        built = plant.run(TABLE1_MODAL)
    with Plant(OSCILLATOR) as plant:
        plant.set_parameters({"k": 1.0})
        bundled = plant.run(TABLE1_MODAL)
    np.testing.assert_allclose(list(built.states.values()), list(bundled.states.values()),
                               atol=1e-12)


def _copy_without(tmp_path, name, skip):
    path = tmp_path / name
    with zipfile.ZipFile(OSCILLATOR) as source, zipfile.ZipFile(path, "w") as target:
        for entry in source.infolist():
            if not skip(entry.filename):
                target.writestr(entry, source.read(entry))
    return path


def test_no_binary_and_no_sources_is_bad_input(tmp_path):
    path = _copy_without(tmp_path, "Bare.fmu", lambda n: n.startswith(("binaries/", "sources/")))
    with pytest.raises(BadInput, match="no binary for this platform .* ships no sources"):
        Plant(path)


def test_archive_without_model_description(tmp_path):
    path = _copy_without(tmp_path, "NoXml.fmu", lambda n: n == "modelDescription.xml")
    with pytest.raises(BadInput, match="no modelDescription.xml"):
        Plant(path)


def test_not_a_zip_and_missing_file(tmp_path):
    text = tmp_path / "text.fmu"
    text.write_text("not an archive")
    with pytest.raises(BadInput, match="not a ZIP archive"):
        Plant(text)
    with pytest.raises(BadInput, match="no such file"):
        Plant(tmp_path / "absent.fmu")
    with pytest.raises(BadInput, match="not a file"):
        Plant(tmp_path)


def test_malformed_model_description(tmp_path):
    path = tmp_path / "Broken.fmu"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("modelDescription.xml", "<fmiModelDescription fmiVersion='2.0'")
    with pytest.raises(BadInput, match="cannot read modelDescription.xml"):
        Plant(path)


@pytest.mark.parametrize("entry", ["../evil.txt", "/etc/evil.txt", "sources/../../evil.txt"])
def test_entries_escaping_the_folder_are_refused(tmp_path, entry):
    path = tmp_path / "Evil.fmu"
    shutil.copy(OSCILLATOR, path)
    with zipfile.ZipFile(path, "a") as archive:
        archive.writestr(entry, "x")
    with pytest.raises(BadInput, match="outside the extraction folder"):
        Plant(path)
    assert not (tmp_path.parent / "evil.txt").exists()


def test_link_entries_are_refused(tmp_path):
    path = tmp_path / "Link.fmu"
    shutil.copy(OSCILLATOR, path)
    with zipfile.ZipFile(path, "a") as archive:
        info = zipfile.ZipInfo("resources/link")
        info.external_attr = (stat.S_IFLNK | 0o777) << 16
        archive.writestr(info, "/etc/passwd")
    with pytest.raises(BadInput, match="is a link"):
        Plant(path)


def test_the_extraction_folder_is_the_machines_shared_copy():
    """Unpacked once per machine per FMU hash (cosim.fmi.archive): it outlives the plant."""
    with Plant(OSCILLATOR) as plant:
        folder = plant._directory
        assert (folder / "modelDescription.xml").is_file()
    assert folder.parent.name.startswith("cosim-fmus-") and folder.is_dir()


def test_parameters_the_fmu_refuses_are_bad_input():
    """A mass of zero is refused by the FMU at initialization; its own log line says why."""
    with Plant(OSCILLATOR) as plant:
        plant.set_parameters({"m3": 0.0})
        with pytest.raises(BadInput, match=r"refused to initialize .* m3 = 0; the FMU said: \[Error\].*m3"):
            plant.run(TABLE1_MODAL)
        with pytest.raises(BadInput, match=r"refused to initialize"):
            plant.model_functions()


def test_fmu_error_mid_run_is_a_simulation_failure(monkeypatch):
    """An error status from doStep after a valid start is a SimulationFailed (exit status 1)."""
    with Plant(OSCILLATOR) as plant:
        plant.run(TABLE1_MODAL)
        instance_class = type(plant._instance)

        def failing(self, t, h):
            if t > 5:
                raise FmuFailed("fmi2DoStep failed with status 3 (error)")
            return original(self, t, h)

        original = instance_class.do_step
        monkeypatch.setattr(instance_class, "do_step", failing)
        with pytest.raises(SimulationFailed, match=r"failed \(fmi2DoStep failed"):
            plant.run(TABLE1_MODAL)
        monkeypatch.setattr(instance_class, "do_step", original)
        assert plant.run(TABLE1_MODAL).time == 12.0


def test_log_lines_reach_the_plant_whose_fmu_wrote_them():
    """fmpy's logger proxy is process-wide; each plant must still get its own FMU's lines, and
    closing one plant must not break another's logging."""
    first, second = Plant(OSCILLATOR), Plant(OSCILLATOR)
    try:
        first.set_parameters({"m3": 0.0})
        second.set_parameters({"m2": 0.0})
        with pytest.raises(BadInput, match=r"mass m3 = 0") as caught:
            first.run(TABLE1_MODAL)
        assert "m2" not in str(caught.value)
        with pytest.raises(BadInput, match=r"mass m2 = 0") as caught:
            second.run(TABLE1_MODAL)
        assert "m3" not in str(caught.value)
        second.close()
        with pytest.raises(BadInput, match=r"mass m3 = 0"):
            first.run(TABLE1_MODAL)
    finally:
        first.close()
        second.close()


@pytest.mark.parametrize("fmu", [OSCILLATOR, CRANE])
def test_family_runs_equal_separate_runs_bit_for_bit(fmu):
    """Variants restarted from the base run's saved FMU state end exactly where separate runs
    end: the restored state is the one a fresh run has at the restart point."""
    base = TABLE1_MODAL
    a, t = np.array(base.amplitudes), np.array(base.times)
    variants = []
    for i in range(6):  # each amplitude nudged, as a forward difference does
        nudged = a.copy()
        nudged[i] += 1e-5
        variants.append(Shaper(nudged, t))
    for i in range(1, 5):  # each interior time nudged, up and down
        for h in (1e-5, -1e-5):
            moved = t.copy()
            moved[i] += h
            variants.append(Shaper(a, moved))
    variants.append(Shaper(a, t))  # the base itself
    variants.append(Shaper([0.5, 0.5], [0.0, 6.0]))  # nothing in common past t = 0
    with Plant(fmu) as plant:
        family = plant.run_family(base, variants, stop_time=12.0)
        separate = [plant.run(s, stop_time=12.0) for s in [base, *variants]]
    assert len(family) == len(separate) == len(variants) + 1
    for together, alone in zip(family, separate):
        assert together.states == alone.states
        assert together.outputs == alone.outputs
    assert family[1].states != family[0].states


def test_family_runs_fall_back_to_separate_runs_through_model_exchange():
    with Plant(OSCILLATOR, interface="ModelExchange") as plant:
        variant = Shaper([0.5, 0.5], [0.0, 5.0])
        family = plant.run_family(TABLE1_MODAL, [variant], stop_time=12.0)
        alone = plant.run(variant, stop_time=12.0)
    assert family[1].states == alone.states
