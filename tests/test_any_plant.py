"""Plants as they come: every spec name used on every path, `[plant] energy` optional, expressions
for `performance` and `output`, and the command line's --reference, --energy and --set on an
input."""

import json

import numpy as np
import pytest
from conftest import OSCILLATOR, ROOT, SPECS, cosim
from conftest import one_line_error as one_line
from small_spec import small_spec

from cosim.fmi.plant import Plant
from cosim.modes.model import sample_model
from cosim.shapers.filter import read_shaper
from cosim.spec.check import check_against, modes_route
from cosim.spec.reader import load_spec

STEP = SPECS / "paper" / "table1-modal.toml"


def spec_file(tmp_path, name="spec.toml", methods=("modal", "direct"), **plant):
    text = small_spec(OSCILLATOR, methods=methods)
    for key, value in plant.items():
        old = {"output": 'output = "y"', "performance": 'performance = "F"',
               "energy": 'energy = "E"'}[key]
        text = text.replace(old, "" if value is None else f'{key} = "{value}"')
    path = tmp_path / name
    path.write_text(text)
    return path


def evaluate(spec):
    result = cosim("evaluate", spec, STEP, "--costs", "--json")
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)["shapers"][0]["samples"]


def test_without_an_energy_output_the_mass_methods_are_refused_in_one_line(tmp_path):
    spec = spec_file(tmp_path, methods=("energy", "modal"), energy=None)
    out = tmp_path / "out"
    line = one_line(cosim("design", spec, "--out", out), 2, "design.methods", "energy method",
                    "needs M", "energy output", "modal or direct")
    assert "observability" not in line
    assert not out.exists()
    spec = spec_file(tmp_path, methods=("observability",), energy=None)
    one_line(cosim("design", spec, "--out", out), 2, "observability method needs M")
    assert not out.exists()
    # nothing else is refused for it: evaluating shapers needs no M
    result = cosim("evaluate", spec, STEP, "--json")
    assert result.returncode == 0, result.stderr
    assert len(json.loads(result.stdout)["shapers"][0]["samples"]) == 4


def test_a_misspelled_energy_name_is_named_with_the_closest_output(tmp_path):
    spec = spec_file(tmp_path, energy="EE")
    one_line(cosim("evaluate", spec, STEP), 2, "plant.energy", "no output 'EE'",
             "did you mean 'E'")


def test_no_energy_and_expressions_through_evaluate(tmp_path):
    """One spec without energy whose performance and output are written out over the states
    and r: F of Eq. 38 and y = x3. evaluate gives the FMU's own F, and the modal cost from the
    output's residual amplitudes (Eq. 28 without M) of the FMU's own y, at every sample."""
    spec_path = spec_file(tmp_path, energy=None, performance="0.5*sqrt(v3**2 + (x3 - r)**2)",
                          output="x3 + 0*x1")
    rows = evaluate(spec_path)
    assert all(set(row["costs"]) == {"modal", "direct"} for row in rows)
    spec = load_spec(spec_path)
    shaper = read_shaper(STEP)
    with Plant(OSCILLATOR) as plant:
        for row in rows:
            parameters = {**spec.parameters, **row["parameters"]}
            model = sample_model(plant, parameters, "y", spec.final)
            assert model.modes is None and model.route == "linearized"
            plant.set_parameters(parameters)
            end = plant.run(shaper, stop_time=spec.final_time, final=spec.final)
            x = np.array([end.states[n] for n in model.states])
            assert row["performance"] == pytest.approx(end.outputs["F"], rel=1e-9, abs=1e-15)
            assert row["costs"]["direct"] == row["residual"]  # direct: the residual after T
            modal = float(model.output_modes.residual_cost(x - model.equilibrium))
            assert row["costs"]["modal"] == pytest.approx(modal, rel=1e-6)


def test_linearize_at_another_reference():
    result = cosim("linearize", OSCILLATOR, "--reference", "0.75", "--json")
    assert result.returncode == 0, result.stderr
    document = json.loads(result.stdout)
    assert "M" not in document  # no --energy, no M and K
    text = cosim("linearize", OSCILLATOR, "--reference", "0.75").stdout
    equilibrium = dict(item.split("=") for item in
                       text.split("equilibrium: ")[1].splitlines()[0].split(", "))
    # all three masses come to rest at the reference, at rest (Eq. 8 with u = kp (r - x1))
    np.testing.assert_allclose([float(equilibrium[n]) for n in ("x1", "x2", "x3")], 0.75,
                               rtol=1e-8)
    np.testing.assert_allclose([float(equilibrium[n]) for n in ("v1", "v2", "v3")], 0.0,
                               atol=1e-10)


