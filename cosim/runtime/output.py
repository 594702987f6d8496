"""A worker's own output, kept away from cosim's: what an FMU writes to the standard output or
error (from C, so at the level of the file descriptors) goes into a file of the worker's own,
trimmed to its last few KiB whenever it grows past KEEP_BYTES. The file outlives a crash, so the
messages that name a failing sample can quote the FMU's last lines, while cosim's own output
(``--json`` on stdout, one line on stderr) stays clean.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time
from pathlib import Path

__all__ = ["TAIL_BYTES", "capture_output", "last_lines", "read_tail"]

TAIL_BYTES = 4096  # how much of a worker's latest output is kept
KEEP_BYTES = 256 * 1024  # the output file is cut back to its tail past this size
TRIM_PERIOD = 0.1  # seconds between looks at the file's size
TAIL_LINES = 2  # lines of it a message quotes
LINE_WIDTH = 160  # characters of each quoted line


class OutputTail:
    """This process's descriptors 1 and 2, pointed at the file ``path``."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_APPEND, 0o600)

    def trim(self) -> None:
        """Cut the file back to its last TAIL_BYTES once it is past KEEP_BYTES (what the FMU
        writes meanwhile may be lost: the tail is a diagnosis, not a record)."""
        size = os.fstat(self.fd).st_size
        if size > KEEP_BYTES:
            tail = _last_bytes(self.path)
            os.ftruncate(self.fd, 0)
            os.write(self.fd, tail)

    def lines(self) -> str:
        """The last lines written so far, C's buffered output flushed first."""
        _flush_c_streams()
        return read_tail(self.path)


CAPTURED: OutputTail | None = None  # this worker's, once capture_output ran


def capture_output(path: Path) -> OutputTail:
    """Point this process's descriptors 1 and 2 at the file ``path``, kept to its tail by a
    thread; Python's own ``sys.stderr`` keeps the original standard error, so that cosim's
    warnings from a worker still reach the user. Idempotent."""
    global CAPTURED
    if CAPTURED is not None:
        return CAPTURED
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError, AttributeError):
            stream.flush()
    tail = OutputTail(path)
    with contextlib.suppress(OSError):
        original = os.dup(2)
        sys.stderr = open(original, "w", buffering=1, encoding="utf-8",
                          errors="backslashreplace")
    os.dup2(tail.fd, 1)
    os.dup2(tail.fd, 2)

    def keep_trimmed() -> None:
        while True:
            time.sleep(TRIM_PERIOD)
            with contextlib.suppress(OSError):
                tail.trim()

    threading.Thread(target=keep_trimmed, name="cosim-output", daemon=True).start()
    CAPTURED = tail
    return tail


def _flush_c_streams() -> None:
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL(None).fflush(None)


def _last_bytes(path: Path) -> bytes:
    with open(path, "rb") as stream:
        stream.seek(0, os.SEEK_END)
        stream.seek(max(0, stream.tell() - TAIL_BYTES))
        return stream.read(TAIL_BYTES)


def read_tail(path: Path) -> str:
    """The last lines of a worker's output file (also after the worker died), or ""."""
    try:
        return last_lines(_last_bytes(Path(path)))
    except OSError:
        return ""


def last_lines(data: bytes) -> str:
    """The last TAIL_LINES non-empty lines of ``data``, each cut to LINE_WIDTH characters, on
    one line (joined by " / "); "" when there are none."""
    text = data.decode("utf-8", errors="replace")
    lines = [" ".join(line.split()) for line in text.splitlines()]
    lines = [line if len(line) <= LINE_WIDTH else line[:LINE_WIDTH - 3] + "..."
             for line in lines if line]
    return " / ".join(lines[-TAIL_LINES:])
