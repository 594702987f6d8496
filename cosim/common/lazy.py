"""A package's face: the public names of its modules, imported on first use.

Each subpackage lists in ``__all__`` the names a reader looks for first and where they live; the
module holding a name is imported only when the name is asked for, so ``import cosim.fmi`` does
not pull in everything below (python-control's import alone costs seconds at start-up).
"""

from __future__ import annotations

import importlib

__all__ = ["lazy_exports"]


def lazy_exports(package: str, homes: dict[str, tuple[str, ...]]):
    """The ``__getattr__`` and ``__dir__`` of ``package`` (PEP 562), whose public
    names live in its modules: ``homes`` maps each module's name to the names it provides."""
    where = {name: module for module, names in homes.items() for name in names}

    def __getattr__(name: str):
        module = where.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(f"{package}.{module}"), name)

    def __dir__() -> list[str]:
        return sorted(set(where) | set(homes))

    return __getattr__, __dir__
