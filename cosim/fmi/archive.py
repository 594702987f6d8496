"""The FMU archive: checked from its ZIP directory before anything is written, then extracted
once per machine per content hash into a cache folder that every process shares.

An FMU is an untrusted archive. Entries that are absolute, climb out with '..', or are links
are refused; so is an archive that would unpack to more than a
size or entry-count limit (a few hundred kilobytes can hold gigabytes of zeros), with the
environment variable that raises the limit in the message. The extraction goes to a private
staging folder inside the cache and is renamed into place whole, under a lock per hash, so
concurrent workers extract an FMU once and never see half of it.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import stat
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from cosim.common.files import temporary_folder
from cosim.errors import BadInput
from cosim.runtime.lifetime import owned_folder, remove_orphaned

__all__ = ["Limits", "cache_folder", "locked", "unpack"]

SIZE_VARIABLE = "COSIM_FMU_MAX_MB"
ENTRIES_VARIABLE = "COSIM_FMU_MAX_ENTRIES"
# Far above the FMUs of modelling tools (a few MB, some with tables of a few hundred MB), far
# below what fills a temporary folder held in memory.
DEFAULT_MAX_MB = 1000.0
DEFAULT_MAX_ENTRIES = 10_000
LOG_FILE = "extractions.log"
_STAGING = ".staging-"


@dataclass(frozen=True)
class Limits:
    """How far an FMU may unpack: ``size`` bytes over at most ``entries`` entries."""

    size: int = int(DEFAULT_MAX_MB * 1e6)
    entries: int = DEFAULT_MAX_ENTRIES

    @classmethod
    def from_environment(cls) -> Limits:
        """The defaults, or what ``COSIM_FMU_MAX_MB`` and ``COSIM_FMU_MAX_ENTRIES`` say."""
        size, entries = DEFAULT_MAX_MB, DEFAULT_MAX_ENTRIES
        text = os.environ.get(SIZE_VARIABLE)
        if text is not None:
            size = _positive(SIZE_VARIABLE, text, float, "a number of megabytes")
        text = os.environ.get(ENTRIES_VARIABLE)
        if text is not None:
            entries = _positive(ENTRIES_VARIABLE, text, int, "a whole number of entries")
        return cls(int(size * 1e6), int(entries))


def _positive(name: str, text: str, kind, what: str):
    try:
        value = kind(text.strip())
    except ValueError:
        value = None
    if value is None or not value > 0 or value == float("inf"):
        raise BadInput(f"the environment variable {name} must be {what} above 0, not {text!r}")
    return value


def cache_folder() -> Path:
    """This user's FMU cache in the temporary folder (never the working folder: see
    cosim.common.files.temporary_folder), made private on first use. A folder of
    that name that another user owns, or others may write to, is refused: the cache holds
    native code that cosim loads."""
    uid = os.getuid() if hasattr(os, "getuid") else 0
    folder = temporary_folder() / f"cosim-fmus-{uid}"
    try:
        folder.mkdir(mode=0o700, exist_ok=True)
        info = folder.lstat()
    except OSError as error:
        raise BadInput(f"cannot make the FMU cache folder {folder} ({error.strerror}); set "
                       "TMPDIR to a writable folder") from None
    if (not stat.S_ISDIR(info.st_mode) or (hasattr(os, "getuid") and info.st_uid != uid)
            or info.st_mode & 0o022):
        raise BadInput(f"the FMU cache folder {folder} is not this user's private folder; "
                       "remove it, or set TMPDIR to another folder")
    return folder


def unpack(path, limits: Limits | None = None) -> Path:
    """The folder holding the FMU ``path`` unpacked, shared with every other process on this
    machine that opens the same bytes; extracted here if none has yet. Treat it as read-only.

    Raises BadInput for a file that is not a usable FMU archive, or that would unpack beyond
    ``limits`` (default: from the environment, ``Limits.from_environment``)."""
    path = Path(path)
    archive = _open(path)
    with archive:
        entries = archive.infolist()
        _check_names(path, archive, entries)
        digest = _digest(path)
        cache = cache_folder()
        target = cache / digest
        if _complete(target, entries):
            return target
        _check_size(path, entries, limits or Limits.from_environment())
        with locked(target):
            if _complete(target, entries):  # another process extracted it meanwhile
                return target
            remove_orphaned(_STAGING, cache)
            _extract(path, archive, entries, cache, target)
    return target


def _open(path: Path) -> zipfile.ZipFile:
    if not path.exists():
        raise BadInput(f"{path}: no such file")
    if not path.is_file():
        raise BadInput(f"{path}: not a file")
    try:
        if not zipfile.is_zipfile(path):
            raise BadInput(f"{path}: not an FMU (not a ZIP archive)")
        return zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as error:
        raise BadInput(f"{path}: cannot open the archive ({error})") from None


def _check_names(path: Path, archive: zipfile.ZipFile, entries: list[zipfile.ZipInfo]) -> None:
    for entry in entries:
        name = entry.filename
        parts = PurePosixPath(name).parts  # "./" has none: it names the folder itself
        if (name.startswith(("/", "\\")) or "\\" in name or ":" in "".join(parts[:1])
                or ".." in parts):
            raise BadInput(f"{path}: refusing the FMU: archive entry {name!r} would land "
                           "outside the extraction folder")
        if stat.S_ISLNK(entry.external_attr >> 16):
            raise BadInput(f"{path}: refusing the FMU: archive entry {name!r} is a link")
    if "modelDescription.xml" not in archive.namelist():
        raise BadInput(f"{path}: not an FMU (no modelDescription.xml in the archive)")


def _check_size(path: Path, entries: list[zipfile.ZipInfo], limits: Limits) -> None:
    """From the archive's directory, before a byte is written (the sizes it declares are the
    most the extraction writes: zipfile stops each entry there)."""
    if len(entries) > limits.entries:
        raise BadInput(f"{path}: the FMU has {len(entries)} archive entries, more than the "
                       f"limit of {limits.entries}; if it is trusted, allow it with "
                       f"{ENTRIES_VARIABLE}={len(entries)} in the environment")
    size = sum(entry.file_size for entry in entries)
    if size > limits.size:
        needed = int(size / 1e6) + 1
        raise BadInput(f"{path}: the FMU unpacks to {size / 1e6:.6g} MB, more than the limit of "
                       f"{limits.size / 1e6:g} MB; if it is trusted, allow it with "
                       f"{SIZE_VARIABLE}={needed} in the environment")


def _digest(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _complete(target: Path, entries: list[zipfile.ZipInfo]) -> bool:
    """Whether ``target`` holds every file of the archive at its size (a cleaner of old
    temporary files may have taken some since)."""
    if not target.is_dir():
        return False
    for entry in entries:
        if entry.is_dir():
            continue
        try:
            if (target / entry.filename).stat().st_size != entry.file_size:
                return False
        except OSError:
            return False
    return True


def _extract(path: Path, archive: zipfile.ZipFile, entries, cache: Path, target: Path) -> None:
    staging = owned_folder(_STAGING, cache)
    try:
        archive.extractall(staging)
        if target.exists():  # incomplete: moved aside, then removed
            aside = owned_folder(_STAGING, cache)
            os.replace(target, aside / "old")
            shutil.rmtree(aside, ignore_errors=True)
        os.replace(staging, target)
    except BaseException as error:
        shutil.rmtree(staging, ignore_errors=True)
        if isinstance(error, Exception):
            raise BadInput(f"{path}: cannot extract the FMU ({error})") from None
        raise
    size = sum(entry.file_size for entry in entries)
    with contextlib.suppress(OSError), open(cache / LOG_FILE, "a") as log:
        log.write(f"{time.strftime('%Y-%m-%dT%H:%M:%S')} {target.name} {size} bytes "
                  f"{len(entries)} entries pid {os.getpid()} from {path.resolve()}\n")


@contextlib.contextmanager
def locked(folder: Path):
    """Hold the lock of an FMU's cache folder (``folder`` need not exist yet): one process at a
    time extracts it or builds a binary into it."""
    try:
        import fcntl
    except ImportError:  # no advisory locks: concurrent extractions still publish whole
        yield
        return
    with open(folder.parent / f"{folder.name}.lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
