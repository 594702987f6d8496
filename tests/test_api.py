"""The Python API (cosim.api, re-exported by cosim): the docs' example run as a plain script
with no main guard, the same shapers and performance as the command line, and its bad input."""

from __future__ import annotations

import importlib
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import OSCILLATOR, ROOT
from conftest import cosim as cli
from small_spec import small_spec

import cosim
from cosim.errors import BadInput


def readme_example() -> str:
    section = (ROOT / "docs" / "python.md").read_text(encoding="utf-8")
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def run_script(folder: Path, code: str, timeout=600) -> subprocess.CompletedProcess:
    script = folder / "example.py"
    script.write_text(code, encoding="utf-8")
    return subprocess.run([sys.executable, str(script)], cwd=folder, capture_output=True,
                          text=True, timeout=timeout)


def test_the_public_names_are_declared_and_importable():
    for name in cosim.__all__:
        assert getattr(cosim, name) is not None, name
    assert {"load_spec", "design", "evaluate", "Shaper", "Plant", "Study"} <= set(cosim.__all__)
    assert cosim.Shaper is importlib.import_module("cosim.shapers.filter").Shaper
    with pytest.raises(AttributeError):
        cosim.run_study  # noqa: B018  internals stay internal
    # no submodule shadows an API name once the machinery has loaded
    from cosim.study.run import run_study

    assert callable(cosim.design) and cosim.design.__module__ == "cosim.api"
    assert callable(cosim.evaluate) and run_study.__module__ == "cosim.study.run"


def test_every_public_name_has_numpy_sections_and_the_examples_run():
    import doctest
    import inspect

    import cosim.shapers.filter

    for name in ("load_spec", "design", "evaluate", "Study", "Evaluation", "Shaper", "Plant",
                 "Spec"):
        doc = inspect.getdoc(getattr(cosim, name)) or ""
        sections = re.findall(r"^(Parameters|Returns|Attributes|Raises)\n-{4,}$", doc, re.M)
        assert sections, name
    failures, tried = doctest.testmod(cosim.shapers.filter, extraglobs={}, report=False)[:2]
    assert tried >= 2 and failures == 0


# the README's example designs specs/oscillator.toml in full, with all four methods, in a script
# of its own (its own worker processes): minutes on a loaded machine
@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_the_readme_example_runs_as_a_plain_script(tmp_path):
    """As written, from a copy of the repository's specs and FMUs, with no main guard: the
    design's workers must not run the script again (each line printed once) and it writes what
    ``cosim design`` writes."""
    shutil.copytree(ROOT / "specs", tmp_path / "specs")
    (tmp_path / "fmus").mkdir()
    for fmu in (ROOT / "fmus").glob("*.fmu"):
        shutil.copy(fmu, tmp_path / "fmus")
    code = readme_example()
    assert "__main__" not in code
    result = run_script(tmp_path, code)
    assert result.returncode == 0, result.stderr[-3000:]
    lines = result.stdout.splitlines()
    for method in ("energy", "modal", "observability", "direct"):
        assert sum(line.startswith(method + " ") for line in lines) == 1, result.stdout
    out = tmp_path / "out" / "oscillator"
    for method in ("energy", "modal", "observability", "direct"):
        shaper = cosim.Shaper.read(out / f"shaper-{method}.toml")
        assert shaper.gain == pytest.approx(1.0, abs=1e-9)  # rest to rest, Eq. 16
        assert shaper.final_time == pytest.approx(12.0)
    assert (out / "report.html").is_file() and (out / "results.json").is_file()
    [worst] = [line for line in lines if line.startswith("worst F over 17 samples")]
    ours, paper = map(float, re.findall(r"(?:ours|paper) ([0-9.eE+-]+)", worst))
    assert 0 < ours < 0.2 and 0 < paper < 0.2  # F of Eq. 38 for a unit move: well under 0.5
    [residual] = [line for line in lines if line.startswith("worst residual after T")]
    ours, paper = map(float, re.findall(r"(?:ours|paper) ([0-9.eE+-]+)", residual))
    assert 0 < ours < 0.5 and 0 < paper < 0.5  # peak |y - y_f| after a unit move, shaped
    assert_phases(result.stderr, "oscillator")


PHASES = ["linearizing samples", "designing", "validating", "report"]


def assert_phases(stderr: str, name: str) -> None:
    """Progress on stderr: one line per phase in order, each with one total from its first
    display to its last, and each ending full (no total that grows, no phase left short). A
    pipe is no terminal: each phase is one plain line, printed when it ends."""
    counts: dict[str, list[tuple[int, int]]] = {}
    assert "\r" not in stderr
    for line in stderr.splitlines():
        match = re.match(rf"{name}: ([a-z ]+?): (\d+)/(\d+) [a-z]+ in \d+\.\d s", line)
        if match:
            counts.setdefault(match[1], []).append((int(match[2]), int(match[3])))
    assert list(counts) == PHASES, stderr[-2000:]
    assert all(len(seen) == 1 for seen in counts.values()), counts  # one line each
    for phase, seen in counts.items():
        totals = {total for _, total in seen}
        assert len(totals) == 1, (phase, totals)  # known up front
        assert seen[-1][0] == seen[-1][1], (phase, seen[-1])  # and reached


