"""What a study found: each shaper's evaluation over a sample set (F at T, the residual after T,
the costs), the sample sets themselves, and the whole study's result that the report and the
files are written from.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cosim.modes.model import SampleModel
from cosim.robust.demand import ActuatorDemand, CouplingAccuracy
from cosim.robust.minimax import DesignResult
from cosim.robust.sampling import Samples
from cosim.run.settle import Window
from cosim.shapers.filter import Shaper
from cosim.spec.model import Spec
from cosim.study.worst import Worst


@dataclass
class ShaperEvaluation:
    """One shaper over one set of samples: the performance index at the final time and, where
    the samples have modes, each design method's cost."""

    label: str
    role: str  # "designed", "baseline" or "given"
    shaper: Shaper
    stop_time: float
    performance: np.ndarray
    costs: dict[str, np.ndarray] = field(default_factory=dict)
    residual: np.ndarray | None = None  # peak |y - y_f| over each sample's settle window
    settling_time: np.ndarray | None = None  # seconds after T into the settle band (inf: not)
    # quantity ("residual", "performance") -> its worst searched for between the samples
    # (cosim.study.worst): where the worst over the box lies, at least the samples' worst
    worst: dict[str, Worst] = field(default_factory=dict)

    def worst_value(self, quantity: str = "residual") -> float:
        """The quantity's worst: the search's between the samples where one ran, else the
        samples' largest."""
        if quantity in self.worst:
            return self.worst[quantity].value
        return float(np.max(getattr(self, quantity)))

    def summary(self, values: np.ndarray | None = None) -> dict[str, float]:
        values = self.performance if values is None else values
        q1, median, q3 = np.percentile(values, [25, 50, 75])
        return {"max": float(np.max(values)), "mean": float(np.mean(values)),
                "median": float(median), "q1": float(q1), "q3": float(q3),
                "min": float(np.min(values))}


@dataclass
class SampleSet:
    name: str  # "design" or "validation"
    samples: Samples
    models: list[SampleModel] | None  # None where the methods need no modes
    windows: list[Window] | None = None  # each sample's settle window after T


@dataclass
class StudyResult:
    spec: Spec
    sets: dict[str, SampleSet]
    designs: dict[str, DesignResult]
    evaluations: dict[str, dict[str, ShaperEvaluation]]  # set name -> label -> evaluation
    responses: dict[str, np.ndarray]  # label -> trajectory at the nominal parameters
    nominal: SampleModel | None
    output_names: list[str]
    input_name: str
    elapsed: float = 0.0
    runs: int = 0
    notes: list[str] = field(default_factory=list)
    # a loop cosim closes (cosim.robust.demand): label -> the actuator at the worst validation sample
    actuator: dict[str, ActuatorDemand] = field(default_factory=dict)
    coupling: CouplingAccuracy | None = None  # the Co-Simulation coupling error, where the loop has one
    # at the spec's [manoeuvre] cycle_time: method -> (the design rounded to whole cycles, its
    # evaluation on the validation samples)
    at_cycle: dict[str, tuple] = field(default_factory=dict)
    # label -> {"nominal" | "worst": (parameters, times after the stop time, y - y_f)}: the
    # settle window at the nominal parameters and at the shaper's worst validation sample
    after: dict[str, dict[str, tuple]] = field(default_factory=dict)
    # the FMI interface the runs went through ("ModelExchange" or "CoSimulation") and why
    interface: str | None = None
    interface_reason: str | None = None

    # the FMU's declared units by variable name, read when a report first needs them
    units: dict[str, str] | None = None

    def shapers(self) -> dict[str, ShaperEvaluation]:
        return self.evaluations["design"]

    def _repr_html_(self) -> str:
        """How a notebook shows the result: each shaper's worst residual after T and worst
        performance index at T on the validation set, lowest residual first (cosim.Study shows
        the full view with its figure)."""
        import html

        validation = self.evaluations.get("validation") or self.evaluations["design"]
        rows = sorted(validation.items(), key=lambda item: float(np.max(item[1].residual)))
        body = "".join(
            f"<tr><td>{html.escape(label)}</td><td>{html.escape(e.role)}</td>"
            f"<td>{e.shaper.final_time:.4g}</td><td>{float(np.max(e.residual)):.4g}</td>"
            f"<td>{float(np.max(e.performance)):.4g}</td></tr>" for label, e in rows)
        symbol = self.spec.performance if self.spec.performance.isidentifier() else "F"
        return (f"<p><b>cosim study {html.escape(self.spec.name)}</b>: {len(self.designs)} "
                f"designs, {self.runs} co-simulations in {self.elapsed:.1f} s</p>"
                "<table><tr><th>shaper</th><th>role</th><th>last impulse [s]</th>"
                "<th>worst residual after T</th>"
                f"<th>worst {html.escape(symbol)} at T</th></tr>{body}</table>")
