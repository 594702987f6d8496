"""The package as a user installs it from an index: a wheel built from the repository (not an
editable install), its metadata, its size, and the bundled examples it carries, installed into a
fresh virtual environment where ``cosim examples`` copies them out and a small design runs from
the copied folder. The fast checks of the metadata run in the fast tier."""

import email
import json
import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import numpy
import pytest
from conftest import ROOT

import cosim

PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
DISTRIBUTION = PYPROJECT["project"]["name"]
# the wheel stays small: the code, four FMUs of ~30 kB and their sources (382 kB measured)
MAX_WHEEL_BYTES = 1_000_000
# not ours to copy into the build: tools' folders and whatever a run left
NOT_SOURCES = shutil.ignore_patterns(".git", ".venv", "venv", "build", "dist", "out", "site",
                                     "__pycache__", "*.egg-info", ".pytest_cache", ".ruff_cache",
                                     "*.pyc")


def test_the_metadata_names_a_free_distribution_and_its_license():
    project = PYPROJECT["project"]
    # `cosim` and `cosimulation` on the public index are other projects'
    assert DISTRIBUTION not in ("cosim", "cosimulation")
    assert project["scripts"] == {"cosim": "cosim.cli:main"}
    assert project["license"] == "MIT" and project["license-files"] == ["LICENSE"]
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    assert project["authors"] and any(c.startswith("Topic :: Scientific/Engineering")
                                      for c in project["classifiers"])
    assert "version" in project["dynamic"]
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "cosim.__version__"}
    # the extras that name the distribution itself name it by its own name
    for extra in project["optional-dependencies"].values():
        for requirement in extra:
            assert not requirement.startswith("cosim["), requirement


def test_the_readme_installs_the_distribution_and_copies_the_examples():
    """The README's Install section (not its Quick start) names the distribution's own name."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    section = readme.split("## Install\n", 1)[1].split("\n## ", 1)[0]
    block = section.split("```sh\n", 1)[1].split("```", 1)[0].splitlines()
    assert block[0] == f"pip install {DISTRIBUTION}"
    assert block[1].startswith("cosim examples cosim-examples && cosim design cosim-examples/specs/")


def test_the_build_hook_ships_what_cosim_examples_copies():
    """setup.py's patterns are those of cosim examples, and they match every bundled file of the
    repository's fmus/ and specs/ that a user needs (no build products)."""
    import ast

    from cosim.cli.examples import BUNDLED, bundled_files

    tree = ast.parse((ROOT / "setup.py").read_text())
    (hook,) = [node.value for node in tree.body if isinstance(node, ast.Assign)
               and [t.id for t in node.targets] == ["BUNDLED"]]
    assert ast.literal_eval(hook) == BUNDLED
    files = {p.as_posix() for p in bundled_files(ROOT)}
    assert len([f for f in files if f.endswith(".fmu")]) == 4
    assert {f for f in files if f.startswith("specs/")} == {
        p.relative_to(ROOT).as_posix() for p in (ROOT / "specs").rglob("*.toml")}
    sources = {p.relative_to(ROOT).as_posix() for p in (ROOT / "fmus" / "src").rglob("*")
               if p.is_file() and p.suffix in (".c", ".h", ".mo", ".xml")}
    assert sources <= files


def test_the_version_option_is_the_packages():
    from conftest import cosim as run

    result = run("--version")
    assert result.returncode == 0, result.stderr
    assert result.stdout == f"cosim, version {cosim.__version__}\n"


def quick_spec(spec: Path) -> str:
    """The bundled oscillator spec made small: 3 samples, 2 starts, the modal method, one
    worker; its FMU and baselines still named by the copied folder's relative paths."""
    text = spec.read_text()
    for old, new in (("samples = 9", "samples = 3"), ("starts = 6", "starts = 2"),
                     ('methods = ["energy", "modal", "observability", "direct"]',
                      'methods = ["modal"]'), ("workers = 2", "workers = 1")):
        assert old in text, old
        text = text.replace(old, new)
    return text


