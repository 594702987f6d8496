"""``cosim design`` and ``cosim evaluate``: thin shells over cosim.study.run."""

from __future__ import annotations

import json
import os
from pathlib import Path

import click

from cosim.common.files import LOCK_FILE, FolderLock, check_writable_folder, read_json, shown
from cosim.common.progress import Phases
from cosim.errors import BadInput

CHECKPOINT_FILE = "checkpoint.json"


def _check_out_path(out: Path) -> None:
    """Refuse, before any work, an --out that no folder can be made at: a file, a symbolic link
    that leads nowhere, a place that cannot be written. Missing folders on the way are made
    (cosim.common.files.FolderLock makes them when it takes the folder)."""
    where = f"--out {shown(out)}"
    if out.exists() and not out.is_dir():
        raise BadInput(f"{where}: exists and is not a folder")
    check_writable_folder(out, where)


def _check_out_dir(out: Path, spec, digest: str, force: bool, resume: bool = False) -> None:
    """Refuse, before any work, an --out folder whose contents the design would destroy:
    another spec's results, another spec's interrupted design (its checkpoint; with ``resume``
    the checkpoint is judged by cosim.study.checkpoint.Checkpoint), files that are not cosim's.
    ``--force`` overrides these. Called with the folder locked (its lock file is cosim's)."""
    from cosim.report.outputs import RESULTS_FILE

    where = f"--out {shown(out)}"
    if not out.is_dir() or force:
        return
    previous = _cosim_document(out / RESULTS_FILE, "results")
    if previous and previous.get("spec") != str(spec.path.resolve()):
        raise BadInput(f"{where} holds the results of another spec ({previous.get('spec')}); "
                       "choose another folder or pass --force to overwrite them")
    checkpoint = _cosim_document(out / CHECKPOINT_FILE, "checkpoint")
    if checkpoint and checkpoint.get("digest") != digest and not resume:
        owner = checkpoint.get("spec") or "another spec or FMU, or this spec before it changed"
        raise BadInput(f"{where} holds an interrupted design of {owner} ({CHECKPOINT_FILE}); "
                       "resume it with that spec, choose another folder, or pass --force to "
                       "discard it")
    if (previous is None and checkpoint is None
            and any(p.name != LOCK_FILE for p in out.iterdir())):
        raise BadInput(f"{where} is a folder that holds other files; choose another folder "
                       "or pass --force to write into it")


def _cosim_document(path: Path, what: str) -> dict | None:
    """The JSON object cosim wrote at ``path``, None if there is no such file; anything else
    there is refused."""
    if not path.exists():
        return None
    try:
        document = read_json(path, what)
    except BadInput as error:
        raise BadInput(f"{error}; choose another folder or pass --force to overwrite it") from None
    if not isinstance(document, dict):
        raise BadInput(f"{shown(path)}: not a {what} file cosim wrote (it holds a JSON "
                       f"{type(document).__name__}, not an object); choose another folder or "
                       "pass --force to overwrite it")
    return document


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
    from cosim.report.outputs import RESULTS_FILE
    from cosim.spec.reader import load_spec
    from cosim.study.checkpoint import Checkpoint

    spec = load_spec(spec_file)
    out = Path(out_dir) if out_dir else Path("out") / spec.name
    _check_out_path(out)
    with FolderLock(out, f"--out {shown(out)}"):
        _check_out_dir(out, spec, Checkpoint.digest_of(spec), force, resume=resume)
        study, report, checkpoint = _design(spec, spec_file, out, workers, scheduler, resume,
                                            skip_failed_samples)
        checkpoint.remove()
    click.echo(f"{spec.name}: {len(study.designs)} shapers designed in {study.elapsed:.1f} s "
               f"({study.runs} co-simulations)")
    header, notes = summary_header(spec, bool(study.actuator))
    click.echo(header)
    for label, evaluation in study.evaluations["validation"].items():
        s, r = evaluation.summary(), evaluation.summary(evaluation.residual)
        name = label + (LATE_MARK if _late(evaluation.shaper, spec) else "")
        worst_r, worst_s = evaluation.worst_value("residual"), evaluation.worst_value("performance")
        line = (f"  {name:<24} {worst_r:>12.5g} {r['mean']:>13.5g} {worst_s:>12.5g} "
                f"{s['mean']:>12.5g}")
        if label in study.actuator:
            d = study.actuator[label]
            line += f" {d.peak:>14.5g}"
            if spec.controller.limit is not None:
                line += f" {d.saturated_time:>12.4g}" + ("  short of r at T" if d.short_of_reference else "")
        click.echo(line)
    _late_note([e.shaper for e in study.evaluations["validation"].values()], spec)
    for note in notes:
        click.echo(note)
    click.echo(f"  interface: {study.interface_reason}")
    if study.coupling is not None:
        from cosim.control.loop import coupling_of

        k = study.coupling
        name = coupling_of(spec.fmu, spec.controller, {**spec.parameters, **spec.nominal},
                           k.step)
        click.echo(f"  loop closed at communication points every {k.step:.4g} s"
                   + (f" ({name} coupling)" if name else "") + f": coupling error "
                   f"at T {k.error:.3g} ({k.half_step_error:.3g} at half the step)")
    click.echo(f"wrote {out}/shaper-*.toml, {out / RESULTS_FILE} and {report}")


