"""Build FMUs from source folders laid out like an unzipped FMU, with fmpy's own build support.

A source folder (``fmus/src/<Model>/``) holds ``modelDescription.xml`` and ``sources/`` with the
model's C file; the shared FMI implementation in ``fmus/src/common/`` and any ``*.mo`` file in the
folder are copied into the FMU's ``sources/``.  The platform binary is compiled with
``fmpy.build.build_platform_binary`` (CMake on fmpy's ``c-code/CMakeLists.txt``), and the FMU is
zipped deterministically (sorted entries, fixed timestamps) and written atomically.

``python -m cosim.fmi.build`` rebuilds the bundled ``fmus/*.fmu`` from ``fmus/src/``.
"""

from __future__ import annotations

import os
import re
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path

from cosim.errors import BadInput

#: the bundled models, built by ``python -m cosim.fmi.build``
MODELS = ("ThreeMassOscillator", "DoublePendulumCrane", "ThreeMassOscillatorPlant",
          "DoublePendulumCranePlant")

_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
_REPO = Path(__file__).resolve().parents[2]

def _flags_for(unzipdir: Path) -> dict[str, str]:
    """CMake cache entries passed to fmpy's build (gcc/clang only): link the math library, and
    keep absolute build paths and symbol tables out of the binary so that its bytes depend on the
    sources only."""
    import fmpy

    if fmpy.system == "windows":
        return {}
    return {
        "CMAKE_C_STANDARD_LIBRARIES:STRING": "-lm",
        "CMAKE_C_FLAGS:STRING": f"-ffile-prefix-map={unzipdir.as_posix()}=fmu",
        "CMAKE_SHARED_LINKER_FLAGS:STRING": "-s" if fmpy.system == "linux" else "",
    }


def _check_tools() -> None:
    if shutil.which("cmake") is None:
        raise BadInput("cannot build the FMU binary: cmake is not installed (not on PATH)")
    compilers = [os.environ.get("CC", "")] + ["cc", "gcc", "clang"]
    if not any(c and shutil.which(c.split()[0]) for c in compilers):
        raise BadInput("cannot build the FMU binary: no C compiler found (cc, gcc or clang)")


def _first_error(log: str) -> str:
    lines = [line.strip() for line in log.splitlines()]
    for pattern in (r"\berror\b", r"\bError\b", r"CMake Error", r"No CMAKE_C_COMPILER"):
        for line in lines:
            if re.search(pattern, line, re.IGNORECASE if pattern == r"\berror\b" else 0):
                return line
    nonempty = [line for line in lines if line]
    return nonempty[-1] if nonempty else "no output"


def _run_captured(func, *args, **kwargs) -> tuple[str, BaseException | None]:
    """Run func with the process's stdout/stderr (file descriptors 1 and 2, which the cmake and
    compiler subprocesses inherit) redirected into a temporary file; return its text and the
    exception raised, if any.  The redirection is process-wide: output of other threads during
    the build lands in the log too."""
    sys.stdout.flush()
    sys.stderr.flush()
    with tempfile.TemporaryFile(mode="w+b") as log:
        try:
            saved = os.dup(1), os.dup(2)
        except OSError:  # no stdout/stderr descriptors (daemon): run without capturing
            try:
                func(*args, **kwargs)
            except Exception as e:
                return "", e
            return "", None
        try:
            os.dup2(log.fileno(), 1)
            os.dup2(log.fileno(), 2)
            error = None
            try:
                func(*args, **kwargs)
            except Exception as e:
                error = e
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])
        log.seek(0)
        return log.read().decode("utf-8", "replace"), error


def build_binary(unzipdir: str | os.PathLike) -> Path:
    """Build the platform binary inside an extracted FMU that ships its C sources.

    Writes ``binaries/<platform>/<modelIdentifier>.<ext>`` under ``unzipdir`` and returns its
    path.  Raises BadInput when cmake or a C compiler is missing or the build fails.
    """
    import fmpy
    from fmpy import read_model_description
    from fmpy.build import build_platform_binary

    unzipdir = Path(unzipdir).resolve()
    try:
        md = read_model_description(str(unzipdir))
    except Exception as e:
        raise BadInput(f"cannot build {unzipdir}: unreadable modelDescription.xml ({e})") from None
    interface = md.coSimulation or md.modelExchange
    if interface is None or not md.buildConfigurations or not md.buildConfigurations[0].sourceFileSets:
        raise BadInput(f"cannot build {unzipdir.name}: the FMU ships no C sources")
    missing = [f for f in md.buildConfigurations[0].sourceFileSets[0].sourceFiles
               if not (unzipdir / "sources" / f).is_file()]
    if missing:
        raise BadInput(f"cannot build {unzipdir.name}: missing source file sources/{missing[0]}")
    _check_tools()
    with tempfile.TemporaryDirectory(prefix="cosim-build-") as build_dir:
        log, error = _run_captured(build_platform_binary, unzipdir, build_dir=build_dir,
                                   cmake_options=_flags_for(unzipdir))
    ext = {"linux": ".so", "darwin": ".dylib", "windows": ".dll"}[fmpy.system]
    platform = fmpy.platform if md.fmiVersion == "2.0" else fmpy.platform_tuple  # FMI 3 folders
    binary = unzipdir / "binaries" / platform / (interface.modelIdentifier + ext)
    if error is not None or not binary.is_file():
        first = _first_error(log).replace(unzipdir.as_posix() + "/", "")
        raise BadInput(f"building the binary of {interface.modelIdentifier} failed: {first}")
    return binary


