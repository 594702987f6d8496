"""``cosim examples DIR``: the bundled plants and specs, copied out to start from.

DIR gets ``fmus/`` (the four bundled FMUs and, in ``fmus/src/``, their C and Modelica sources)
and ``specs/`` (the bundled specs and, in ``specs/paper/``, the paper's published shapers), the
layout of cosim's repository: the specs name their FMU as ``../fmus/NAME.fmu`` and their
baselines as ``paper/NAME.toml``, relative to the spec's own folder, so they hold in DIR as they
are, and ``cosim design DIR/specs/crane.toml`` works from any folder.

The copy is made whole in a temporary folder beside DIR, every spec loaded from it, and only then
renamed to DIR: an interrupted or failed copy leaves nothing. An existing DIR must be empty (its
``fmus/`` and ``specs/`` are then renamed into it); ``--force`` writes into a non-empty one, each
file replaced whole, other files left alone.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import click

from cosim.common.files import check_writable_folder, shown
from cosim.errors import BadInput, CosimError, SimulationFailed

# what is copied, by folder: the same patterns as the wheel's build hook (setup.py)
BUNDLED = (
    ("fmus", ("*.fmu", "src/*/*.c", "src/*/*.h", "src/*/*.mo", "src/*/modelDescription.xml",
              "src/*/sources/*.c", "src/*/sources/*.h")),
    ("specs", ("*.toml", "paper/*.toml")),
)


def bundled_root() -> Path:
    """The folder holding ``fmus/`` and ``specs/``: ``cosim/bundled`` in an installed wheel,
    the repository's top folder in a clone (an editable install)."""
    package = Path(__file__).resolve().parents[1]
    for root in (package / "bundled", package.parent):
        if (root / "fmus").is_dir() and (root / "specs").is_dir():
            return root
    raise SimulationFailed(f"the bundled examples are missing from this installation of cosim "
                           f"({shown(package)}); reinstall it (pip install --force-reinstall "
                           "cosim-shapers)")


def bundled_files(root: Path) -> list[Path]:
    """The example files under ``root``, relative to it, in a stable order."""
    found = set()
    for folder, patterns in BUNDLED:
        for pattern in patterns:
            found.update(path.relative_to(root) for path in (root / folder).glob(pattern)
                         if path.is_file())
    return sorted(found)


def copy(root: Path, staging: Path, files: list[Path]) -> None:
    """Copy ``files`` from ``root`` into the ``staging`` folder."""
    for relative in files:
        (staging / relative).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(root / relative, staging / relative)


def move(staging: Path, target: Path, files: list[Path]) -> None:
    """The staged copy into place: renamed to ``target`` where that is new (one step); into an
    existing folder, each of ``fmus/`` and ``specs/`` renamed in whole where absent there, else
    (``--force``) each file renamed over its namesake."""
    if not target.exists():
        os.replace(staging, target)
        return
    for folder in sorted({relative.parts[0] for relative in files}):
        if not (target / folder).exists():
            os.replace(staging / folder, target / folder)
            continue
        for relative in files:
            if relative.parts[0] == folder:
                (target / relative).parent.mkdir(parents=True, exist_ok=True)
                os.replace(staging / relative, target / relative)


@click.command("examples")
@click.argument("folder", metavar="DIR")
@click.option("--force", is_flag=True, help="Write into DIR even if it is not empty (the "
              "bundled files are replaced, others left alone).")
def examples_command(folder, force):
    """Copy the bundled FMUs, their sources and the specs into DIR (a new or empty folder),
    laid out so that the specs' paths hold there: then `cosim design DIR/specs/oscillator.toml`."""
    from cosim.spec.reader import load_spec

    where = shown(folder)
    target = Path(folder).absolute()  # "." is the current folder, made in place
    if target.exists() and not target.is_dir():
        raise BadInput(f"{where}: is a file, not a folder; give a new or empty folder")
    if not target.parent.is_dir():
        raise BadInput(f"{where}: the folder {shown(target.parent)} does not exist; make it "
                       "first")
    if target.is_dir() and any(target.iterdir()) and not force:
        raise BadInput(f"{where}: the folder is not empty; give a new or empty folder, or "
                       "--force to write the examples into it")
    check_writable_folder(target, where)
    root = bundled_root()
    files = bundled_files(root)
    staging = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp"))
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(staging, 0o777 & ~mask)  # mkdtemp's folder is the owner's alone; DIR is a folder
    try:
        try:
            copy(root, staging, files)
        except OSError as error:
            raise CosimError(f"{where}: the copy failed ({error.strerror or error}); nothing "
                             "was written") from None
        specs = [staging / p for p in files if p.parts[0] == "specs" and p.parent.name == "specs"]
        for spec in specs:  # each one's FMU and baselines are found where it now is
            try:
                load_spec(spec)
            except BadInput as error:
                raise SimulationFailed(f"a copied spec does not load, nothing was written "
                                       f"(report this): {error}") from None
        try:
            move(staging, target, files)
        except OSError as error:
            raise CosimError(f"{where}: moving the examples into place failed "
                             f"({error.strerror or error})") from None
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    counts = {kind: sum(1 for p in files if p.parts[0] == kind) for kind in ("fmus", "specs")}
    fmus = sum(1 for p in files if p.suffix == ".fmu")
    click.echo(f"copied {fmus} FMUs with their sources ({counts['fmus'] - fmus} files) and "
               f"{counts['specs']} specs and shapers into {where}")
    click.echo(f"next: cosim design {shown(Path(folder) / 'specs' / 'oscillator.toml')}")
