"""Shapers run over uncertainty samples: the worker-side ``Runner`` that opens the plant
(bare or closed) once per worker and runs jobs, the ``Evaluator`` that spreads them over an
executor, superposition for linear plants, the tasks that build each sample's linear model in a
worker, and the single run ``cosim simulate`` shows.
"""

from cosim.common.lazy import lazy_exports

__all__ = ["Evaluator", "Job", "Look", "RunSetup", "Runner", "SuperposedRunner", "csv_text",
           "identified_model_task", "sample_model_task", "settle_model_task", "worker_runner"]

__getattr__, __dir__ = lazy_exports(__name__, {
    "runner": ("Evaluator", "Job", "RunSetup", "Runner", "SuperposedRunner", "worker_runner"),
    "tasks": ("identified_model_task", "sample_model_task", "settle_model_task"),
    "look": ("Look", "csv_text"),
})
