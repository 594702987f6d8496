"""The user's files: read whole within a size cap, or refused in one line; written whole or not
at all; paths that cosim can name in its messages and write into its results."""

from __future__ import annotations

import contextlib
import errno
import json
import os
import stat
import tempfile
from pathlib import Path

from cosim.errors import BadInput, SimulationFailed

# Spec, shaper and table files are a few kilobytes; a results file or a checkpoint grows with
# the samples and starts (the validation samples' rows), and stays far below its cap.
TEXT_LIMIT = 16 * 2**20
DOCUMENT_LIMIT = 256 * 2**20


def shown(path: str | os.PathLike) -> str:
    """``path`` as a message can print it: bytes that are not UTF-8 shown as \\x escapes."""
    return os.fsencode(path).decode("utf-8", "backslashreplace")


def is_utf8(path: str | os.PathLike) -> bool:
    try:
        os.fsencode(path).decode("utf-8")
    except UnicodeDecodeError:
        return False
    return True


def read_text(path: str | os.PathLike, what: str, limit: int = TEXT_LIMIT) -> str:
    """The text of the ``what`` file ``path`` (e.g. "spec", "shaper"), UTF-8, at most ``limit``
    bytes. A folder, a device such as /dev/zero, a FIFO, a file too large, unreadable or not
    UTF-8 is a BadInput naming the file, found before reading more than ``limit`` bytes (a FIFO
    is opened without waiting for a writer)."""
    name = shown(path)
    try:
        descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise BadInput(f"{name}: {what} file not found") from None
    except IsADirectoryError:
        raise BadInput(f"{name}: is a folder, not a {what} file") from None
    except PermissionError:
        raise BadInput(f"{name}: cannot read the {what} file (permission denied)") from None
    except OSError as error:
        if error.errno == errno.ELOOP:
            raise BadInput(f"{name}: is a loop of symbolic links, not a {what} file; point the "
                           "link at the file itself") from None
        raise BadInput(f"{name}: cannot open the {what} file ({error.strerror})") from None
    mode = os.fstat(descriptor).st_mode
    if not stat.S_ISREG(mode):
        os.close(descriptor)
        if stat.S_ISDIR(mode):
            raise BadInput(f"{name}: is a folder, not a {what} file")
        raise BadInput(f"{name}: is not a regular file (a device, FIFO or socket), so it "
                       f"cannot be a {what} file")
    os.set_blocking(descriptor, True)
    with os.fdopen(descriptor, "rb") as stream:
        try:
            data = stream.read(limit + 1)
        except OSError as error:
            raise BadInput(f"{name}: cannot read the {what} file ({error.strerror})") from None
    if len(data) > limit:
        raise BadInput(f"{name}: larger than {limit // 2**20} MiB, too large for a {what} file")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise BadInput(f"{name}: the {what} file is not UTF-8 text (byte {error.start})") from None


def read_json(path: str | os.PathLike, what: str, limit: int = DOCUMENT_LIMIT):
    """The JSON value in the ``what`` file ``path``, read as ``read_text`` reads; NaN and
    Infinity, which Python's json takes and JSON does not, are refused like any bad JSON."""
    def constant(name):
        raise ValueError(f"{name} is not a number JSON allows")

    text = read_text(path, what, limit)
    try:
        return json.loads(text, parse_constant=constant)
    except RecursionError:
        raise BadInput(f"{shown(path)}: not a {what} file cosim wrote (its arrays or objects "
                       "are nested too deeply to read)") from None
    except ValueError as error:
        reason = str(error).splitlines()[0] if str(error) else "empty"
        raise BadInput(f"{shown(path)}: not a {what} file cosim wrote ({reason})") from None


def check_writable_folder(folder: str | os.PathLike, what: str) -> None:
    """Refuse, before any work, an output folder that cosim could not write into: its nearest
    existing ancestor must be a folder where a file can be made (this catches read-only mounts,
    /proc and /sys, and missing permissions, for root too). ``what`` starts the message."""
    folder = Path(folder)
    if not is_utf8(os.path.abspath(folder)):
        raise BadInput(f"{what}: the path {shown(os.path.abspath(folder))} is not UTF-8; cosim "
                       "names its files in what it writes, so choose a folder whose path is")
    existing = folder
    while not existing.exists() and existing != existing.parent:
        if existing.is_symlink():  # dangling, or a loop: nothing could be made there
            raise BadInput(f"{what}: {shown(existing)} is a symbolic link to "
                           f"{shown(os.readlink(existing))}, which does not exist (or loops); "
                           "make its target, or choose another folder")
        existing = existing.parent
    if not existing.is_dir():
        raise BadInput(f"{what}: {shown(existing)} is not a folder")
    try:
        handle, probe = tempfile.mkstemp(dir=existing, prefix=".cosim-probe-")
    except OSError as error:
        reason = ("a read-only file system" if error.errno == errno.EROFS
                  else error.strerror or str(error))
        raise BadInput(f"{what}: cannot write in {shown(existing)} ({reason})") from None
    os.close(handle)
    os.unlink(probe)


def write_atomically(path: str | os.PathLike, text: str | bytes) -> None:
    """Write a file whole: into a temporary file in the same folder, then rename it into place.
    A write that fails (a full disk, a quota, a folder removed meanwhile) leaves the file as it
    was and is a SimulationFailed naming it (the run was valid; its output could not be kept)."""
    path = Path(path)
    data = text.encode("utf-8") if isinstance(text, str) else text
    try:
        handle, temporary = tempfile.mkstemp(dir=path.parent or ".", prefix=f".{path.name}.",
                                             suffix=".tmp")
    except OSError as error:
        raise write_failure(path, error) from None
    try:
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
        os.chmod(temporary, 0o666 & ~_umask())  # mkstemp makes it owner-only; files are documents
        os.replace(temporary, path)
    except BaseException as error:
        Path(temporary).unlink(missing_ok=True)
        if isinstance(error, OSError):
            raise write_failure(path, error) from None
        raise


