"""Design specs: what they say, and every way they can be wrong (file, key and line named)."""

import re

import pytest
from conftest import ROOT, SPECS, cosim, spec_text

from cosim.errors import BadInput
from cosim.fmi.plant import Plant
from cosim.robust.sampling import design_samples, make_samples, validation_samples
from cosim.spec.check import check_against
from cosim.spec.reader import load_spec


def write(tmp_path, text, name="spec.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_bundled_specs_are_the_papers_problems():
    oscillator = load_spec(SPECS / "oscillator.toml")
    assert oscillator.fmu == (ROOT / "fmus" / "ThreeMassOscillator.fmu").resolve()
    assert [(p.name, p.low, p.high) for p in oscillator.uncertain] == [("k", 0.6, 1.4)]
    assert (oscillator.final_time, oscillator.impulses) == (12.0, 6)  # Sect. 6.1, Eq. 16
    assert oscillator.methods == ("energy", "modal", "observability", "direct")
    crane = load_spec(SPECS / "crane.toml")
    assert [(p.name, p.low, p.high) for p in crane.uncertain] == [("ratio", 2.0, 8.0)]
    assert crane.parameters["l2"] == 0.3 and crane.final_time == 6.0  # Sect. 6.2, Table 2
    assert len(crane.baselines) == 3 and all(p.is_file() for p in crane.baselines)
    for spec in (oscillator, crane):
        with Plant(spec.fmu) as plant:
            check_against(spec, plant)


def test_samples_and_the_four_times_finer_validation_grid():
    spec = load_spec(SPECS / "oscillator.toml")
    design = design_samples(spec)
    validation = validation_samples(spec)
    assert [round(v, 12) for v in design.values[:, 0]] == [0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.4]
    assert len(validation) == 33 and validation.values[-1, 0] == 1.4
    assert abs((validation.values[1, 0] - validation.values[0, 0]) - 0.025) < 1e-12
    assert (design.weights == 1).all()


def test_quasi_random_samples_are_seeded_and_inside_the_box():
    from cosim.spec.model import UncertainParameter

    box = (UncertainParameter("a", 1.0, 2.0, 1.5), UncertainParameter("b", -1.0, 0.0, -0.5))
    for sampling in ("lhs", "sobol"):
        first = make_samples(box, sampling, 16, seed=3)
        again = make_samples(box, sampling, 16, seed=3)
        assert (first.values == again.values).all()
        assert (first.values[:, 0] >= 1).all() and (first.values[:, 0] <= 2).all()
        assert (first.values[:, 1] >= -1).all() and (first.values[:, 1] <= 0).all()
    grid = make_samples(box, "grid", 3)
    assert len(grid) == 9


def test_normal_distribution_weights_the_samples_by_density():
    """Eq. 18's remark: a sample's cost weighted by its probability density (largest 1)."""
    from cosim.spec.model import UncertainParameter

    box = (UncertainParameter("k", 0.6, 1.4, 1.0, "normal", 1.0, 0.2),)
    samples = make_samples(box, "grid", 5)
    # density ratio exp(-(dk/sigma)^2/2) at dk = 0.2, 0.4
    expected = [0.1353352832, 0.6065306597, 1.0, 0.6065306597, 0.1353352832]
    assert samples.weights == pytest.approx(expected, rel=1e-9)


BAD = [
    ("[plant\n", "not valid TOML"),
    ("SWAP:samples = 9:sampels = 9", r"uncertainty.sampels \(line \d+\): unknown key; did you mean 'samples'"),
    ("SWAP:[execution]:[executoin]", r"\[executoin\] \(line \d+\): unknown table; did you mean \[execution\]"),
    ("SWAP:ThreeMassOscillator.fmu:Missing.fmu", r"plant.fmu \(line 6\): FMU file .*Missing.fmu not found"),
    ("SWAP:final_time = 12.0:final_time = 0.0", r"manoeuvre.final_time \(line \d+\): must be positive"),
    ("SWAP:final_time = 12.0:final_time = -3", r"manoeuvre.final_time \(line \d+\): must be positive"),
    ("SWAP:impulses = 6:impulses = 1", r"filter.impulses \(line \d+\): a time-delay filter needs at least two"),
    ("SWAP:min_spacing = 0.0:min_spacing = 3.0", r"filter.min_spacing \(line \d+\): 6 impulses 3 s apart do not fit"),
    ('SWAP:"direct"]:"wobble"]', r"design.methods \(line \d+\): unknown method 'wobble'"),
    ("SWAP:range = [0.6, 1.4]:range = [1.4, 0.6]", r"uncertainty.parameters.k.range \(line \d+\): low must be below high"),
    ("SWAP:range = [0.6, 1.4]:range = [0.6]", r"range \(line \d+\): must be \[low, high\]"),
    ("SWAP:impulses = 6:impulses = 'six'", r"filter.impulses \(line \d+\): must be an integer"),
    ("SWAP:amplitude_bounds = [0.0, 1.0]:amplitude_bounds = [0.0, 0.1]", r"cannot hold 6 amplitudes that sum to 1"),
    ("SWAP:workers = 2:workers = 0", r"execution.workers \(line \d+\): must be at least 1"),
    ("SWAP:kp = 5.0:kp = true", r"parameters.kp \(line \d+\): must be a finite number"),
    ('SWAP:"paper/table1-energy.toml":"paper/none.toml"', r"design.baselines \(line \d+\): .*not found"),
    ("SWAP:final_time = 12.0:final_time = 12.0\nsettle_window = 0", r"manoeuvre.settle_window \(line \d+\): must be a positive number of seconds"),
    ("SWAP:final_time = 12.0:final_time = 12.0\nsettle_window = 'long'", r"manoeuvre.settle_window \(line \d+\): must be a number"),
    ("SWAP:final_time = 12.0:final_time = 12.0\nsettle_band = 1.5", r"manoeuvre.settle_band \(line \d+\): must lie between 0 and 1"),
    ("SWAP:final_time = 12.0:final_time = 12.0\nsettle_band = 0", r"manoeuvre.settle_band \(line \d+\): must lie between 0 and 1"),
]


def mutate(text, change):
    if change.startswith("SWAP:"):
        _, old, new = change.split(":", 2)
        assert old in text, old
        return text.replace(old, new, 1)
    return text + change


@pytest.mark.parametrize("change, message", BAD)
def test_bad_specs_name_the_file_key_and_line(tmp_path, change, message):
    text = spec_text()
    if "paper/none" in change:
        text = text.replace(f'"{SPECS}/paper/', '"paper/')
        (tmp_path / "paper").mkdir()
    path = write(tmp_path, mutate(text, change))
    with pytest.raises(BadInput) as caught:
        load_spec(path)
    message_text = str(caught.value)
    assert message_text.startswith(str(path)), message_text
    assert re.search(message, message_text), message_text


CHECKED = [
    ('SWAP:output = "y":output = "z"', r"plant.output \(line \d+\): .*no variable 'z'"),
    ('SWAP:performance = "F":performance = "k"', r"plant.performance .*is a parameter variable, not output"),
    ("SWAP:kp = 5.0:kpp = 5.0", r"parameters.kpp .*did you mean 'kp'"),
    ("SWAP:[uncertainty.parameters.k]:[uncertainty.parameters.kk]", r"uncertainty.parameters.kk .*no variable 'kk'"),
    ("SWAP:range = [0.6, 1.4]:range = [-0.5, 1.4]", r"reaches outside k's declared range \[0, inf\]"),
]


@pytest.mark.parametrize("change, message", CHECKED)
def test_specs_are_checked_against_their_fmu(tmp_path, change, message):
    spec = load_spec(write(tmp_path, mutate(spec_text(), change)))
    with Plant(spec.fmu) as plant, pytest.raises(BadInput, match=message):
        check_against(spec, plant)


@pytest.mark.parametrize("change, message", BAD[1:4] + CHECKED[:1] + CHECKED[-1:])
def test_design_refuses_a_bad_spec_and_writes_nothing(tmp_path, change, message):
    path = write(tmp_path, mutate(spec_text(), change))
    out = tmp_path / "out"
    result = cosim("design", path, "--out", out)
    assert result.returncode == 2, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr
    assert re.search(message, result.stderr)
    assert not out.exists()


def test_the_readme_spec_example_is_a_valid_spec(tmp_path):
    """The spec reference's complete spec (docs/spec.md) is the format as documented: it loads and checks out."""
    page = (ROOT / "docs" / "spec.md").read_text()
    block = page.split("## A complete spec", 1)[1].split("```toml", 1)[1].split("```", 1)[0]
    block = block.replace('"../fmus/', f'"{ROOT}/fmus/').replace('"paper/', f'"{SPECS}/paper/')
    spec = load_spec(write(tmp_path, block))
    assert spec.final_time == 6.0 and spec.methods == ("energy", "modal", "observability")
    with Plant(spec.fmu) as plant:
        check_against(spec, plant)