def _common_files(source_dir: Path, common) -> list[Path]:
    """The shared C files (.c, .h) copied into sources/: by default those of the folder
    ``common`` beside source_dir; otherwise those of the given folders and files, in order."""
    if common is None:
        common = [source_dir.parent / "common"]
    elif isinstance(common, (str, os.PathLike)):
        common = [common]
    files = []
    for entry in map(Path, common):
        if entry.is_dir():
            files += [f for f in sorted(entry.iterdir()) if f.is_file() and f.suffix in (".c", ".h")]
        elif entry.is_file():
            files.append(entry)
        elif entry != source_dir.parent / "common":
            raise BadInput(f"cannot build {source_dir.name}: no shared source {entry}")
    return files


def _stage(source_dir: Path, unzipdir: Path, common=None) -> None:
    """Copy a source folder into unzipdir as an FMU tree (without binaries)."""
    if not (source_dir / "modelDescription.xml").is_file():
        raise BadInput(f"{source_dir} is not an FMU source folder: no modelDescription.xml")
    if not (source_dir / "sources").is_dir():
        raise BadInput(f"{source_dir} is not an FMU source folder: no sources/")
    shutil.copy2(source_dir / "modelDescription.xml", unzipdir / "modelDescription.xml")
    shutil.copytree(source_dir / "sources", unzipdir / "sources",
                    ignore=shutil.ignore_patterns("*~", "*.o", "__pycache__"))
    for f in _common_files(source_dir, common):
        shutil.copy2(f, unzipdir / "sources" / f.name)
    for mo in sorted(source_dir.glob("*.mo")):
        shutil.copy2(mo, unzipdir / "sources" / mo.name)
    for extra in ("documentation", "resources"):
        if (source_dir / extra).is_dir():
            shutil.copytree(source_dir / extra, unzipdir / extra)


def _zip_dir(unzipdir: Path, fmu_path: Path) -> None:
    files = sorted(p.relative_to(unzipdir).as_posix() for p in unzipdir.rglob("*") if p.is_file())
    fmu_path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=fmu_path.name + ".", suffix=".tmp", dir=fmu_path.parent)
    try:
        with os.fdopen(fd, "wb") as f, zipfile.ZipFile(f, "w") as zf:
            for name in files:
                info = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.create_system = 3
                info.external_attr = (0o100755 if name.startswith("binaries/") else 0o100644) << 16
                zf.writestr(info, (unzipdir / name).read_bytes(), compresslevel=9)
        os.chmod(tmp, 0o644)
        os.replace(tmp, fmu_path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def build_fmu(source_dir: str | os.PathLike, fmu_path: str | os.PathLike, common=None) -> Path:
    """Build the FMU described by source_dir (a folder laid out like an unzipped FMU) into
    fmu_path, with a binary for this platform.  Returns fmu_path.  Raises BadInput when the
    folder is not an FMU source folder, cmake or a C compiler is missing, or the build fails.

    ``common``: the shared sources to copy into the FMU's sources/, as folders (their .c and .h
    files) and single files; by default the folder ``common`` beside source_dir."""
    source_dir = Path(source_dir).resolve()
    fmu_path = Path(fmu_path).resolve()
    with tempfile.TemporaryDirectory(prefix="cosim-fmu-") as tmp:
        unzipdir = Path(tmp) / "fmu"
        unzipdir.mkdir()
        _stage(source_dir, unzipdir, common)
        build_binary(unzipdir)
        _zip_dir(unzipdir, fmu_path)
    return fmu_path


def main(argv: list[str] | None = None) -> int:
    src = _REPO / "fmus" / "src"
    try:
        for name in MODELS:
            out = build_fmu(src / name, _REPO / "fmus" / f"{name}.fmu")
            print(f"built {out}")
    except BadInput as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