@pytest.mark.slow
@pytest.mark.timeout(1500)
def test_a_wheel_installed_in_a_fresh_venv_copies_the_examples_and_designs_from_them(tmp_path):
    # the wheel, from a copy of the sources so that the repository gets no build/ folder
    source = tmp_path / "source"
    shutil.copytree(ROOT, source, ignore=NOT_SOURCES)
    dist = tmp_path / "dist"
    built = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                            str(dist), str(source)], capture_output=True, text=True,
                           timeout=900)
    assert built.returncode == 0, built.stdout[-2000:] + built.stderr[-2000:]
    (wheel,) = dist.glob("*.whl")
    assert wheel.name.startswith(DISTRIBUTION.replace("-", "_") + f"-{cosim.__version__}-")
    assert wheel.stat().st_size < MAX_WHEEL_BYTES, wheel.stat().st_size
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
        (metadata,) = [n for n in names if n.endswith(".dist-info/METADATA")]
        fields = email.message_from_bytes(archive.read(metadata))
    assert fields["Name"] == DISTRIBUTION and fields["Version"] == cosim.__version__
    assert fields["License-Expression"] == "MIT"
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    for relative in ("fmus/ThreeMassOscillator.fmu", "fmus/DoublePendulumCranePlant.fmu",
                     "fmus/src/common/fmi2common.c", "fmus/src/ThreeMassOscillator/ThreeMassOscillator.mo",
                     "specs/crane.toml", "specs/paper/table1-modal.toml"):
        assert f"cosim/bundled/{relative}" in names, relative
    assert not [n for n in names if n.startswith(("tests/", "bench/", "docs/"))]

    # a fresh venv; its dependencies are the test's own (numpy's site-packages on its path,
    # without that folder's .pth files, so no editable cosim), cosim only from the wheel
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True,
                   timeout=300)
    python = venv / "bin" / "python"
    purelib = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()"
                              "['purelib'])"], capture_output=True, text=True,
                             check=True).stdout.strip()
    dependencies = Path(numpy.__file__).resolve().parents[1]
    (Path(purelib) / "dependencies-of-the-test.pth").write_text(f"{dependencies}\n")
    installed = subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install",
                                "--no-deps", "--no-index", "-q", str(wheel)],
                               capture_output=True, text=True, timeout=600)
    assert installed.returncode == 0, installed.stderr[-2000:]
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    work = tmp_path / "work"  # neither the repository nor the copied examples
    work.mkdir()

    def run(*args, timeout=600):
        return subprocess.run([str(a) for a in args], capture_output=True, text=True, cwd=work,
                              env=env, timeout=timeout)

    where = run(python, "-c", "import cosim, cosim.cli.examples as e; print(cosim.__file__); "
                "print(e.bundled_root())")
    assert where.returncode == 0, where.stderr
    module, bundle = where.stdout.split()
    assert Path(module).is_relative_to(purelib), module  # the wheel's own cosim
    assert Path(bundle) == Path(purelib) / "cosim" / "bundled"
    cli = venv / "bin" / "cosim"
    version = run(cli, "--version")
    assert version.stdout == f"cosim, version {cosim.__version__}\n", version.stderr

    examples = tmp_path / "examples"
    copied = run(cli, "examples", examples)
    assert copied.returncode == 0, copied.stderr
    for relative in ("fmus/ThreeMassOscillator.fmu", "specs/oscillator.toml",
                     "specs/paper/table1-modal.toml", "fmus/src/common/model.h"):
        assert (examples / relative).read_bytes() == (ROOT / relative).read_bytes(), relative
    again = run(cli, "examples", examples)
    assert again.returncode == 2 and "not empty" in again.stderr

    spec = examples / "specs" / "quick.toml"
    spec.write_text(quick_spec(examples / "specs" / "oscillator.toml"))
    out = tmp_path / "out"
    designed = run(cli, "design", os.path.relpath(spec, work), "--out", out, timeout=1200)
    assert designed.returncode == 0, designed.stderr[-3000:]
    results = json.loads((out / "results.json").read_text())
    text = json.dumps(results)
    assert "modal" in text and "table1-modal" in text  # the copied paper shaper, a baseline
    shaper = tomllib.loads((out / "shaper-modal.toml").read_text())["shaper"]
    # a rest-to-rest move of 0 to 1 in T = 12 s: the amplitudes sum to 1, the last at T
    assert sum(shaper["amplitudes"]) == pytest.approx(1.0, abs=1e-9)
    assert max(shaper["times"]) == pytest.approx(12.0, abs=1e-9)
    assert (out / "report.html").is_file()
