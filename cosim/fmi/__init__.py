"""The FMU and nothing above it: the archive (checked, extracted once per machine), FMUs built
from sources, the FMI 2.0 and 3.0 instances (the only code that calls fmpy's FMI objects), and the
``Plant`` that runs a shaped input to T and past it, either interface, and hands the linearization
its state derivatives and outputs.
"""

from cosim.common.lazy import lazy_exports

__all__ = [
    "Fmi2Instance",
    "Fmi3Instance",
    "FmuFailed",
    "Instance",
    "LOG_FILE",
    "Limits",
    "LoopInstance",
    "ModelFunctions",
    "Plant",
    "Variable",
    "build_binary",
    "build_fmu",
    "cache_folder",
    "unpack",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "archive": ("LOG_FILE", "Limits", "cache_folder", "unpack"),
        "build": ("build_binary", "build_fmu"),
        "instance": ("Fmi2Instance", "Fmi3Instance", "FmuFailed", "Instance"),
        "plant": ("LoopInstance", "ModelFunctions", "Plant", "Variable"),
    },
)
