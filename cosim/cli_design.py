"""``cosim design`` and ``cosim evaluate``: thin shells over cosim.study."""

from __future__ import annotations

import json
import math
from pathlib import Path

import click
import numpy as np

from cosim import workload
from cosim.cli_common import StartsBar
from cosim.errors import BadInput
from cosim.files import DOCUMENT_LIMIT, check_writable_folder, read_text, shown, write_atomically
from cosim.spec import METHODS

RESULTS_FILE = "results.json"
CHECKPOINT_FILE = "checkpoint.json"


def _jsonable(value):
    if isinstance(value, np.ndarray):
        return [_jsonable(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (np.floating, float)):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, Path):
        return str(value)
    return value


def _check_out_dir(out: Path, spec, digest: str, force: bool, explicit: bool = True,
                   resume: bool = False) -> dict:
    """Refuse, before any work, an --out folder that cannot be written, or whose contents the
    design would destroy: another spec's results, another spec's interrupted design (its
    checkpoint; with ``resume`` the checkpoint is judged by cosim.study.Checkpoint), files that
    are not cosim's. ``--force`` overrides the latter three. Returns the results the folder
    already holds (an empty dict if none)."""
    where = f"--out {shown(out)}"
    if out.exists() and not out.is_dir():
        raise BadInput(f"{where}: exists and is not a folder")
    if explicit and not out.parent.is_dir():  # the default out/<spec name> is made as needed
        raise BadInput(f"{where}: the folder {shown(out.parent)} does not exist")
    check_writable_folder(out, where)
    if not out.is_dir():
        return {}
    previous = _cosim_document(out / RESULTS_FILE, "results", force)
    if previous and previous.get("spec") != str(spec.path.resolve()) and not force:
        raise BadInput(f"{where} holds the results of another spec ({previous.get('spec')}); "
                       "choose another folder or pass --force to overwrite them")
    checkpoint = _cosim_document(out / CHECKPOINT_FILE, "checkpoint", force)
    if checkpoint and checkpoint.get("digest") != digest and not force and not resume:
        owner = checkpoint.get("spec") or "another spec or FMU, or this spec before it changed"
        raise BadInput(f"{where} holds an interrupted design of {owner} ({CHECKPOINT_FILE}); "
                       "resume it with that spec, choose another folder, or pass --force to "
                       "discard it")
    if not previous and not checkpoint and any(out.iterdir()) and not force:
        raise BadInput(f"{where} is a folder that holds other files; choose another folder "
                       "or pass --force to write into it")
    return previous or {}


def _cosim_document(path: Path, what: str, force: bool) -> dict | None:
    """The JSON object cosim wrote at ``path``, None if there is no such file; one that is not
    such an object is refused (or, with ``force``, taken as none)."""
    if not path.exists():
        return None
    try:
        document = json.loads(read_text(path, what, DOCUMENT_LIMIT), parse_constant=_no_constant)
    except (BadInput, ValueError) as error:
        if force:
            return None
        raise BadInput(f"{shown(path)}: not a {what} file cosim wrote ({_first_line(error)}); "
                       "choose another folder or pass --force to overwrite it") from None
    if not isinstance(document, dict):
        if force:
            return None
        raise BadInput(f"{shown(path)}: not a {what} file cosim wrote (it holds a JSON "
                       f"{type(document).__name__}, not an object); choose another folder or "
                       "pass --force to overwrite it")
    return document


def _no_constant(name: str):
    raise ValueError(f"{name} is not a number JSON allows")


def _first_line(error: Exception) -> str:
    return str(error).splitlines()[0] if str(error) else type(error).__name__


def _stale_shapers(out: Path, previous: dict, methods) -> list[Path]:
    """The shaper files of methods the folder's previous results listed and this design does
    not: they would be left beside results that no longer mention them."""
    listed = previous.get("designs")
    if not isinstance(listed, dict):
        return []
    return [out / f"shaper-{m}.toml" for m in listed if m in METHODS and m not in methods]