def _design(spec, spec_file, out, workers, scheduler, resume, skip_failed_samples):
    """The design itself, its files written into ``out`` (which the caller holds locked)."""
    from cosim.report.outputs import write_design
    from cosim.study.checkpoint import Checkpoint
    from cosim.study.run import run_study

    checkpoint = Checkpoint(out / CHECKPOINT_FILE, spec, resume)
    bar = Phases(spec.name)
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
    except BaseException:
        bar.close()
        raise
    try:
        report = write_design(study, out, bar)
    finally:
        bar.close()
    return study, report, checkpoint


# The performance column's heading: the index's own name where it is one short variable, else
# this short name, the expression printed once under the table.
PERFORMANCE_COLUMN = "perf"
_SHORT_NAME = 7  # "mean " + the name fills the column's 12 characters


def performance_column(performance: str) -> str:
    """The design summary's heading for the performance index ``performance``."""
    from cosim.common.expression import parse_expression

    variable = parse_expression(performance).variable
    return variable if variable is not None and len(variable) <= _SHORT_NAME else PERFORMANCE_COLUMN


def summary_header(spec, closed_loop: bool) -> tuple[str, list[str]]:
    """The design summary table's header line, and the notes to print under the table."""
    name = performance_column(spec.performance)
    header = (f"  {'shaper':<24} {'max residual':>12} {'mean residual':>13} "
              f"{'max ' + name:>12} {'mean ' + name:>12}")
    if closed_loop:  # the loop cosim closed: what each shaper asks of the drive
        header += f" {'peak |' + spec.controller.actuator + '|':>14}"
        if spec.controller.limit is not None:
            header += f" {'saturated s':>12}"
    notes = [] if name == spec.performance else [
        f"  {name}: the performance index {spec.performance} at T"]
    return header + ("   (validation samples, the max searched for between them; residual: peak "
                      "|y - y_f| after T)"), notes


LATE_MARK = " \u2020"  # a dagger, as the report marks them


def _late(shaper, spec) -> bool:
    return shaper.final_time > spec.final_time * (1 + 1e-12)


def _late_note(shapers, spec) -> None:
    if any(_late(s, spec) for s in shapers):
        click.echo(f"  {LATE_MARK.strip()} ends after T = {spec.final_time:g} s (classic shapers "
                   "take as long as their modes need): read at its own last impulse, not ranked")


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
@click.option("--no-residual", "no_residual", is_flag=True, help="F at T (and the costs) only: "
              "each run ends at T, without the settle window; the residual after T is not "
              "computed (null in --json).")
