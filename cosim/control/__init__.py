"""A controller cosim closes around a bare plant (the paper's Sect. 5): the PD or PID law,
the ``ClosedLoop`` that looks like a plant to everything above it, its runs (exact through Model
Exchange, coupled step by step through Co-Simulation), and the compiled loop in C that makes them
fast.
"""

from cosim.common.lazy import lazy_exports

__all__ = ["ClosedLoop", "ClosedLoopResult", "Controller", "ControllerError", "GAINS",
           "STEP_FRACTION", "library", "loop_interface", "open_plant", "read_controller"]

__getattr__, __dir__ = lazy_exports(__name__, {
    "controller": ("GAINS", "Controller", "read_controller"),
    "loop": ("STEP_FRACTION", "ClosedLoop", "ControllerError", "loop_interface", "open_plant"),
    "runs": ("ClosedLoopResult",),
    "native": ("library",),
})