def _sample_rows(evaluation, sample_set, with_costs: bool) -> list[dict]:
    rows = []
    for j, parameters in enumerate(sample_set.samples):
        row = {"parameters": parameters, "performance": float(evaluation.performance[j])}
        if with_costs:
            row["costs"] = {m: float(c[j]) for m, c in evaluation.costs.items()}
        rows.append(row)
    return rows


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
                "performance": e.summary(),
                "costs": {m: e.summary(c) for m, c in e.costs.items()},
                "samples": _sample_rows(e, study.sets[set_name], True),
            }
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
    return _jsonable({
        "spec": str(spec.path.resolve()),
        "fmu": str(spec.fmu),
        "performance": spec.performance,
        "output": spec.output,
        "final_time": spec.final_time,
        "uncertain": [{"name": p.name, "range": [p.low, p.high], "nominal": p.nominal}
                      for p in spec.uncertain],
        "samples": {name: len(s.samples) for name, s in study.sets.items()},
        "designs": designs,
        "shapers": shapers,
        "elapsed_seconds": study.elapsed,
        "co_simulations": study.runs,
        "notes": study.notes,
    })


@click.command("design")
@click.argument("spec_file", metavar="SPEC.toml")
@click.option("--out", "out_dir", metavar="DIR", help="Where to write the shapers, results and "
              "report (default: out/<spec name>).")
@click.option("--workers", type=click.IntRange(1, 256), help="Worker processes (default: the "
              "spec's [execution] workers, 2).")
@click.option("--scheduler", metavar="ADDRESS", help="Run on this Dask distributed cluster "
              "(e.g. tcp://host:8786) instead of local worker processes.")
@click.option("--force", is_flag=True, help="Overwrite an --out folder that holds another spec's "
              "results.")
@click.option("--resume", is_flag=True, help="Continue an interrupted design from the checkpoint "
              "in --out.")
@click.option("--skip-failed-samples", is_flag=True, help="Drop the samples where the FMU fails "
              "(an error or non-finite values) instead of stopping; the report lists them.")
def design_command(spec_file, out_dir, workers, scheduler, force, resume, skip_failed_samples):
    """The minimax designs SPEC.toml asks for, their evaluation and report."""
    from cosim.shaper import write_shaper
    from cosim.spec import load_spec
    from cosim.study import Checkpoint, run_study

    spec = load_spec(spec_file)
    out = Path(out_dir) if out_dir else Path("out") / spec.name
    previous = _check_out_dir(out, spec, Checkpoint.digest_of(spec), force,
                              explicit=out_dir is not None, resume=resume)
    checkpoint = Checkpoint(out / CHECKPOINT_FILE, spec, resume)
    bar = StartsBar(f"designing {spec.name}")
    try:
        study = run_study(spec, workers=workers, progress=bar, scheduler=scheduler,
                          checkpoint=checkpoint,
                          skip_failed_samples=skip_failed_samples or spec.skip_failed_samples)
    except KeyboardInterrupt:
        bar.close()
        saved = len(checkpoint.done)
        if saved:
            click.echo(f"cosim: interrupted; {saved} finished starts are saved in "
                       f"{checkpoint.path}: continue with cosim design {spec_file} --out {out} "
                       "--resume", err=True)
        else:
            click.echo("cosim: interrupted before any start had finished; nothing was saved, "
                       "so run the design again to start it", err=True)
        raise SystemExit(130) from None
    finally:
        bar.close()
    out.mkdir(parents=True, exist_ok=True)
    document = results_document(study)
    for method, result in study.designs.items():
        validation = study.evaluations["validation"][method]
        write_shaper(result.shaper, out / f"shaper-{method}.toml",
                     design={"spec": str(spec.path.resolve()), "fmu": str(spec.fmu),
                             "final_time": spec.final_time, "worst_cost": result.worst,
                             "converged": result.success, "message": result.message},
                     performance={"index": spec.performance,
                                  "validation_max": float(validation.performance.max()),
                                  "validation_mean": float(validation.performance.mean())})
    write_atomically(out / RESULTS_FILE, json.dumps(document, indent=1) + "\n")
    for stale in _stale_shapers(out, previous, study.designs):
        stale.unlink(missing_ok=True)
    from cosim.report import write_report

    report = write_report(study, out)
    checkpoint.remove()
    click.echo(f"{spec.name}: {len(study.designs)} shapers designed in {study.elapsed:.1f} s "
               f"({study.runs} co-simulations)")
    header = f"  {'shaper':<24} {'max ' + spec.performance:>12} {'mean ' + spec.performance:>12}"
    click.echo(header + "   (validation samples)")
    for label, evaluation in study.evaluations["validation"].items():
        s = evaluation.summary()
        click.echo(f"  {label:<24} {s['max']:>12.5g} {s['mean']:>12.5g}")
    click.echo(f"wrote {out}/shaper-*.toml, {out / RESULTS_FILE} and {report}")


