"""Pieces every command shares: parsing ``--set NAME=VALUE`` and checking output paths."""

from __future__ import annotations

import math
from pathlib import Path

import click

from cosim.common.arrays import parse_number, parse_value
from cosim.common.files import check_writable_folder, shown
from cosim.errors import BadInput


def parse_assignments(assignments) -> dict[str, float]:
    """``["k=0.6", "kp=5", "A=[[0,1],[-4,-0.1]]", "A[2,1]=-4"]`` -> ``{"k": 0.6, "kp": 5.0,
    "A": ArrayValue(...), "A[2,1]": -4.0}``: a number, or a whole array as TOML writes it;
    BadInput for anything else."""
    values: dict[str, float] = {}
    for text in assignments:
        name, equals, value = text.partition("=")
        name, value = name.strip(), value.strip()
        if not equals or not name:
            raise BadInput(f"--set expects NAME=VALUE, not {text!r}")
        values[name] = parse_value(value, f"--set {name}")
    return values


class FiniteFloat(click.ParamType):
    """A float option that refuses nan and inf (click's float takes both)."""

    name = "number"

    def convert(self, value, param, ctx):
        if isinstance(value, float) and math.isfinite(value):
            return value
        where = max(param.opts, key=len) if param is not None and param.opts else "the value"
        return parse_number(str(value), where)


FINITE = FiniteFloat()


def output_path(path: str | None, suffixes: tuple[str, ...] = ()) -> Path | None:
    """Check before any work that ``path`` can be written: its folder exists and takes new
    files (not /proc, not a read-only mount), it is not a folder itself, its suffix fits."""
    if path is None:
        return None
    path = Path(path)
    if suffixes and path.suffix.lower() not in suffixes:
        raise BadInput(f"{shown(path)}: expected a file ending in {' or '.join(suffixes)}")
    if not path.parent.is_dir():
        raise BadInput(f"{shown(path)}: the folder {shown(path.parent)} does not exist")
    if path.is_dir():
        raise BadInput(f"{shown(path)}: is a folder, not a file")
    check_writable_folder(path.parent, shown(path))
    return path
