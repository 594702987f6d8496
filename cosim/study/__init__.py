"""A whole study: the session that owns the plant, the workers and the samples; the
baselines and starts; the designs of every method the spec asks for, checkpointed so an
interrupted run resumes; and their evaluation on the design and validation samples.
"""

from cosim.common.lazy import lazy_exports

__all__ = ["Checkpoint", "SampleSet", "Session", "ShaperEvaluation", "StudyResult", "run_study"]

__getattr__, __dir__ = lazy_exports(__name__, {
    "session": ("Session",),
    "run": ("run_study",),
    "checkpoint": ("Checkpoint",),
    "results": ("SampleSet", "ShaperEvaluation", "StudyResult"),
})
