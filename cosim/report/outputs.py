"""What a design writes into its folder: a shaper file per designed method, the
machine-readable results of the evaluation, and the report. Shared by ``cosim design`` and
``cosim.Study.write``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from cosim.common.files import read_json, write_atomically
from cosim.shapers.filter import write_shaper

__all__ = ["RESULTS_FILE", "results_document", "write_design"]

RESULTS_FILE = "results.json"


def jsonable(value):
    if isinstance(value, np.ndarray):
        return [jsonable(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (np.floating, float)):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, Path):
        return str(value)
    return value


def sample_rows(evaluation, sample_set, with_costs: bool) -> list[dict]:
    rows = []
    for j, parameters in enumerate(sample_set.samples):
        row = {"parameters": parameters, "performance": float(evaluation.performance[j]),
               "residual": float(evaluation.residual[j]),
               "settling_time": float(evaluation.settling_time[j])}
        if with_costs:
            row["costs"] = {m: float(c[j]) for m, c in evaluation.costs.items()}
        rows.append(row)
    return rows


def worst_summary(evaluation, quantity: str, sample_set) -> dict:
    """The summary of one quantity over a sample set, its ``max`` the worst searched for between
    the samples where a search ran (cosim.study.worst), and ``worst_parameters`` where it lies."""
    values = getattr(evaluation, quantity)
    summary = evaluation.summary(values)
    if quantity in evaluation.worst:
        worst = evaluation.worst[quantity]
        summary.update(max=worst.value, worst_parameters=worst.parameters,
                       sample_max=float(np.max(values)))
    else:
        summary["worst_parameters"] = sample_set.samples.parameters(
            int(np.argmax(np.where(np.isfinite(values), values, -np.inf))))
    return summary


def results_document(study) -> dict:
    """The machine-readable results of a design: every shaper on both sample sets."""
    shapers = []
    for label, evaluation in study.evaluations["design"].items():
        entry = {
            "label": label,
            "role": evaluation.role,
            "method": evaluation.shaper.method,
            "amplitudes": list(evaluation.shaper.amplitudes),
            "times": list(evaluation.shaper.times),
            "stop_time": evaluation.stop_time,
        }
        for set_name in ("design", "validation"):
            e = study.evaluations[set_name][label]
            entry[set_name] = {
                "performance": worst_summary(e, "performance", study.sets[set_name]),
                "residual": worst_summary(e, "residual", study.sets[set_name]),
                "costs": {m: e.summary(c) for m, c in e.costs.items()},
                "samples": sample_rows(e, study.sets[set_name], True),
            }
        if label in study.actuator:
            entry["actuator"] = actuator_entry(study.actuator[label])
        shapers.append(entry)
    designs = {
        method: {
            "worst_cost": d.worst,
            "success": d.success,
            "message": d.message,
            "co_simulations": d.runs,
            "added_samples": d.added_samples,
            "starts": [{"start": s.start, "worst_cost": s.worst, "success": s.success,
                        "message": s.message, "iterations": s.nit} for s in d.starts],
        }
        for method, d in study.designs.items()
    }
    spec = study.spec
    return jsonable({
        "spec": str(spec.path.resolve()),
        "fmu": str(spec.fmu),
        "performance": spec.performance,
        "output": spec.output,
        "final_time": spec.final_time,
        "settle_band": spec.settle_band,
        "settle_windows": {name: [w.duration for w in s.windows] for name, s in study.sets.items()},
        "uncertain": [{"name": p.name, "range": [p.low, p.high], "nominal": p.nominal}
                      for p in spec.uncertain],
        "samples": {name: len(s.samples) for name, s in study.sets.items()},
        "designs": designs,
        "shapers": shapers,
        "elapsed_seconds": study.elapsed,
        "co_simulations": study.runs,
        "notes": study.notes,
        "interface": study.interface,
        "interface_reason": study.interface_reason,
        "cycle_time": spec.cycle_time,
        "at_cycle_time": {
            method: {"amplitudes": list(rounded.shaper.amplitudes),
                     "times": list(rounded.shaper.times), "cycles": list(rounded.delays),
                     "largest_shift": rounded.largest_shift,
                     "validation": {"performance": evaluation.summary(),
                                    "residual": (None if evaluation.residual is None
                                                 else evaluation.summary(evaluation.residual))}}
            for method, (rounded, evaluation) in study.at_cycle.items()},
        **({"controller": controller_entry(study)} if spec.controller is not None else {}),
    })


def actuator_entry(d) -> dict:
    """A shaper's actuator demand (cosim.robust.demand.ActuatorDemand) in results.json."""
    return {"worst_sample": d.parameters, "peak": d.peak, "saturated_seconds": d.saturated_time,
            "position_error_at_T": d.position_error, "reaches_reference": d.reached}


