"""The spec's ``Reader``: a table checked against its schema, bounds checked key by key, and
every mistake worded with the file, the table, the key and the key's line, so that a user can go
straight to what to fix.

A schema maps each key of a table to ``(type, required, default)``; the types are those TOML
gives (``NUMBER`` for an integer or a float).
"""

from __future__ import annotations

import difflib
import math
import re
from pathlib import Path

from cosim.common.files import shown
from cosim.errors import BadInput

NUMBER = (int, float)


class Reader:
    """Looks keys up and words errors with the file, the key and its line."""

    def __init__(self, path: Path, text: str):
        self.path = path
        self.lines = text.splitlines()

    def line_of(self, table: str, key: str | None = None) -> int | None:
        """The line of ``[table]``, or of ``key`` in it (also as a table ``[table.key]`` or a
        dotted key of the parent table); None where the text does not show it."""
        header = re.compile(r"^\s*\[+\s*([^\]]+?)\s*\]+")
        current = ""
        for number, line in enumerate(self.lines, start=1):
            match = header.match(line)
            if match:
                current = match.group(1).replace('"', "").replace(" ", "")
                if key is None and current == table:
                    return number
                continue
            if key is not None and current == table and re.match(
                rf'^\s*"?{re.escape(key)}"?\s*=', line
            ):
                return number
        if key is not None:  # the key may be a table of its own: [table.key]
            line = self.line_of(f"{table}.{key}")
            if line is not None:
                return line
        if key is not None and "." in table:  # a dotted key such as parameters.k = {...}
            parent, _, child = table.rpartition(".")
            return self.line_of(parent, child)
        return None

    def fail(self, table: str, key: str | None, message: str):
        """Raise the BadInput ``file: table.key (line N): message`` (``[table]`` for no key)."""
        where = f"[{table}]" if key is None else f"{table}.{key}"
        line = self.line_of(table, key)
        at = f" (line {line})" if line else ""
        raise BadInput(f"{shown(self.path)}: {where}{at}: {message}")

    def between(self, table: str, key: str, value, low, high, unit: str = "") -> None:
        """Refuse ``value`` outside [low, high], naming the bound it passes."""
        if not low <= value <= high:
            bound = f"at least {low:g}" if value < low else f"at most {high:g}"
            self.fail(table, key, f"must be {bound}{unit}, not {short(value)}")

    def at_least(self, table: str, key: str, value: int, minimum: int = 1) -> None:
        """Refuse a count ``value`` below ``minimum``."""
        if value < minimum:
            self.fail(table, key, f"must be at least {minimum}")

    def pair(self, table: str, key: str, bounds: list) -> tuple[float, float]:
        """The list ``bounds`` as (low, high) floats; it must hold two finite numbers (their
        order is the caller's to check)."""
        if len(bounds) != 2 or not all(
            isinstance(b, NUMBER) and not isinstance(b, bool) and finite(b) for b in bounds
        ):
            self.fail(table, key, f"must be [low, high], two finite numbers, not {bounds!r}")
        return float(bounds[0]), float(bounds[1])

    def table(self, raw, name: str, schema: dict) -> dict:
        """Check the table ``raw`` (called ``name`` in messages) against ``schema``: no unknown
        key, every required key given, every value of its type (a number finite); the values,
        with the defaults of the keys not given."""
        if not isinstance(raw, dict):
            self.fail(name, None, "must be a table")
        for key in raw:
            if key not in schema:
                self.fail(name, key, f"unknown key{_hint(key, schema)}")
        values = {}
        for key, (kind, required, default) in schema.items():
            if key not in raw:
                if required:
                    self.fail(name, None, f"missing required key {key!r}")
                values[key] = default
                continue
            values[key] = self._typed(name, key, raw[key], kind)
        return values

    def _typed(self, table: str, key: str, value, kind):
        """``value`` if it is of ``kind`` (a boolean is no number; a number must be finite)."""
        if isinstance(value, bool) and kind is not bool:
            self.fail(table, key, f"must be {_kind_name(kind)}, not a boolean")
        if not isinstance(value, kind):
            self.fail(table, key, f"must be {_kind_name(kind)}, not {value!r}")
        if kind == NUMBER and not finite(value):
            self.fail(table, key, f"must be a finite number, not {short(value)}")
        return value


def _hint(key: str, schema: dict) -> str:
    close = difflib.get_close_matches(key, list(schema), n=1)
    return f"; did you mean {close[0]!r}?" if close else f"; known keys: {', '.join(schema)}"


def _kind_name(kind) -> str:
    names = {str: "a string", int: "an integer", bool: "true or false", list: "a list",
             dict: "a table"}
    return "a number" if kind == NUMBER else names.get(kind, str(kind))


def finite(value) -> bool:
    """A finite number that converts to a double (an integer beyond 1.8e308 does not)."""
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def short(value) -> str:
    """A number as a message shows it: whole while short, in powers of ten beyond."""
    if isinstance(value, int) and abs(value) >= 10**12:
        return f"{'-' if value < 0 else ''}about 1e{len(str(abs(value))) - 1}"
    return f"{value:g}" if isinstance(value, float) else str(value)
