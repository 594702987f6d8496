"""The design spec: the ``Spec`` a TOML file describes, read one table at a time with every
value bounded and every mistake named by file, table, key and line; the workload it asks for,
estimated before any work; and its check against the FMU it names.
"""

from cosim.common.lazy import lazy_exports

__all__ = ["MASS_METHODS", "METHODS", "MODAL_METHODS", "Spec", "UncertainParameter",
           "check_against", "load_spec", "modes_route", "useful_workers", "validation_count"]

__getattr__, __dir__ = lazy_exports(__name__, {
    "model": ("MASS_METHODS", "METHODS", "MODAL_METHODS", "Spec", "UncertainParameter"),
    "reader": ("load_spec",),
    "check": ("check_against", "modes_route"),
    "workload": ("useful_workers", "validation_count"),
})
