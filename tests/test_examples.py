"""``cosim examples DIR``: the bundled FMUs, their sources and the specs copied out with paths
that hold there, whole or not at all (from the repository here; tests/test_wheel.py does the same
from an installed wheel)."""

import os

import pytest
from conftest import ROOT, cosim, one_line_error

import cosim.cli.examples as examples
from cosim.spec.reader import load_spec

# what a user finds in DIR: the repository's own layout
EXPECTED_FMUS = {"DoublePendulumCrane.fmu", "DoublePendulumCranePlant.fmu",
                 "ThreeMassOscillator.fmu", "ThreeMassOscillatorPlant.fmu"}
EXPECTED_SPECS = {"crane.toml", "crane-plant.toml", "oscillator.toml", "oscillator-plant.toml"}


def tree(folder):
    """Relative path -> bytes of every file under ``folder``."""
    return {path.relative_to(folder).as_posix(): path.read_bytes()
            for path in sorted(folder.rglob("*")) if path.is_file()}


def test_the_examples_are_the_repositorys_files_and_their_specs_load_there(tmp_path, monkeypatch):
    target = tmp_path / "examples"
    result = cosim("examples", target)
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    assert result.stdout.splitlines() == [
        f"copied 4 FMUs with their sources (14 files) and 10 specs and shapers into {target}",
        f"next: cosim design {target / 'specs' / 'oscillator.toml'}"]
    copied = tree(target)
    assert {p.name for p in (target / "fmus").glob("*.fmu")} == EXPECTED_FMUS
    assert {p.name for p in (target / "specs").glob("*.toml")} == EXPECTED_SPECS
    assert len(list((target / "specs" / "paper").glob("*.toml"))) == 6
    for name in ("ThreeMassOscillator", "DoublePendulumCranePlant"):
        assert f"fmus/src/{name}/sources/{name}.c" in copied
        assert f"fmus/src/{name}/{name}.mo" in copied
        assert f"fmus/src/{name}/modelDescription.xml" in copied
    assert "fmus/src/common/fmi2common.c" in copied and "fmus/src/common/model.h" in copied
    for relative, data in copied.items():  # byte for byte the bundled files
        assert data == (ROOT / relative).read_bytes(), relative
    assert oct(target.stat().st_mode & 0o777) == oct(0o777 & ~current_umask())
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging left
    # from another folder, each spec names the copied FMU and the copied paper shapers
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    for name in EXPECTED_SPECS:
        spec = load_spec(os.path.relpath(target / "specs" / name))
        assert spec.fmu.resolve().parent == (target / "fmus").resolve(), name
        assert len(spec.baselines) == 3
        assert all(b.parent == (target / "specs" / "paper").resolve() for b in spec.baselines)
    info = cosim("info", os.path.relpath(target / "fmus" / "ThreeMassOscillatorPlant.fmu"))
    assert info.returncode == 0, info.stderr
    assert "ThreeMassOscillatorPlant  (FMI 2.0" in info.stdout


def current_umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_an_empty_folder_and_the_current_folder_take_the_examples(tmp_path, monkeypatch):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert cosim("examples", empty).returncode == 0
    assert sorted(p.name for p in empty.iterdir()) == ["fmus", "specs"]
    here = tmp_path / "here"
    here.mkdir()
    monkeypatch.chdir(here)
    result = cosim("examples", ".")
    assert result.returncode == 0, result.stderr
    assert tree(here) == tree(empty)
    assert os.path.samefile(os.getcwd(), here)  # the folder itself, not a new one in its place


def test_a_non_empty_folder_is_refused_and_force_writes_into_it(tmp_path):
    target = tmp_path / "mine"
    target.mkdir()
    (target / "notes.txt").write_text("keep me\n")
    refused = cosim("examples", target)
    one_line_error(refused, 2, str(target), "not empty", "--force")
    assert tree(target) == {"notes.txt": b"keep me\n"}
    forced = cosim("examples", target, "--force")
    assert forced.returncode == 0, forced.stderr
    assert (target / "notes.txt").read_text() == "keep me\n"
    (target / "specs" / "crane.toml").write_text("changed\n")
    again = cosim("examples", target, "--force")
    assert again.returncode == 0, again.stderr
    assert (target / "specs" / "crane.toml").read_bytes() == (ROOT / "specs" / "crane.toml").read_bytes()
    assert (target / "notes.txt").read_text() == "keep me\n"


@pytest.mark.parametrize("case, words", [
    ("file", ("is a file, not a folder",)),
    ("no-parent", ("does not exist", "make it first")),
])
def test_bad_targets_exit_2_with_one_line(tmp_path, case, words):
    target = tmp_path / "a-file" if case == "file" else tmp_path / "missing" / "examples"
    if case == "file":
        target.write_text("x")
    one_line_error(cosim("examples", target), 2, *words)
    assert not (tmp_path / "missing").exists()


def test_a_copy_that_fails_midway_leaves_nothing(tmp_path, monkeypatch):
    """The disk fills up after five files: exit 1, one line, no DIR and no staging folder."""
    copied = []
    real = examples.shutil.copyfile

    def failing(source, destination):
        if len(copied) == 5:
            raise OSError(28, "No space left on device")
        copied.append(source)
        return real(source, destination)

    monkeypatch.setattr(examples.shutil, "copyfile", failing)
    target = tmp_path / "examples"
    line = one_line_error(cosim("examples", target), 1, "No space left on device",
                          "nothing was written")
    assert str(target) in line
    assert list(tmp_path.iterdir()) == []


def test_a_missing_bundle_is_a_clear_failure(tmp_path, monkeypatch):
    """An installation without the examples (neither cosim/bundled nor a repository around
    the package) says so and how to repair it."""
    monkeypatch.setattr(examples, "__file__", str(tmp_path / "cosim" / "cli" / "examples.py"))
    one_line_error(cosim("examples", tmp_path / "x"), 1, "bundled examples are missing",
                   "reinstall")
    assert not (tmp_path / "x").exists()