@click.option("--workers", type=click.IntRange(1, 256), help="Worker processes.")
@click.option("--scheduler", metavar="ADDRESS", help="Run on this Dask distributed cluster.")
def evaluate_command(spec_file, shaper_files, count, costs, as_json, cycle_time, no_residual,
                     workers, scheduler):
    """Performance of the given shapers over SPEC.toml's uncertainty."""
    from cosim.cli.common import parse_number
    from cosim.report.outputs import jsonable, sample_rows
    from cosim.shapers.filter import read_shaper
    from cosim.spec.reader import load_spec
    from cosim.study.evaluate import evaluate_shapers

    spec = load_spec(spec_file)
    labelled = [(path, read_shaper(path)) for path in shaper_files]
    seconds = None if cycle_time is None else parse_number(cycle_time, "--cycle-time")
    found = evaluate_shapers(spec, labelled, count, costs=costs, cycle_time=seconds,
                             workers=workers, scheduler=scheduler, samples_option="--samples",
                             residual=not no_residual)
    evaluations, rounded, samples = found.evaluations, found.rounded, found.samples
    document = {"shapers": [], "interface": found.interface,
                "interface_reason": found.interface_reason}
    for path, evaluation in zip(shaper_files, evaluations):
        document["shapers"].append({
            "file": str(path),
            "method": evaluation.shaper.method,
            "performance_max": float(evaluation.performance.max()),
            "performance_mean": float(evaluation.performance.mean()),
            "residual_max": None if no_residual else float(evaluation.residual.max()),
            "residual_mean": None if no_residual else float(evaluation.residual.mean()),
            "samples": sample_rows(evaluation, found.sample_set, costs),
        })
    for entry, r in zip(document["shapers"], rounded):
        entry.update(cycle_time=r.cycle_time, largest_shift=r.largest_shift,
                     times=list(r.shaper.times))
    if as_json:
        click.echo(json.dumps(jsonable(document), indent=1))
        return
    names = ", ".join(samples.names)
    labels = distinct_labels(shaper_files)
    click.echo(f"{spec.performance} at the final time over {len(samples)} samples of {names}")
    click.echo(f"  interface: {found.interface_reason}")
    for label, r in zip(labels, rounded):
        click.echo(f"  {label}: {r.describe()}")
    click.echo(f"  {'shaper':<32} {'max':>10} {'mean':>10} {'median':>10} {'q1':>10} {'q3':>10}")
    for label, evaluation in zip(labels, evaluations):
        s = evaluation.summary()
        name = label + (LATE_MARK if _late(evaluation.shaper, spec) else "")
        click.echo(f"  {name:<32} {s['max']:>10.5g} {s['mean']:>10.5g} "
                   f"{s['median']:>10.5g} {s['q1']:>10.5g} {s['q3']:>10.5g}")
        if no_residual:
            click.echo(f"    {'residual after T':<30} not computed (--no-residual: the runs "
                       "end at T)")
        else:
            r = evaluation.summary(evaluation.residual)
            click.echo(f"    {'residual after T':<30} {r['max']:>10.5g} {r['mean']:>10.5g} "
                       f"{r['median']:>10.5g} {r['q1']:>10.5g} {r['q3']:>10.5g}")
        for method, values in evaluation.costs.items():
            c = evaluation.summary(values)
            click.echo(f"    {method + ' cost':<30} {c['max']:>10.5g} {c['mean']:>10.5g} "
                       f"{c['median']:>10.5g} {c['q1']:>10.5g} {c['q3']:>10.5g}")
    _late_note([e.shaper for e in evaluations], spec)


def distinct_labels(paths) -> list[str]:
    """Each shaper file's row label: its name, or as many of its last folders as tell it apart
    from the others (``a/shaper-modal.toml`` and ``b/shaper-modal.toml``). The same file given
    twice keeps the same label."""
    parts = [Path(os.path.abspath(p)).parts for p in paths]
    labels = []
    for mine in parts:
        others = {p for p in parts if p != mine}
        depth = 1
        while depth < len(mine) and any(p[-depth:] == mine[-depth:] for p in others):
            depth += 1
        labels.append(shown(os.path.join(*mine[-depth:])))
    return labels
