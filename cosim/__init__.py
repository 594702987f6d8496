"""cosim: robust input shapers for flexible machines modelled as FMUs (Kumar & Singh, 2010).

The names a notebook needs, loaded on first use (``import cosim`` stays quick for the command
line): ``load_spec``, ``design``, ``evaluate``, ``Study``, ``Evaluation``, ``Shaper``, ``Plant``,
``Spec``, and the errors ``BadInput``, ``SimulationFailed``.
"""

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
