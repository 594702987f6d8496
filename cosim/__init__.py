"""cosim: robust input shapers for flexible machines modelled as FMUs (Kumar & Singh, 2010).

The names a notebook needs, loaded on first use (``import cosim`` stays quick for the command
line): ``load_spec``, ``design``, ``evaluate``, ``Study``, ``Evaluation``, ``Shaper``, ``Plant``,
``Spec``, and the errors ``BadInput``, ``SimulationFailed``.
"""

import sys
import types

__version__ = "0.1.0"

__all__ = ["BadInput", "CosimError", "Evaluation", "Plant", "Shaper", "SimulationFailed", "Spec",
           "Study", "design", "evaluate", "load_spec"]

_ERRORS = ("BadInput", "CosimError", "SimulationFailed")


def __getattr__(name):
    if name in _ERRORS:
        from cosim import errors

        return getattr(errors, name)
    if name in __all__:
        from cosim import api

        return getattr(api, name)
    raise AttributeError(f"module 'cosim' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + __all__)


class _Package(types.ModuleType):
    """The package keeps its API names when a submodule of the same name loads: importing
    ``cosim.design`` (the minimax optimizer, loaded by every design) would otherwise make
    ``cosim.design`` that module instead of the function. The submodule stays importable
    with ``from cosim.design import Filter`` (through ``sys.modules``); ``import cosim.design
    as m`` gives the function."""

    def __setattr__(self, name, value):
        if name in __all__ and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
