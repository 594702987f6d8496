"""The robust design (Kumar & Singh 2010, Eqs. 15-18): uncertainty samples, each method's
cost over them (energy, modal, observability, and the residual after T for ``direct``), the
minimax optimizer of the time-delay filter, and the actuator demand of its result.
"""

from cosim.common.lazy import lazy_exports

__all__ = ["ActuatorDemand", "CostModel", "CouplingAccuracy", "DesignResult", "Filter", "Problem",
           "Samples", "StartResult", "best_of", "design_samples", "make_samples",
           "measure_demands", "nominal_samples", "validation_samples"]

__getattr__, __dir__ = lazy_exports(__name__, {
    "sampling": ("Samples", "design_samples", "make_samples", "nominal_samples", "validation_samples"),
    "costs": ("CostModel",),
    "minimax": ("DesignResult", "Filter", "Problem", "StartResult", "best_of"),
    "demand": ("ActuatorDemand", "CouplingAccuracy", "measure_demands"),
})
