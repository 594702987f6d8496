"""cosim's compiled closed loop (cosim/control/csrc/closedloop.c), built at first use with the system's C
compiler into a cache folder and loaded with ctypes.

The library is named by the hash of its source and the platform, so a changed source builds
anew and a built one is reused by every process; each build writes a private file and renames it
into place, so concurrent workers never load half a library. Where no compiler is found, or the
build fails, ``library()`` returns None with the reason in ``unavailable()``: cosim.control.loop
then runs the same loop in Python (about a hundred times slower, and says so once).
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

SOURCE = Path(__file__).with_name("csrc") / "closedloop.c"
_REASON: list[str] = []


class Loop(ctypes.Structure):
    """The C ``Loop`` of closedloop.c, field for field."""

    _fields_ = [
        ("component", ctypes.c_void_p),
        ("set_time", ctypes.c_void_p),
        ("set_states", ctypes.c_void_p),
        ("get_derivatives", ctypes.c_void_p),
        ("set_real", ctypes.c_void_p),
        ("get_real", ctypes.c_void_p),
        ("completed_step", ctypes.c_void_p),
        ("do_step", ctypes.c_void_p),
        ("call_completed", ctypes.c_int),
        ("nx", ctypes.c_int),
        ("actuator_vr", ctypes.c_uint),
        ("position_vr", ctypes.c_uint),
        ("velocity_vr", ctypes.c_uint),
        ("position_index", ctypes.c_int),
        ("velocity_index", ctypes.c_int),
        ("pid", ctypes.c_int),
        ("filtered", ctypes.c_int),
        ("plain", ctypes.c_int),
        ("kp", ctypes.c_double),
        ("kd", ctypes.c_double),
        ("ki", ctypes.c_double),
        ("limit", ctypes.c_double),
        ("tau", ctypes.c_double),
        ("rtol", ctypes.c_double),
        ("h", ctypes.c_double),
        ("max_steps", ctypes.c_long),
        ("time", ctypes.c_double),
        ("peak", ctypes.c_double),
        ("saturated", ctypes.c_double),
        ("steps", ctypes.c_long),
        ("rejected", ctypes.c_long),
        ("evaluations", ctypes.c_long),
        ("message", ctypes.c_char * 256),
        ("coupling", ctypes.c_int),
        ("get_state", ctypes.c_void_p),
        ("set_state", ctypes.c_void_p),
        ("free_state", ctypes.c_void_p),
        ("set_input_derivatives", ctypes.c_void_p),
        ("get_output_derivatives", ctypes.c_void_p),
        ("has_last", ctypes.c_int),
        ("last_p", ctypes.c_double),
        ("last_v", ctypes.c_double),
        ("last_h", ctypes.c_double),
    ]


# return codes of cosim_me_run / cosim_cs_run
OK, FMI_ERROR, INTEGRATOR, EVENT = 0, 1, 2, 3
# Loop.coupling: the Co-Simulation couplings of cosim_cs_run, by cosim.control.loop's names
COUPLINGS = {"held": 0, "extrapolated": 1, "interpolated": 2}


def run_model_exchange(lib, fmu, loop, points, levels, x, nx: int) -> int:
    """``cosim_me_run`` of ``loop`` through ``points`` at ``levels`` (ctypes arrays) from the
    states ``x``: at a step event the FMU handles it, its first ``nx`` states are read back and
    the run resumes. The final status (OK or an error, the message in ``loop.message``)."""
    done = ctypes.c_int(0)
    while True:
        status = lib.cosim_me_run(ctypes.byref(loop), len(points), points, levels, x, None,
                                  ctypes.byref(done))
        if status != EVENT:
            return status
        fmu.handle_event()  # a step event: the FMU may reinitialize its states
        x[:nx] = list(fmu.continuous_states())
        loop.h = 0.0


def _cache_folder() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "cosim" / "native"


def _compiler() -> str | None:
    for candidate in (os.environ.get("CC", ""), "cc", "gcc", "clang"):
        if candidate and shutil.which(candidate.split()[0]):
            return candidate
    return None


def _build(target: Path) -> str | None:
    """Compile SOURCE into ``target``; None on success, else why not."""
    compiler = _compiler()
    if compiler is None:
        return "no C compiler found (cc, gcc or clang; or set CC)"
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent) as folder:
        built = Path(folder) / target.name
        command = [*compiler.split(), "-O2", "-shared", "-fPIC", "-o", str(built), str(SOURCE), "-lm"]
        if sys.platform == "darwin":
            command.insert(1, "-undefined")
            command.insert(2, "dynamic_lookup")
        try:
            done = subprocess.run(command, capture_output=True, text=True, timeout=120)
        except (OSError, subprocess.TimeoutExpired) as error:
            return f"{compiler} failed to run ({error})"
        if done.returncode != 0:
            lines = [line for line in (done.stderr or done.stdout).splitlines() if line.strip()]
            return f"{compiler} failed: {lines[0] if lines else 'no output'}"
        os.replace(built, target)
    return None


@functools.cache
def library() -> ctypes.CDLL | None:
    """The loaded closed-loop library, built first where needed; None where it cannot be."""
    if os.environ.get("COSIM_NATIVE", "1") == "0":
        _REASON.append("COSIM_NATIVE=0 in the environment")
        return None
    source = SOURCE.read_bytes()
    digest = hashlib.sha256(source + platform.machine().encode() + sys.platform.encode())
    suffix = ".dll" if sys.platform == "win32" else ".so"
    target = _cache_folder() / f"closedloop-{digest.hexdigest()[:16]}{suffix}"
    if not target.is_file():
        try:
            problem = _build(target)
        except OSError as error:
            problem = f"cannot write the cache folder {target.parent} ({error})"
        if problem:
            _REASON.append(problem)
            return None
    try:
        lib = ctypes.CDLL(str(target))
    except OSError as error:
        _REASON.append(f"cannot load {target} ({error})")
        return None
    pointer = ctypes.POINTER
    double_p, int_p = pointer(ctypes.c_double), pointer(ctypes.c_int)
    lib.cosim_me_run.argtypes = [pointer(Loop), ctypes.c_int, double_p, double_p, double_p,
                                 double_p, int_p]
    lib.cosim_cs_run.argtypes = [pointer(Loop), ctypes.c_int, double_p, double_p, ctypes.c_double,
                                 double_p, double_p, int_p]
    lib.cosim_rhs.argtypes = [pointer(Loop), ctypes.c_double, ctypes.c_double, double_p, double_p,
                              double_p]
    lib.cosim_read.argtypes = [pointer(Loop), ctypes.c_double, double_p,
                               pointer(ctypes.c_uint), ctypes.c_int, double_p]
    for function in (lib.cosim_me_run, lib.cosim_cs_run, lib.cosim_rhs, lib.cosim_read):
        function.restype = ctypes.c_int
    return lib


def unavailable() -> str:
    """Why ``library()`` returned None (empty while it has not)."""
    return _REASON[-1] if _REASON else ""