def test_the_api_designs_the_same_shapers_as_the_command_line(tmp_path):
    spec_path = tmp_path / "small.toml"
    spec_path.write_text(small_spec(OSCILLATOR.as_posix(), starts=2, iterations=8))
    # one worker each: this is about the API and the command line doing the same work (that the
    # worker count changes nothing is the executors' tests' business)
    result = cli("design", spec_path, "--out", tmp_path / "cli", "--workers", "1")
    assert result.returncode == 0, result.stderr
    assert_phases(result.stderr, "small")  # the terminal's progress, as the API's
    study = cosim.design(cosim.load_spec(spec_path), workers=1, progress=False)
    assert list(study.shapers) == ["modal", "direct"]
    for method, shaper in study.shapers.items():
        written = cosim.Shaper.read(tmp_path / "cli" / f"shaper-{method}.toml")
        assert shaper.amplitudes == written.amplitudes and shaper.times == written.times
    study.write(tmp_path / "api")
    for method in study.shapers:
        assert cosim.Shaper.read(tmp_path / "api" / f"shaper-{method}.toml") == \
            cosim.Shaper.read(tmp_path / "cli" / f"shaper-{method}.toml")
    cli_results = json.loads((tmp_path / "cli" / "results.json").read_text())
    api_results = json.loads((tmp_path / "api" / "results.json").read_text())
    assert [s["design"]["performance"] for s in cli_results["shapers"]] == \
        [s["design"]["performance"] for s in api_results["shapers"]]

    # evaluate: in the order given, the same numbers as `cosim evaluate --json`
    files = [tmp_path / "cli" / "shaper-direct.toml", tmp_path / "cli" / "shaper-modal.toml"]
    evaluations = cosim.evaluate(spec_path, files, samples=5)
    printed = cli("evaluate", spec_path, *files, "--samples", "5", "--json")
    assert printed.returncode == 0, printed.stderr
    for evaluation, entry in zip(evaluations, json.loads(printed.stdout)["shapers"]):
        assert evaluation.label == entry["file"]
        assert evaluation.performance.tolist() == [s["performance"] for s in entry["samples"]]
        assert evaluation.samples == [s["parameters"] for s in entry["samples"]]
    # explicit points: the spec's uncertain parameter at values of one's choosing
    step = cosim.Shaper.step()
    [at] = cosim.evaluate(spec_path, step, samples=[{"k": 0.7}, {"k": 1.3}])
    assert at.samples == [{"k": 0.7}, {"k": 1.3}] and at.performance.shape == (2,)
    assert np.all(at.performance > 0.05)  # the unshaped step leaves the masses swinging


def test_bad_input_to_the_api_is_one_clear_error(tmp_path):
    spec_path = tmp_path / "small.toml"
    spec_path.write_text(small_spec(OSCILLATOR.as_posix()))
    spec = cosim.load_spec(spec_path)
    with pytest.raises(BadInput, match="samples must be at least 2"):
        cosim.evaluate(spec, cosim.Shaper.step(), samples=1)
    with pytest.raises(BadInput, match="exactly the uncertain parameters k"):
        cosim.evaluate(spec, cosim.Shaper.step(), samples=[{"kp": 1.0}])
    with pytest.raises(BadInput, match="expected Shaper objects or shaper file paths"):
        cosim.evaluate(spec, [42])
    with pytest.raises(BadInput, match="shaper file not found"):
        cosim.evaluate(spec, tmp_path / "missing.toml")
    with pytest.raises(BadInput, match="spec file not found"):
        cosim.load_spec(tmp_path / "nothing.toml")


def test_a_worker_start_that_fails_says_what_to_add_and_never_blames_the_fmu(tmp_path):
    """With the standard spawn preparation put back (workers re-import the script), a script
    that designs at top level makes every worker die while starting: the message names the
    main guard and not the FMU."""
    spec_path = tmp_path / "small.toml"
    spec_path.write_text(small_spec(OSCILLATOR.as_posix()))
    code = (
        "import multiprocessing.spawn\n"
        "import cosim\n"
        "import cosim.runtime.executors as executors\n"
        "multiprocessing.spawn.get_preparation_data = executors._stdlib_preparation_data\n"
        "try:\n"
        f"    cosim.design({str(spec_path)!r}, workers=1, progress=False)\n"
        "except cosim.SimulationFailed as error:\n"
        "    print('FAILED:', error)\n"
    )
    result = run_script(tmp_path, code, timeout=300)
    [line] = [line for line in result.stdout.splitlines() if line.startswith("FAILED:")]
    assert 'if __name__ == "__main__":' in line
    assert "FMU crashed" not in line and "before running any FMU code" in line


def test_no_module_shadows_a_public_name():
    """Importing a submodule sets it as an attribute of the package, so a module named like a
    public function (``cosim/design.py`` beside ``cosim.design``) would replace the function."""
    import importlib
    import pkgutil

    for module in pkgutil.walk_packages(cosim.__path__, "cosim."):
        if not module.name.endswith(".__main__"):  # running it would run the command line
            importlib.import_module(module.name)
    for name in cosim.__all__:
        assert not isinstance(getattr(cosim, name), type(cosim)), name