def write_failure(path: str | os.PathLike, error: OSError) -> SimulationFailed:
    """The one line for a file that could not be written: which file, and why in words."""
    if error.errno in (errno.ENOSPC, errno.EDQUOT):
        reason = ("the disk is full" if error.errno == errno.ENOSPC else
                  "the disk quota is used up")
        return SimulationFailed(f"cannot write {shown(path)}: {reason} ({error.strerror}); "
                                "free some space, or choose another folder")
    return SimulationFailed(f"cannot write {shown(path)} ({error.strerror or error})")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


LOCK_FILE = ".cosim.lock"


class FolderLock:
    """An advisory lock on an output folder, held while one command writes into it: a second
    command that asks for the same folder is refused at once, naming the first one's pid.

    The lock is ``flock`` on the file ``.cosim.lock`` in the folder, so the kernel releases it
    however its holder ends (SIGKILL included): a lock file left by a dead process is taken over
    as if it were not there. The holder removes the file when it releases the lock. The folder is
    made (with its missing parents) if need be; folders made for the lock are removed again on
    release if nothing else was written into them."""

    def __init__(self, folder: str | os.PathLike, what: str):
        self.folder = Path(folder)
        self.what = what
        self.path = self.folder / LOCK_FILE
        self.made: list[Path] = []
        self.stream = None

    def __enter__(self) -> FolderLock:
        self.made = _make_folders(self.folder, self.what)
        try:
            import fcntl
        except ImportError:  # no advisory locks on this system: nothing to hold
            return self
        try:
            while True:
                stream = open(self.path, "a+")
                try:
                    fcntl.flock(stream, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    stream.seek(0)
                    holder = stream.read().strip()[:20] or "unknown"
                    stream.close()
                    raise BadInput(f"{self.what}: another cosim command (pid {holder}) is "
                                   "writing into this folder; wait for it to end, or choose "
                                   "another folder") from None
                # the previous holder may have removed the file between our open and our lock
                if _same_file(stream, self.path):
                    break
                stream.close()
            stream.seek(0)
            stream.truncate()
            stream.write(f"{os.getpid()}\n")
            stream.flush()
        except OSError as error:
            self._remove_made()
            raise BadInput(f"{self.what}: cannot make the lock file {shown(self.path)} "
                           f"({error.strerror or error})") from None
        except BaseException:
            self._remove_made()
            raise
        self.stream = stream
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    def release(self) -> None:
        if self.stream is not None:
            with contextlib.suppress(OSError):
                self.path.unlink()  # removed while held: no one can lock a stale file
            self.stream.close()
            self.stream = None
        self._remove_made()

    def _remove_made(self) -> None:
        for folder in self.made:  # deepest first; only those still empty
            with contextlib.suppress(OSError):
                folder.rmdir()
        self.made = []


def _same_file(stream, path: Path) -> bool:
    try:
        info = path.stat()
    except OSError:
        return False
    mine = os.fstat(stream.fileno())
    return (info.st_dev, info.st_ino) == (mine.st_dev, mine.st_ino)


def _make_folders(folder: Path, what: str) -> list[Path]:
    """Make ``folder`` and its missing parents; the folders made, deepest first."""
    missing = []
    current = folder
    while not current.is_dir() and current != current.parent:
        missing.append(current)
        current = current.parent
    for made in reversed(missing):
        try:
            made.mkdir()
        except FileExistsError:
            if not made.is_dir():
                raise BadInput(f"{what}: {shown(made)} exists and is not a folder") from None
        except OSError as error:
            for undo in reversed(missing[missing.index(made) + 1:]):
                with contextlib.suppress(OSError):
                    undo.rmdir()
            raise BadInput(f"{what}: cannot make the folder {shown(made)} "
                           f"({error.strerror or error})") from None
    return missing


# Where Python's tempfile looks for a temporary folder, before it gives up and takes the
# working folder (which cosim never wants: FMUs would be unpacked beside the user's files).
_TEMPORARY_VARIABLES = ("TMPDIR", "TEMP", "TMP")
_TEMPORARY_FOLDERS = ("/tmp", "/var/tmp", "/usr/tmp")


def temporary_folder() -> Path:
    """The temporary folder cosim may use: the one Python's tempfile chooses, but never the
    working folder that tempfile falls back to when no temporary folder (TMPDIR, TEMP, TMP,
    /tmp, /var/tmp) can be written. BadInput saying to set TMPDIR otherwise."""
    advice = "set TMPDIR to a writable folder"
    try:
        chosen = os.path.realpath(tempfile.gettempdir())
    except FileNotFoundError:
        raise BadInput(f"no usable temporary folder (none of $TMPDIR, /tmp, /var/tmp can be "
                       f"written); {advice}") from None
    allowed = [os.environ.get(name) for name in _TEMPORARY_VARIABLES] + list(_TEMPORARY_FOLDERS)
    if (chosen == os.path.realpath(os.getcwd())
            and chosen not in {os.path.realpath(folder) for folder in allowed if folder}):
        raise BadInput(f"no usable temporary folder (none of $TMPDIR, /tmp, /var/tmp can be "
                       f"written, and cosim does not use the working folder {shown(chosen)} "
                       f"instead); {advice}")
    return Path(chosen)
