"""Each sample's modes: the linearization about the equilibrium of the reference by finite
differences, the modal analysis and the paper's weights (Eqs. 27 and 30), modes as the output sees
them without a mass matrix, modes identified from co-simulated responses alone, and the
per-sample linear model the costs and the settle window are built from.
"""

from cosim.common.lazy import lazy_exports

__all__ = [
    "FIRST_DERIVATIVE_STEP",
    "IdentificationFailed",
    "LinearizationWarning",
    "OutputModes",
    "SampleModel",
    "equilibrium",
    "finite_difference_jacobians",
    "fitted_cost",
    "from_linearization",
    "identified_model",
    "json_document",
    "linear_model",
    "mass_stiffness",
    "modal_analysis",
    "modal_cost",
    "modal_weights",
    "mode_shapes",
    "output_row",
    "sample_model",
    "settle_model",
    "window_for_modes",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "linearize": (
            "FIRST_DERIVATIVE_STEP",
            "LinearizationWarning",
            "equilibrium",
            "finite_difference_jacobians",
            "json_document",
            "linear_model",
            "mass_stiffness",
        ),
        "modal": ("modal_analysis", "modal_weights", "mode_shapes"),
        "output_modes": ("OutputModes", "from_linearization", "modal_cost"),
        "identify": ("IdentificationFailed", "fitted_cost", "window_for_modes"),
        "model": ("SampleModel", "identified_model", "output_row", "sample_model", "settle_model"),
    },
)