def controller_entry(study) -> dict:
    """The loop cosim closed: the controller, how it was coupled, the coupling error."""
    c = study.spec.controller
    entry = {"kind": c.kind, "actuator": c.actuator, "position": c.position,
             "velocity": c.velocity, "kp": c.kp, "kd": c.kd, "ki": c.ki, "limit": c.limit,
             "coupling": "communication points" if study.coupling else "exact (Model Exchange)"}
    if study.coupling is not None:
        from cosim.control.loop import COUPLINGS, coupling_of

        k = study.coupling
        name = coupling_of(study.spec.fmu, c, {**study.spec.parameters, **study.spec.nominal},
                           k.step)
        entry.update({"coupling_scheme": name,
                      "coupling_scheme_order": COUPLINGS[name][1] if name else None})
        entry.update({"step": k.step, "coupling_error": k.error,
                      "coupling_error_half_step": k.half_step_error, "coupling_order": k.order,
                      "coupling_error_against": k.against, "restarts_from_saved_states": k.restores})
    return entry


def write_design(study, out_dir, progress=None) -> Path:
    """Write ``out_dir/shaper-<method>.toml`` for each designed method, ``out_dir/results.json``
    and ``out_dir/report.html`` (made as needed), each file whole or not at all; returns the
    report's path. ``progress`` (a cosim.common.progress.Phases) shows it as the "report" phase."""
    from cosim.report.html import figure_count, shown_path, write_report

    if progress is not None:
        progress.phase("report", 1 + figure_count(study) + 1, unit="file")

    out = Path(out_dir)
    spec = study.spec
    out.mkdir(parents=True, exist_ok=True)
    stale = [out / f"shaper-{m}.toml" for m in _listed_methods(out / RESULTS_FILE)
             if m not in study.designs]
    document = results_document(study)
    for method, result in study.designs.items():
        validation = study.evaluations["validation"][method]
        write_shaper(result.shaper, out / f"shaper-{method}.toml",
                     design={"spec": shown_path(spec.path, out),
                             "fmu": shown_path(spec.fmu, out),
                             "final_time": spec.final_time, "worst_cost": result.worst,
                             "converged": result.success, "message": result.message},
                     performance={"index": spec.performance,
                                  "validation_max": validation.worst_value("performance"),
                                  "validation_mean": float(validation.performance.mean()),
                                  "residual_max": validation.worst_value("residual"),
                                  "residual_mean": float(validation.residual.mean())})
    write_atomically(out / RESULTS_FILE, json.dumps(document, indent=1) + "\n")
    for path in stale:  # the shaper files of methods the results no longer list go with them
        path.unlink(missing_ok=True)
    if progress is not None:
        progress.step("shaper files and results")
    return write_report(study, out, progress)


def _listed_methods(results: Path) -> list[str]:
    """The design methods a results file in the folder lists (none if it is not cosim's)."""
    from cosim.errors import BadInput
    from cosim.spec.model import METHODS

    if not results.is_file():
        return []
    try:
        document = read_json(results, "results")
    except BadInput:
        return []
    designs = document.get("designs") if isinstance(document, dict) else None
    return [m for m in designs if m in METHODS] if isinstance(designs, dict) else []
