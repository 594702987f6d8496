"""A design's checkpoint: every finished optimizer start, written atomically as it ends, so an
interrupted design resumes with ``--resume`` where it stopped; kept only for the spec that
wrote it.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
from pathlib import Path

import numpy as np

from cosim.common.files import read_json, shown, write_atomically
from cosim.errors import BadInput
from cosim.robust.minimax import StartResult
from cosim.shapers.filter import Shaper
from cosim.spec.model import Spec


class Checkpoint:
    """The finished optimizer starts of a design, in a JSON file rewritten whole after each
    one, so that an interrupted design can resume where it stopped (``--resume``). Tied to the
    spec's text and the FMU's bytes: a checkpoint of anything else is refused."""

    def __init__(self, path: Path, spec: Spec, resume: bool):
        self.path = Path(path)
        self.spec = str(spec.path.resolve())
        self.digest = self.digest_of(spec)
        self.done: dict[str, dict] = {}
        if resume:
            self.done = self._read(spec)

    @staticmethod
    def digest_of(spec: Spec) -> str:
        """What ties a checkpoint to its design: the spec's text and the FMU's bytes."""
        digest = hashlib.sha256(spec.extra.get("text", "").encode())
        with open(spec.fmu, "rb") as stream:
            for block in iter(lambda: stream.read(2**20), b""):
                digest.update(block)
        return digest.hexdigest()

    def _read(self, spec: Spec) -> dict[str, dict]:
        """The finished starts of the checkpoint to resume from, each checked whole: one that
        is empty, incomplete, holds a non-finite number or does not fit the spec's filter (a
        hand-edited file: its digest still matches) is refused before any work."""
        where = f"--resume: {shown(self.path)}"
        if not self.path.is_file():
            raise BadInput(f"--resume: there is no checkpoint {shown(self.path)} to resume "
                           "from (none is written until a start has finished)")
        try:
            document = read_json(self.path, "checkpoint")
        except BadInput as error:
            raise BadInput(f"--resume: {error}") from None
        if not isinstance(document, dict) or not isinstance(document.get("starts"), dict):
            raise BadInput(f"{where} is not a checkpoint cosim wrote (no table of starts)")
        if document.get("digest") != self.digest:
            raise BadInput(f"{where} belongs to another spec or FMU (or this spec changed "
                           "since); start afresh without --resume")
        for key, entry in document["starts"].items():
            problem = _entry_problem(entry) or _misfit(entry, spec)
            if problem:
                raise BadInput(f"{where}: start {key!r} {problem}; start afresh without "
                               "--resume")
        return document["starts"]

    def get(self, key: str) -> StartResult | None:
        entry = self.done.get(key)
        if entry is None:
            return None
        return StartResult(entry["start"], Shaper(entry["amplitudes"], entry["times"],
                                                  entry["method"]),
                           entry["worst"], np.array(entry["costs"]), entry["success"],
                           entry["message"], entry["nit"], entry["nfev"], entry["runs"])

    def put(self, key: str, result: StartResult) -> None:
        self.done[key] = {
            "start": result.start, "method": result.shaper.method,
            "amplitudes": list(result.shaper.amplitudes), "times": list(result.shaper.times),
            "worst": result.worst if math.isfinite(result.worst) else None,
            "costs": [float(c) for c in result.costs], "success": result.success,
            "message": result.message, "nit": result.nit, "nfev": result.nfev,
            "runs": result.runs,
        }
        self.path.parent.mkdir(parents=True, exist_ok=True)
        write_atomically(self.path, json.dumps({"digest": self.digest, "spec": self.spec,
                                                "starts": self.done}))

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)


def _misfit(entry: dict, spec: Spec) -> str | None:
    """What makes the finished start ``entry`` no start of ``spec``'s design, or None: the
    method it names, the number of its impulses, their times and amplitudes against the spec's
    [design] and [filter]."""
    if entry["method"] not in spec.methods:
        return (f"is of the method {entry['method']!r}, which the spec's design.methods "
                f"({', '.join(spec.methods)}) does not ask for")
    count = len(entry["amplitudes"])
    if count != spec.impulses:
        return (f"has {count} impulses, but the spec's filter.impulses asks for "
                f"{spec.impulses}")
    slack = 1e-9 * spec.final_time
    if entry["times"][0] < -slack or entry["times"][-1] > spec.final_time + slack:
        return (f"has impulse times outside [0, {spec.final_time:g}] s, the spec's "
                "manoeuvre.final_time")
    low, high = spec.amplitude_bounds
    slack = 1e-6 * max(1.0, high - low)  # the optimizer keeps its bounds to its tolerance
    if any(not low - slack <= a <= high + slack for a in entry["amplitudes"]):
        return (f"has amplitudes outside the spec's filter.amplitude_bounds "
                f"[{low:g}, {high:g}]")
    return None


# What a finished start in a checkpoint holds: key -> the types its value may have.
_ENTRY = {"start": (str,), "method": (str,), "amplitudes": (list,), "times": (list,),
          "worst": (int, float, type(None)), "costs": (list,), "success": (bool,),
          "message": (str,), "nit": (int,), "nfev": (int,), "runs": (int,)}


def _entry_problem(entry) -> str | None:
    """What makes ``entry`` no finished start of Checkpoint.put, or None."""
    if not isinstance(entry, dict) or not entry:
        return "is empty" if entry in ({}, None, []) else "is not a table"
    for key, kinds in _ENTRY.items():
        if key not in entry:
            return f"lacks {key!r}"
        value = entry[key]
        if not isinstance(value, kinds) or (isinstance(value, bool) and bool not in kinds):
            return f"has a {key!r} of the wrong kind ({type(value).__name__})"
    numbers = entry["amplitudes"] + entry["times"] + entry["costs"]
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool)
               and abs(v) <= sys.float_info.max for v in numbers):
        return "holds amplitudes, times or costs that are not finite numbers"
    try:
        Shaper(entry["amplitudes"], entry["times"], entry["method"])
    except BadInput as error:
        return f"holds {error}"
    return None