def test_modes_without_energy_show_frequencies_and_damping_from_a():
    result = cosim("modes", OSCILLATOR, "--output", "y", "--set", "k=1", "--reference", "1")
    assert result.returncode == 0, result.stderr
    rows = [line.split() for line in result.stdout.splitlines() if line.strip()[:1].isdigit()]
    with_energy = cosim("modes", OSCILLATOR, "--output", "y", "--set", "k=1", "--energy", "E")
    mk_rows = [line.split() for line in with_energy.stdout.splitlines()
               if line.strip()[:1].isdigit() and len(line.split()) >= 7]
    assert len(rows) == len(mk_rows) == 3
    # the PD's damping is light: |lambda| of A is the undamped frequency to within ~1%
    for row, mk in zip(rows, mk_rows):
        assert float(row[1]) == pytest.approx(float(mk[1]), rel=0.02)


@pytest.mark.parametrize("args, words", [
    (("linearize", OSCILLATOR, "--set", "r=1"), ("--set r", "is an input", "--reference")),
    (("modes", OSCILLATOR, "--output", "y", "--set", "r=1"), ("is an input", "--reference")),
    (("simulate", OSCILLATOR, "--set", "r=0.5"), ("--set r", "is an input", "--final")),
    (("linearize", OSCILLATOR, "--reference", "far"), ("--reference", "not a number")),
    (("linearize", OSCILLATOR, "--energy", "EE"), ("--energy EE", "no output 'EE'",
                                                   "did you mean 'E'")),
    (("modes", OSCILLATOR, "--output", "sqrt(x3"), ("not a valid expression",)),
    (("modes", OSCILLATOR, "--output", "x3 - xx"), ("no variable 'xx'",)),
    (("modes", OSCILLATOR, "--output", "E", "--energy", "E"), ("first order",)),
])
def test_bad_command_lines(args, words):
    one_line(cosim(*args), 2, *words)


def test_the_readmes_spec_for_a_plant_under_other_names_checks_out(foreign_fmus, tmp_path):
    """The worked spec of "Bringing your own plant" is valid for the pythonfmu Co-Simulation-only
    test FMU it describes (other names, no energy output): modal runs on identified modes."""
    page = (ROOT / "docs" / "own-plant.md").read_text()
    block = page.split("## A spec for a foreign FMU", 1)[1].split("```toml", 1)[1].split("```")[0]
    block = block.replace('"cart_chain.fmu"', f'"{foreign_fmus["CartChain"].as_posix()}"')
    path = tmp_path / "spec.toml"
    path.write_text(block)
    spec = load_spec(path)
    with Plant(spec.fmu) as plant:
        check_against(spec, plant)
        assert plant.kinds == ["CoSimulation"] and modes_route(spec, plant) == "identified"


def test_the_design_summary_names_an_expression_once(tmp_path):
    """A performance written as an expression heads its columns with a short name, the
    expression said once under the table; a short variable heads them itself."""
    from cosim.cli.design import PERFORMANCE_COLUMN, summary_header

    expression = "0.5*sqrt(v3**2 + (x3 - r)**2)"
    spec = load_spec(spec_file(tmp_path, performance=expression))
    header, notes = summary_header(spec, closed_loop=False)
    assert expression not in header
    assert f"max {PERFORMANCE_COLUMN}" in header and f"mean {PERFORMANCE_COLUMN}" in header
    assert notes == [f"  {PERFORMANCE_COLUMN}: the performance index {expression} at T"]
    columns = header.split("   (")[0]
    assert len(columns) == 2 + 24 + 1 + 12 + 1 + 13 + 1 + 12 + 1 + 12  # the rows' widths
    plain = load_spec(spec_file(tmp_path, name="plain.toml"))
    header, notes = summary_header(plain, closed_loop=False)
    assert "max F" in header and "mean F" in header and notes == []
