"""A whole study: the session that owns the plant, the workers and the samples; the
baselines and starts; the designs of every method the spec asks for, checkpointed so an
interrupted run resumes; and their evaluation on the design and validation samples. Given
shapers are judged over a spec's samples by the same session (``evaluate_shapers``).
"""

from cosim.common.lazy import lazy_exports

__all__ = ["Checkpoint", "GivenEvaluation", "SampleSet", "Session", "ShaperEvaluation",
           "StudyResult", "Worst", "evaluate_shapers", "run_study"]

__getattr__, __dir__ = lazy_exports(__name__, {
    "session": ("Session",),
    "run": ("run_study",),
    "checkpoint": ("Checkpoint",),
    "evaluate": ("GivenEvaluation", "evaluate_shapers"),
    "results": ("SampleSet", "ShaperEvaluation", "StudyResult"),
    "worst": ("Worst",),
})
