"""Expressions over a plant's variables: the spec's ``performance`` and ``output``.

A spec may name one FMU variable (``performance = "F"``) or combine several with the reference at
the final time, ``r``: ``performance = "0.5*sqrt(tip_vel**2 + (tip_pos - r)**2)"``. The grammar is
small on purpose: numbers, variable names, ``+ - * / **``, parentheses, and the functions
``sqrt abs exp sin cos``. The text is parsed with Python's ``ast`` and every node is checked
against that whitelist; nothing is ever passed to ``eval``.

Variable names may carry dots and integer subscripts as FMU names do (``body.x``, ``q[2]``).

No I/O; evaluation works elementwise on NumPy arrays of any shape.
"""

from __future__ import annotations

import ast
import difflib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from cosim.errors import BadInput

__all__ = ["REFERENCE", "FUNCTIONS", "Expression", "ExpressionError", "parse_expression"]

REFERENCE = "r"  # the reference at the final time (the sum of the shaper's amplitudes times the move)

FUNCTIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "sqrt": np.sqrt, "abs": np.abs, "exp": np.exp, "sin": np.sin, "cos": np.cos,
}

_BINARY = {ast.Add: np.add, ast.Sub: np.subtract, ast.Mult: np.multiply, ast.Div: np.divide,
           ast.Pow: np.power}
_UNARY = {ast.USub: np.negative, ast.UAdd: np.positive}

# Longer texts are no spec's business and would only make the parser work.
MAX_LENGTH = 2000


class ExpressionError(BadInput):
    """An expression that cannot be parsed or names something unknown (exit status 2)."""


@dataclass(frozen=True)
class Expression:
    """A parsed expression.

    - ``text``: as written;
    - ``names``: the variables it reads, in order of first appearance (``r`` among them if used);
    - ``variable``: the one variable it is, when it is a bare name, else None.
    """

    text: str
    names: tuple[str, ...]
    variable: str | None
    _tree: ast.AST | None = None

    @property
    def plant_names(self) -> tuple[str, ...]:
        """The names the plant must supply: ``names`` without the reference ``r``."""
        return tuple(n for n in self.names if n != REFERENCE)

    def evaluate(self, values: Mapping[str, np.ndarray] | Callable[[str], np.ndarray]):
        """The expression's value, elementwise over arrays.

        ``values`` maps each of ``names`` to a number or an array (arrays broadcast); it may be a
        mapping or a function of the name. Floating-point faults (a negative sqrt, a division by
        zero) give nan or inf as NumPy does, never an exception."""
        look = values.__getitem__ if isinstance(values, Mapping) else values
        if self.variable is not None:
            return np.asarray(look(self.variable), dtype=float)
        with np.errstate(all="ignore"):
            return np.asarray(_evaluate(self._tree, look), dtype=float)

    def check_names(self, known: Iterable[str], what: str = "the plant's variables") -> None:
        """Raise ExpressionError for the first name that is neither in ``known`` nor ``r``,
        with the closest known names as a hint."""
        known = set(known)
        for name in self.names:
            if name == REFERENCE or name in known:
                continue
            close = difflib.get_close_matches(name, sorted(known), n=3)
            hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
            where = f" (in {self.text!r})" if self.variable is None else ""
            raise ExpressionError(f"no variable {name!r}{where} among {what}{hint}")

    def __str__(self) -> str:
        return self.text


def parse_expression(text: str) -> Expression:
    """Parse ``text`` into an Expression; raise ExpressionError with a one-line reason."""
    if not isinstance(text, str):
        raise ExpressionError(f"must be a string, not {text!r}")
    stripped = text.strip()
    if not stripped:
        raise ExpressionError("is empty; name a variable or write an expression")
    if len(stripped) > MAX_LENGTH:
        raise ExpressionError(f"is longer than {MAX_LENGTH} characters")
    try:
        tree = ast.parse(stripped, mode="eval").body
    except SyntaxError as error:
        at = f" at column {error.offset}" if error.offset else ""
        raise ExpressionError(f"{stripped!r} is not a valid expression{at}") from None
    except (ValueError, RecursionError, MemoryError):
        raise ExpressionError(f"{stripped!r} is not a valid expression") from None
    names: list[str] = []
    try:
        _check(tree, names, stripped)
    except RecursionError:
        raise ExpressionError(f"{stripped!r} is nested too deeply") from None
    variable = names[0] if _name_of(tree) is not None else None
    return Expression(text, tuple(dict.fromkeys(names)), variable, None if variable else tree)


def _name_of(node: ast.AST) -> str | None:
    """The variable name a Name, dotted Attribute chain or constant Subscript spells, or None."""
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        base = _name_of(node.value)
        return None if base is None else f"{base}.{node.attr}"
    if isinstance(node, ast.Subscript):
        base = _name_of(node.value)
        index = node.slice
        if base is not None and isinstance(index, ast.Constant) and type(index.value) is int:
            return f"{base}[{index.value}]"
        if base is not None and isinstance(index, ast.Tuple) and all(
            isinstance(e, ast.Constant) and type(e.value) is int for e in index.elts
        ):
            return f"{base}[{','.join(str(e.value) for e in index.elts)}]"
    return None


def _check(node: ast.AST, names: list[str], text: str) -> None:
    name = _name_of(node)
    if name is not None:
        if name in FUNCTIONS:
            raise ExpressionError(f"{text!r}: {name} is a function; call it as {name}(...)")
        names.append(name)
        return
    if isinstance(node, ast.Constant):
        if type(node.value) not in (int, float):
            raise ExpressionError(f"{text!r}: only numbers may appear as constants, not "
                                  f"{node.value!r}")
        return
    if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
        _check(node.left, names, text)
        _check(node.right, names, text)
        return
    if isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
        _check(node.operand, names, text)
        return
    if isinstance(node, ast.Call):
        function = node.func.id if isinstance(node.func, ast.Name) else None
        if function not in FUNCTIONS:
            shown = ast.unparse(node.func)
            close = difflib.get_close_matches(shown, list(FUNCTIONS), n=1)
            hint = f"; did you mean {close[0]}?" if close else ""
            raise ExpressionError(f"{text!r}: unknown function {shown}{hint} (known: "
                                  f"{', '.join(FUNCTIONS)})")
        if len(node.args) != 1 or node.keywords:
            raise ExpressionError(f"{text!r}: {function} takes exactly one argument")
        _check(node.args[0], names, text)
        return
    what = {ast.BinOp: "operator", ast.UnaryOp: "operator", ast.Compare: "comparison",
            ast.BoolOp: "logical operator", ast.Subscript: "subscript"}.get(type(node), "construct")
    shown = ast.unparse(node)
    raise ExpressionError(f"{text!r}: {shown!r} is not allowed (a {what} outside numbers, names, "
                          "+ - * / **, parentheses and sqrt, abs, exp, sin, cos)")


def _evaluate(node: ast.AST, look: Callable[[str], np.ndarray]):
    name = _name_of(node)
    if name is not None:
        return np.asarray(look(name), dtype=float)
    if isinstance(node, ast.Constant):
        return float(node.value)
    if isinstance(node, ast.BinOp):
        return _BINARY[type(node.op)](_evaluate(node.left, look), _evaluate(node.right, look))
    if isinstance(node, ast.UnaryOp):
        return _UNARY[type(node.op)](_evaluate(node.operand, look))
    return FUNCTIONS[node.func.id](_evaluate(node.args[0], look))
