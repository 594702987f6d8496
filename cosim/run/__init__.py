"""The vocabulary of one run, whichever plant makes it: the schedule of communication
points a shaped input needs, the result read at the final time T, and the settle window after T
with its residual vibration (the peak of |y - y_f|) and settling time.
"""

from cosim.common.lazy import lazy_exports

__all__ = [
    "FINE_POINTS",
    "MERGE_INTERVAL",
    "Residual",
    "RunResult",
    "SettleModel",
    "WINDOW_PERIODS",
    "Window",
    "flexible_periods",
    "measure_residual",
    "restart_point",
    "run_schedule",
    "switch_points",
    "window_for",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "schedule": ("MERGE_INTERVAL", "RunResult", "restart_point", "run_schedule", "switch_points"),
        "settle": (
            "FINE_POINTS",
            "Residual",
            "SettleModel",
            "WINDOW_PERIODS",
            "Window",
            "flexible_periods",
            "measure_residual",
            "window_for",
        ),
    },
)
