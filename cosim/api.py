"""The Python API: what a notebook or a script needs to design and judge input shapers, the same
work as the command line (``cosim design``, ``cosim evaluate``) with the same results for the
same spec and seed.

>>> import cosim
>>> spec = cosim.load_spec("specs/oscillator.toml")
>>> study = cosim.design(spec, workers=2)
>>> study.shapers["modal"].times
>>> study.write("out/oscillator")

Worker processes start without running the caller's script again (cosim.runtime.executors), so all of
this works from a plain script without an ``if __name__ == "__main__":`` guard.

References
----------
.. [1] A. Kumar and T. Singh, "Robust time-delay filter design using modal costs",
   Automatica, 2010.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.errors import BadInput
from cosim.fmi.plant import Plant
from cosim.shapers.filter import Shaper
from cosim.spec.model import Spec

__all__ = ["Evaluation", "Plant", "Shaper", "Spec", "Study", "design", "evaluate", "load_spec"]


def load_spec(path: str | os.PathLike) -> Spec:
    """Read and check a design spec (TOML).

    Parameters
    ----------
    path : str or path-like
        The spec file. Paths inside it are relative to its own folder.

    Returns
    -------
    Spec
        The checked spec; its FMU is checked against it when a design or evaluation opens it.

    Raises
    ------
    BadInput
        The file is missing or malformed, or a key has a bad value; the message names the file,
        the key and its line.
    """
    from cosim.spec.reader import load_spec as load

    return load(path)


class Study:
    """The outcome of ``design``: the designed shapers, their evaluation with the baselines on
    the design and validation samples, and how the design went.

    Attributes
    ----------
    shapers : dict of str to Shaper
        The designed shaper of each method the spec asks for, in the spec's order.
    spec : Spec
        The spec designed for.
    designs : dict of str to DesignResult
        Each method's optimizer outcome (worst cost, convergence, starts).
    evaluations : dict
        Set name ("design", "validation") to label to ``cosim.study.results.Evaluation``: every shaper,
        designed and baseline, on that set.
    elapsed : float
        Wall time of the design in seconds.
    """

    def __init__(self, result, progress: bool = True):
        self.result = result  # the cosim.study.results.Study the report and results file are made from
        self.progress = progress

    @property
    def shapers(self) -> dict[str, Shaper]:
        return {method: design.shaper for method, design in self.result.designs.items()}

    @property
    def spec(self) -> Spec:
        return self.result.spec

    @property
    def designs(self) -> dict:
        return self.result.designs

    @property
    def evaluations(self) -> dict:
        return self.result.evaluations

    @property
    def elapsed(self) -> float:
        return self.result.elapsed

    @property
    def notes(self) -> list[str]:
        return self.result.notes

    def write(self, out_dir: str | os.PathLike) -> Path:
        """Write what ``cosim design --out DIR`` writes: ``shaper-<method>.toml`` for each
        method, ``results.json`` and the self-contained ``report.html``.

        Parameters
        ----------
        out_dir : str or path-like
            The folder, made as needed.

        Returns
        -------
        Path
            The report's path.
        """
        from cosim.common.progress import Phases, Quiet
        from cosim.report.outputs import write_design

        bar = Phases(self.spec.name) if self.progress else Quiet()
        try:
            return write_design(self.result, out_dir, bar)
        finally:
            bar.close()

    def _repr_html_(self) -> str:
        """How a notebook shows the study: the ranked table, which design to take and the
        residual after T over the uncertainty, inline."""
        from cosim.report.html import study_html

        return study_html(self.result)

    def __repr__(self) -> str:
        methods = ", ".join(self.shapers)
        return (f"<cosim.Study of {self.spec.name}: {methods}; {self.result.runs} co-simulations "
                f"in {self.elapsed:.1f} s>")


def design(spec: Spec | str | os.PathLike, workers: int | None = None,
           scheduler: str | None = None, progress: bool = True) -> Study:
    """Design the minimax shapers the spec asks for (Eq. 18 of [1]_ over the spec's samples,
    with the costs of Eqs. 17, 28 and 31 or the performance index itself) and evaluate them
    with the baselines, exactly as ``cosim design`` does.

    Parameters
    ----------
    spec : Spec or path
        A spec from ``load_spec``, or the path of a spec file.
    workers : int, optional
        Local worker processes (default: the spec's ``[execution] workers``).
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://host:8786``) to run on instead.
    progress : bool
        Show a progress bar (tqdm's notebook widget in a notebook, text in a terminal).

    Returns
    -------
    Study
        ``study.shapers`` maps each method to its ``Shaper``; ``study.write(folder)`` writes
        the shaper files, results and report.

    Raises
    ------
    BadInput
        The spec does not fit its FMU, or a value cannot be used.
    SimulationFailed
        The FMU failed during the design.

    References
    ----------
    .. [1] A. Kumar and T. Singh, "Robust time-delay filter design using modal costs",
       Automatica, 2010.
    """
    from cosim.common.progress import Phases
    from cosim.study.run import run_study

    spec = _spec(spec)
    bar = Phases(spec.name) if progress else None
    try:
        result = run_study(spec, workers=workers, progress=bar, scheduler=scheduler,
                           skip_failed_samples=spec.skip_failed_samples)
    finally:
        if bar is not None:
            bar.close()
    return Study(result, progress)


@dataclass
class Evaluation:
    """One shaper over the samples of an evaluation.

    Attributes
    ----------
    shaper : Shaper
    label : str
        The file name for a shaper given as a path, else its method.
    samples : list of dict
        Each sample's uncertain parameter values, in the order of the arrays.
    performance : numpy.ndarray
        The spec's performance index at the final time (the paper's F) at each sample.
    costs : dict of str to numpy.ndarray
        Each design method's cost the plant can give at each sample (only with
        ``costs=True``).
    stop_time : float
        When the performance was read: the final time T, or the shaper's end if later.
    residual : numpy.ndarray
        The peak of |y - y_f| over each sample's settle window after the stop time (y the
        spec's output, y_f its value at the final equilibrium).
    settling_time : numpy.ndarray
        Seconds after the stop time from which |y - y_f| stays in the settle band (inf: not
        within the window).
    """

    shaper: Shaper
    label: str
    samples: list[dict[str, float]]
    performance: np.ndarray
    stop_time: float
    costs: dict[str, np.ndarray] = field(default_factory=dict)
    residual: np.ndarray | None = None
    settling_time: np.ndarray | None = None

    def _repr_html_(self) -> str:
        """How a notebook shows the evaluation: a table of the performance and the residual
        over the samples, and both drawn inline."""
        from cosim.report.html import evaluation_html

        return evaluation_html(self)

    def summary(self) -> dict[str, float]:
        """Max, mean, median, quartiles and min of the performance over the samples."""
        q1, median, q3 = np.percentile(self.performance, [25, 50, 75])
        return {"max": float(np.max(self.performance)), "mean": float(np.mean(self.performance)),
                "median": float(median), "q1": float(q1), "q3": float(q3),
                "min": float(np.min(self.performance))}


def evaluate(spec: Spec | str | os.PathLike, shapers, samples=None, *, costs: bool = False,
             cycle_time: float | None = None, workers: int | None = None,
             scheduler: str | None = None) -> list[Evaluation]:
    """The performance of given shapers over the spec's uncertainty, as ``cosim evaluate``.

    Parameters
    ----------
    spec : Spec or path
        A spec from ``load_spec``, or the path of a spec file.
    shapers : Shaper, path, or a list (or dict) of them
        The shapers to judge; paths are read as shaper files.
    samples : int or list of dict, optional
        None: the spec's design samples. An int N: N samples spread over the uncertainty (as
        ``--samples N``). A list of ``{name: value}`` dicts: exactly those parameter points.
    costs : bool
        Also compute each design method's cost at every sample (Eqs. 17, 28, 31 of [1]_;
        this linearizes every sample): modal and direct always, energy and observability where
        the plant gives M (an energy output and linearized modes), as ``cosim evaluate --costs``.
    cycle_time : float, optional
        Evaluate each shaper as a controller of this cycle time [s] runs it: its impulse times
        rounded to whole cycles (``cosim.shapers.export.round_to_cycles``, as ``cosim export`` writes
        it); ``Evaluation.shaper`` is then the rounded shaper.
    workers, scheduler
        Where the runs go, as for ``design``.

    Returns
    -------
    list of Evaluation
        One per shaper, in the order given.

    References
    ----------
    .. [1] A. Kumar and T. Singh, "Robust time-delay filter design using modal costs",
       Automatica, 2010.
    """
    from cosim.study.evaluate import evaluate_shapers

    found = evaluate_shapers(_spec(spec), _labelled(shapers), samples, costs=costs,
                             cycle_time=cycle_time, workers=workers, scheduler=scheduler)
    rows = list(found.samples)
    return [Evaluation(e.shaper, label, rows, e.performance, e.stop_time, e.costs, e.residual,
                       e.settling_time)
            for label, e in zip(found.labels, found.evaluations)]


def _spec(spec) -> Spec:
    return spec if isinstance(spec, Spec) else load_spec(spec)


def _labelled(shapers) -> list[tuple[str, Shaper]]:
    """(label, shaper) pairs in the order given: a file's label is its path, a Shaper's its
    method, a dict's its key."""
    if isinstance(shapers, (Shaper, str, os.PathLike)):
        shapers = [shapers]
    if isinstance(shapers, Mapping):
        pairs = [(str(label), _shaper(item)) for label, item in shapers.items()]
    elif isinstance(shapers, Iterable):
        pairs = [(item.method if isinstance(item, Shaper) else str(item), _shaper(item))
                 for item in shapers]
    else:
        raise BadInput(f"shapers: expected Shaper objects or shaper file paths, not {shapers!r}")
    if not pairs:
        raise BadInput("shapers: give at least one shaper")
    return pairs


def _shaper(item) -> Shaper:
    if isinstance(item, Shaper):
        return item
    if isinstance(item, (str, os.PathLike)):
        return Shaper.read(item)
    raise BadInput(f"shapers: expected Shaper objects or shaper file paths, not {item!r}")
