"""cosim.fmi.build: the bundled FMUs are what the repository's sources build."""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest

from cosim.errors import BadInput
from cosim.fmi import build as fmubuild

REPO = Path(__file__).resolve().parent.parent
SRC = REPO / "fmus" / "src"
MODELS = ["ThreeMassOscillator", "DoublePendulumCrane", "ThreeMassOscillatorPlant",
          "DoublePendulumCranePlant"]


def expected_sources(name):
    """sources/ of the FMU: the model's sources, the shared implementation, the Modelica file."""
    files = {f.name: f for f in (SRC / name / "sources").iterdir() if f.is_file()}
    files.update({f.name: f for f in (SRC / "common").iterdir() if f.suffix in (".c", ".h")})
    files.update({f.name: f for f in (SRC / name).glob("*.mo")})
    return files


@pytest.mark.parametrize("name", MODELS)
def test_bundled_fmu_matches_repository_sources(name):
    with zipfile.ZipFile(REPO / "fmus" / f"{name}.fmu") as zf:
        names = zf.namelist()
        assert names == sorted(names)  # deterministic order
        assert zf.read("modelDescription.xml") == (SRC / name / "modelDescription.xml").read_bytes()
        shipped = {n[len("sources/"):] for n in names if n.startswith("sources/")}
        want = expected_sources(name)
        assert shipped == set(want), "stale FMU: run python -m cosim.fmi.build"
        for f, path in want.items():
            assert zf.read(f"sources/{f}") == path.read_bytes(), f"stale sources/{f}"
        assert f"binaries/{fmpy.platform}/{name}{fmpy.sharedLibraryExtension}" in names
        assert all(i.date_time == (1980, 1, 1, 0, 0, 0) for i in zf.infolist())


def _run(fmu_path, fmi_type):
    """A step of the FMU's one input (the reference r, or the bare plants' force)."""
    md = fmpy.read_model_description(str(fmu_path))
    (name,) = [v.name for v in md.modelVariables if v.causality == "input"]
    return fmpy.simulate_fmu(str(fmu_path), fmi_type=fmi_type, start_values={name: 1.0},
                             output_interval=0.5, relative_tolerance=1e-10)


@pytest.mark.parametrize("name", MODELS)
def test_rebuild_reproduces_bundled_fmu(name, tmp_path):
    bundled = REPO / "fmus" / f"{name}.fmu"
    rebuilt = fmubuild.build_fmu(SRC / name, tmp_path / f"{name}.fmu")
    assert rebuilt == tmp_path / f"{name}.fmu" and rebuilt.is_file()
    for fmi_type in ("CoSimulation", "ModelExchange"):
        a, b = _run(bundled, fmi_type), _run(rebuilt, fmi_type)
        for field in a.dtype.names:
            assert np.allclose(a[field], b[field], rtol=1e-12, atol=1e-12)
    # gcc is reproducible here (no absolute paths in the stripped binary, fixed zip metadata):
    # the rebuilt binary and the whole archive are byte-identical
    binary = f"binaries/{fmpy.platform}/{name}{fmpy.sharedLibraryExtension}"
    with zipfile.ZipFile(bundled) as za, zipfile.ZipFile(rebuilt) as zb:
        assert za.read(binary) == zb.read(binary)
    assert bundled.read_bytes() == rebuilt.read_bytes()


def test_build_binary_in_extracted_fmu(tmp_path):
    """What the plant layer does for an FMU without a binary for this platform."""
    d = tmp_path / "fmu"
    fmpy.extract(str(REPO / "fmus" / "ThreeMassOscillator.fmu"), str(d))
    shutil.rmtree(d / "binaries")
    binary = fmubuild.build_binary(d)
    assert binary.is_file() and binary.parent.name == fmpy.platform
    res = fmpy.simulate_fmu(str(d), fmi_type="CoSimulation", start_values={"r": 1.0},
                            output=["y"], output_interval=6.0)
    assert res["y"][-1] == pytest.approx(_run(REPO / "fmus" / "ThreeMassOscillator.fmu",
                                              "CoSimulation")["y"][-1], rel=1e-6)


def _broken_copy(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(SRC / "common", src / "common")
    shutil.copytree(SRC / "ThreeMassOscillator", src / "Bad",
                    ignore=shutil.ignore_patterns("*.mo"))
    c = src / "Bad" / "sources" / "ThreeMassOscillator.c"
    c.write_text(c.read_text().replace("dx[0] = x[3];", "dx[0] = x[3]  oops;"))
    return src / "Bad"


def test_syntax_error_raises_bad_input_with_compiler_message(tmp_path):
    bad = _broken_copy(tmp_path)
    target = tmp_path / "Bad.fmu"
    with pytest.raises(BadInput) as e:
        fmubuild.build_fmu(bad, target)
    msg = str(e.value)
    assert "\n" not in msg
    # gcc's first error line, e.g. "sources/ThreeMassOscillator.c:54:17: error: expected ';' ..."
    assert "sources/ThreeMassOscillator.c:" in msg and "error:" in msg and "oops" in msg
    assert not target.exists()  # nothing half-written
    assert not list(tmp_path.glob("*.tmp"))


def test_missing_cmake_raises_bad_input(tmp_path, monkeypatch):
    real = shutil.which
    monkeypatch.setattr(fmubuild.shutil, "which", lambda cmd, *a, **k: None if cmd == "cmake" else real(cmd, *a, **k))
    with pytest.raises(BadInput, match="cmake"):
        fmubuild.build_fmu(SRC / "ThreeMassOscillator", tmp_path / "x.fmu")


def test_missing_compiler_raises_bad_input(tmp_path, monkeypatch):
    real = shutil.which
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setattr(fmubuild.shutil, "which", lambda cmd, *a, **k: real(cmd, *a, **k) if cmd == "cmake" else None)
    with pytest.raises(BadInput, match="no C compiler"):
        fmubuild.build_fmu(SRC / "ThreeMassOscillator", tmp_path / "x.fmu")


def test_not_a_source_folder(tmp_path):
    with pytest.raises(BadInput, match="no modelDescription.xml"):
        fmubuild.build_fmu(tmp_path, tmp_path / "x.fmu")
