"""What ends with the process that owns it: worker processes that die with their parent, and
temporary folders named after their owner's pid, removed by a later run once the owner is dead
(a run killed with SIGKILL cannot remove its own).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path

__all__ = ["owned_folder", "remove_orphaned", "tie_to_parent"]

PARENT_POLL = 0.5  # seconds between a worker's looks at whether its parent still lives
_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def tie_to_parent(parent: int, signal_on_death: bool = True) -> None:
    """End this process when the process ``parent`` ends, however it ends (SIGKILL included).

    On Linux the kernel sends SIGKILL at the parent's death (prctl's PR_SET_PDEATHSIG; it
    follows the thread that started this process, so a caller on another thread than the main
    one passes ``signal_on_death=False``); everywhere a daemon thread also watches the parent's
    pid, which changes when this process is handed to another parent."""
    if signal_on_death and sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent:  # the parent died before the signal was asked for
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL)
        os._exit(1)

    threading.Thread(target=watch, name="cosim-parent-watch", daemon=True).start()


def owned_folder(prefix: str, parent: Path | None = None) -> Path:
    """A new private folder ``<prefix><pid>-<random>`` in ``parent`` (default: the temporary
    folder), its name saying which process owns it."""
    return Path(tempfile.mkdtemp(prefix=f"{prefix}{os.getpid()}-", dir=parent))


def remove_orphaned(prefix: str, parent: Path | None = None) -> list[Path]:
    """Remove this user's folders ``<prefix><pid>-*`` in ``parent`` (default: the temporary
    folder) whose owning process is dead; return them. Folders of live processes, of other
    users, or not named so are left alone."""
    parent = Path(parent or tempfile.gettempdir())
    removed = []
    try:
        candidates = list(parent.glob(f"{prefix}*"))
    except OSError:
        return removed
    for path in candidates:
        pid = _owner(path.name[len(prefix):])
        if pid is None or pid == os.getpid() or _alive(pid):
            continue
        try:
            info = path.lstat()
        except OSError:
            continue
        if not path.is_dir() or path.is_symlink() or info.st_uid != _uid():
            continue
        shutil.rmtree(path, ignore_errors=True)
        removed.append(path)
    return removed


def _owner(rest: str) -> int | None:
    head = rest.split("-", 1)[0]
    return int(head) if head.isdigit() and "-" in rest else None


def _uid() -> int:
    return os.getuid() if hasattr(os, "getuid") else 0


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's process
    except OSError:
        return True  # cannot tell: keep its folders
    try:  # a zombie has ended; only its entry in the process table is left
        stat = Path(f"/proc/{pid}/stat").read_text()
        return stat.rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True
