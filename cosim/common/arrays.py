"""Array values of parameters (FMI 3 arrays): a whole array as a nested list of numbers, from a
TOML array in ``[parameters]`` or ``--set A=[[0,1],[-4,-0.1]]`` on the command line.

An ``ArrayValue`` is a nested tuple of floats: hashable (a sample's parameters are keys), written
to JSON as nested lists, and formatted like a number is, element by element
(``f"{value:g}"`` gives ``[[0, 1], [-4, -0.1]]``), so messages and reports show it as written.
"""

from __future__ import annotations

import math
import tomllib

from cosim.errors import BadInput

__all__ = ["ArrayValue", "array_value", "parse_number", "parse_value"]


class ArrayValue(tuple):
    """A rectangular nested tuple of finite floats."""

    def __format__(self, spec: str) -> str:
        return "[" + ", ".join(format(v, spec or "g") for v in self) + "]"

    def __str__(self) -> str:
        return format(self, "g")

    @property
    def shape(self) -> tuple[int, ...]:
        inner = self[0].shape if self and isinstance(self[0], ArrayValue) else ()
        return (len(self), *inner)


def array_value(value, where: str) -> ArrayValue:
    """``value`` (a list of numbers, or of such lists, equally long, nested as deep) as an
    ArrayValue; BadInput naming ``where`` for anything else."""

    def convert(item):
        if isinstance(item, (list, tuple)):
            if not item:
                raise BadInput(f"{where}: an array must not be empty")
            parts = [convert(v) for v in item]
            shapes = {p.shape if isinstance(p, ArrayValue) else () for p in parts}
            if len(shapes) != 1:
                raise BadInput(f"{where}: the rows of an array must be equally long and nested "
                               "equally deep (a matrix is a list of rows of numbers)")
            return ArrayValue(parts)
        if isinstance(item, bool) or not isinstance(item, (int, float)):
            raise BadInput(f"{where}: an array holds numbers only, not {item!r}")
        if not math.isfinite(item):
            raise BadInput(f"{where}: every value must be finite, not {item!r}")
        return float(item)

    if not isinstance(value, (list, tuple)):
        raise BadInput(f"{where}: expected an array such as [1, 2] or [[0, 1], [-4, -0.1]]")
    return convert(value)


def parse_number(text: str, where: str) -> float:
    """A finite number from text such as a command line's; ``where`` starts the message
    otherwise."""
    try:
        number = float(text)
    except ValueError:
        raise BadInput(f"{where}: {text.strip()!r} is not a number") from None
    if not math.isfinite(number):
        raise BadInput(f"{where}: the value must be finite, not {text.strip()!r}")
    return number


def parse_value(text: str, where: str) -> float | ArrayValue:
    """A number, or an array written as TOML writes it (``[[0, 1], [-4, -0.1]]``), from text
    such as a command line's; BadInput naming ``where`` otherwise."""
    stripped = text.strip()
    if not stripped.startswith("["):
        return parse_number(stripped, where)
    try:
        value = tomllib.loads(f"value = {stripped}")["value"]
    except tomllib.TOMLDecodeError:
        raise BadInput(f"{where}: {stripped!r} is not an array of numbers (write it as TOML "
                       "does: [1, 2] or [[0, 1], [-4, -0.1]])") from None
    return array_value(value, where)
