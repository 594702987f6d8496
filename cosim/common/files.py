"""The user's files: read whole within a size cap, or refused in one line; written whole or not
at all; paths that cosim can name in its messages and write into its results."""

from __future__ import annotations

import errno
import json
import os
import stat
import tempfile
from pathlib import Path

from cosim.errors import BadInput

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

    try:
        return json.loads(read_text(path, what, limit), parse_constant=constant)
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
    """Write a file whole: into a temporary file in the same folder, then rename it into place."""
    path = Path(path)
    data = text.encode("utf-8") if isinstance(text, str) else text
    handle, temporary = tempfile.mkstemp(dir=path.parent or ".", prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
        os.chmod(temporary, 0o666 & ~_umask())  # mkstemp makes it owner-only; files are documents
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