@click.command("evaluate")
@click.argument("spec_file", metavar="SPEC.toml")
@click.argument("shaper_files", metavar="SHAPER.toml...", nargs=-1, required=True)
@click.option("--samples", "count", type=int, help="Evaluate on N samples spread over the "
              "uncertainty instead of the spec's own.")
@click.option("--costs", is_flag=True, help="Add each design method's cost at every sample "
              "(linearizes every sample).")
@click.option("--json", "as_json", is_flag=True, help="Print the contract's JSON object.")
@click.option("--workers", type=click.IntRange(1, 256), help="Worker processes.")
@click.option("--scheduler", metavar="ADDRESS", help="Run on this Dask distributed cluster.")
def evaluate_command(spec_file, shaper_files, count, costs, as_json, workers, scheduler):
    """Performance of the given shapers over SPEC.toml's uncertainty."""
    from cosim.costs import MODAL_METHODS
    from cosim.sampling import design_samples, validation_samples
    from cosim.shaper import read_shaper
    from cosim.spec import load_spec
    from cosim.study import Session

    spec = load_spec(spec_file)
    shapers = [read_shaper(path) for path in shaper_files]
    if count is not None and count < (2 if spec.sampling == "grid" else 1):
        raise BadInput(f"--samples must be at least {2 if spec.sampling == 'grid' else 1}")
    if count is not None and workload.points(spec.sampling, count, len(spec.uncertain)) > \
            spec.max_samples:
        points = workload.points(spec.sampling, count, len(spec.uncertain))
        raise BadInput(f"--samples {count}: {workload.largest(points)} samples exceed "
                       f"[execution] max_samples = {spec.max_samples:,} of {shown(spec.path)}; "
                       "give fewer, or raise max_samples there")
    methods = tuple(dict.fromkeys(MODAL_METHODS + ("direct",))) if costs else ()
    points = workload.points(spec.sampling, spec.samples if count is None else count,
                             len(spec.uncertain))
    with Session(spec, workers, need_modes=costs, scheduler=scheduler, samples=points,
                 shapers=len(shapers)) as session:
        samples = design_samples(spec) if count is None else validation_samples(spec, count)
        sample_set = session.sample_set("evaluate", samples)
        labelled = [(path, "given", shaper) for path, shaper in zip(shaper_files, shapers)]
        # two files may hold the same label; evaluate them in order regardless
        evaluations = [session.evaluate([item], sample_set, methods)[item[0]] for item in labelled]
    document = {"shapers": []}
    for path, evaluation in zip(shaper_files, evaluations):
        document["shapers"].append({
            "file": str(path),
            "method": evaluation.shaper.method,
            "performance_max": float(evaluation.performance.max()),
            "performance_mean": float(evaluation.performance.mean()),
            "samples": _sample_rows(evaluation, sample_set, costs),
        })
    if as_json:
        click.echo(json.dumps(_jsonable(document), indent=1))
        return
    names = ", ".join(samples.names)
    click.echo(f"{spec.performance} at the final time over {len(samples)} samples of {names}")
    click.echo(f"  {'shaper':<32} {'max':>10} {'mean':>10} {'median':>10} {'q1':>10} {'q3':>10}")
    for path, evaluation in zip(shaper_files, evaluations):
        s = evaluation.summary()
        click.echo(f"  {Path(path).name:<32} {s['max']:>10.5g} {s['mean']:>10.5g} "
                   f"{s['median']:>10.5g} {s['q1']:>10.5g} {s['q3']:>10.5g}")
        for method, values in evaluation.costs.items():
            c = evaluation.summary(values)
            click.echo(f"    {method + ' cost':<30} {c['max']:>10.5g} {c['mean']:>10.5g} "
                       f"{c['median']:>10.5g} {c['q1']:>10.5g} {c['q3']:>10.5g}")
