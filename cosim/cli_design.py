"""``cosim design`` and ``cosim evaluate``: thin shells over cosim.study."""

from __future__ import annotations

import json
from pathlib import Path

import click

from cosim.errors import BadInput
from cosim.outputs import RESULTS_FILE, jsonable, sample_rows, write_design
from cosim.progress import StartsBar

CHECKPOINT_FILE = "checkpoint.json"


def _check_out_dir(out: Path, spec, force: bool, explicit: bool = True) -> None:
    """An existing --out folder is reused only for the same spec, or with --force."""
    if out.exists() and not out.is_dir():
        raise BadInput(f"--out {out}: exists and is not a folder")
    results = out / RESULTS_FILE
    if out.is_dir() and not results.is_file() and any(out.iterdir()) and not force and not (
            out / CHECKPOINT_FILE).is_file():
        raise BadInput(f"--out {out} is a folder that holds other files; choose another folder "
                       "or pass --force to write into it")
    if out.is_dir() and results.is_file() and not force:
        try:
            previous = json.loads(results.read_text()).get("spec")
        except (OSError, ValueError):
            previous = None
        if previous != str(spec.path.resolve()):
            raise BadInput(f"--out {out} holds the results of another spec ({previous}); choose "
                           "another folder or pass --force to overwrite them")
    if explicit and not out.parent.is_dir():  # the default out/<spec name> is made as needed
        raise BadInput(f"--out {out}: the folder {out.parent} does not exist")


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
    from cosim.spec import load_spec
    from cosim.study import Checkpoint, run_study

    spec = load_spec(spec_file)
    out = Path(out_dir) if out_dir else Path("out") / spec.name
    _check_out_dir(out, spec, force, explicit=out_dir is not None)
    bar = StartsBar(f"designing {spec.name}")
    checkpoint = Checkpoint(out / CHECKPOINT_FILE, spec, resume)
    try:
        study = run_study(spec, workers=workers, progress=bar, scheduler=scheduler,
                          checkpoint=checkpoint,
                          skip_failed_samples=skip_failed_samples or spec.skip_failed_samples)
    except KeyboardInterrupt:
        bar.close()
        saved = len(checkpoint.done)
        where = f"{saved} finished starts are saved in {checkpoint.path}" if saved else \
            "no start had finished"
        click.echo(f"cosim: interrupted; {where}: continue with cosim design {spec_file} "
                   f"--out {out} --resume", err=True)
        raise SystemExit(130) from None
    finally:
        bar.close()
    report = write_design(study, out)
    checkpoint.remove()
    click.echo(f"{spec.name}: {len(study.designs)} shapers designed in {study.elapsed:.1f} s "
               f"({study.runs} co-simulations)")
    header = (f"  {'shaper':<24} {'max residual':>12} {'mean residual':>13} "
              f"{'max ' + spec.performance:>12} {'mean ' + spec.performance:>12}")
    click.echo(header + "   (validation samples; residual: peak |y - y_f| after T)")
    for label, evaluation in study.evaluations["validation"].items():
        s, r = evaluation.summary(), evaluation.summary(evaluation.residual)
        click.echo(f"  {label:<24} {r['max']:>12.5g} {r['mean']:>13.5g} {s['max']:>12.5g} "
                   f"{s['mean']:>12.5g}")
    click.echo(f"wrote {out}/shaper-*.toml, {out / RESULTS_FILE} and {report}")


@click.command("evaluate")
@click.argument("spec_file", metavar="SPEC.toml")
@click.argument("shaper_files", metavar="SHAPER.toml...", nargs=-1, required=True)
@click.option("--samples", "count", type=int, help="Evaluate on N samples spread over the "
              "uncertainty instead of the spec's own.")
@click.option("--costs", is_flag=True, help="Add each design method's cost at every sample "
              "(linearizes every sample).")
@click.option("--json", "as_json", is_flag=True, help="Print the results as one JSON object.")
@click.option("--cycle-time", "cycle_time", metavar="TS", help="Evaluate each shaper as a "
              "controller of cycle time TS seconds runs it: impulse times rounded to whole "
              "cycles (as cosim export --cycle-time writes them).")
@click.option("--workers", type=click.IntRange(1, 256), help="Worker processes.")
@click.option("--scheduler", metavar="ADDRESS", help="Run on this Dask distributed cluster.")
def evaluate_command(spec_file, shaper_files, count, costs, as_json, cycle_time, workers,
                     scheduler):
    """Performance of the given shapers over SPEC.toml's uncertainty."""
    from cosim.cli_common import parse_number
    from cosim.costs import MODAL_METHODS
    from cosim.export import round_to_cycles
    from cosim.sampling import design_samples, validation_samples
    from cosim.shaper import read_shaper
    from cosim.spec import load_spec
    from cosim.study import Session

    spec = load_spec(spec_file)
    shapers = [read_shaper(path) for path in shaper_files]
    rounded = []
    if cycle_time is not None:
        rounded = [round_to_cycles(s, parse_number(cycle_time, "--cycle-time")) for s in shapers]
        shapers = [r.shaper for r in rounded]
    if count is not None and count < (2 if spec.sampling == "grid" else 1):
        raise BadInput(f"--samples must be at least {2 if spec.sampling == 'grid' else 1}")
    methods = tuple(dict.fromkeys(MODAL_METHODS + ("direct",))) if costs else ()
    with Session(spec, workers, need_modes=costs, scheduler=scheduler) as session:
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
            "residual_max": float(evaluation.residual.max()),
            "residual_mean": float(evaluation.residual.mean()),
            "samples": sample_rows(evaluation, sample_set, costs),
        })
    for entry, r in zip(document["shapers"], rounded):
        entry.update(cycle_time=r.cycle_time, largest_shift=r.largest_shift,
                     times=list(r.shaper.times))
    if as_json:
        click.echo(json.dumps(jsonable(document), indent=1))
        return
    names = ", ".join(samples.names)
    click.echo(f"{spec.performance} at the final time over {len(samples)} samples of {names}")
    for path, r in zip(shaper_files, rounded):
        click.echo(f"  {Path(path).name}: {r.describe()}")
    click.echo(f"  {'shaper':<32} {'max':>10} {'mean':>10} {'median':>10} {'q1':>10} {'q3':>10}")
    for path, evaluation in zip(shaper_files, evaluations):
        s = evaluation.summary()
        click.echo(f"  {Path(path).name:<32} {s['max']:>10.5g} {s['mean']:>10.5g} "
                   f"{s['median']:>10.5g} {s['q1']:>10.5g} {s['q3']:>10.5g}")
        r = evaluation.summary(evaluation.residual)
        click.echo(f"    {'residual after T':<30} {r['max']:>10.5g} {r['mean']:>10.5g} "
                   f"{r['median']:>10.5g} {r['q1']:>10.5g} {r['q3']:>10.5g}")
        for method, values in evaluation.costs.items():
            c = evaluation.summary(values)
            click.echo(f"    {method + ' cost':<30} {c['max']:>10.5g} {c['mean']:>10.5g} "
                       f"{c['median']:>10.5g} {c['q1']:>10.5g} {c['q3']:>10.5g}")
