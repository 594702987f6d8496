"""``cosim table`` and ``cosim lookup``: thin shells over cosim.lookup.tables."""

from __future__ import annotations

from pathlib import Path

import click

from cosim.cli.common import output_path, parse_number
from cosim.common.progress import Phases
from cosim.errors import BadInput

MAX_COUNT = 1000  # values of one axis; the table's whole work is bounded by [execution] max_work


def parse_range(text: str, option: str) -> list[float]:
    """``START:STOP:COUNT`` -> COUNT values from START to STOP inclusive (as numpy.linspace), or a
    single number -> [number]; BadInput naming ``option`` for anything else."""
    parts = text.split(":")
    if len(parts) == 1:
        return [_number(parts[0], option, text)]
    if len(parts) != 3:
        raise BadInput(f"{option} {text!r}: expected START:STOP:COUNT (e.g. 6:12:7) or a number")
    start, stop = _number(parts[0], option, text), _number(parts[1], option, text)
    try:
        count = int(parts[2])
    except ValueError:
        raise BadInput(f"{option} {text!r}: COUNT {parts[2].strip()!r} is not a whole "
                       "number") from None
    if count < 1:
        raise BadInput(f"{option} {text!r}: COUNT must be at least 1, not {count}")
    if count > MAX_COUNT:
        raise BadInput(f"{option} {text!r}: COUNT must be at most {MAX_COUNT:,} (each value "
                       "is a design of its own)")
    if count == 1 and start != stop:
        raise BadInput(f"{option} {text!r}: COUNT 1 would drop STOP; give a single number")
    if count > 1 and start == stop:
        raise BadInput(f"{option} {text!r}: START equals STOP, so the {count} values would repeat")
    if count == 1:
        return [start]
    step = (stop - start) / (count - 1)
    values = [start + i * step for i in range(count - 1)] + [stop]
    return [round(v, 12) for v in values]  # 6:12:7 gives 6, 7, ..., 12, not 6.999999999


def _number(text: str, option: str, whole: str) -> float:
    return parse_number(text, f"{option} {whole!r}")


@click.command("table")
@click.argument("spec_file", metavar="SPEC.toml")
@click.option("--final-time", "final_time", required=True, metavar="START:STOP:COUNT",
              help="Final times T [s]: COUNT values from START to STOP inclusive, or one number.")
@click.option("--distance", metavar="START:STOP:COUNT", help="Move distances d = final - initial, "
              "as --final-time (default: the spec's own move).")
@click.option("--method", "methods", multiple=True, metavar="NAME",
              help="Design method (repeatable; default: the spec's methods).")
@click.option("-o", "--output", metavar="TABLE.toml",
              help="Where to write the table (default: out/<spec name>-table.toml).")
@click.option("--workers", type=click.IntRange(1, 256), help="Worker processes (default: the "
              "spec's [execution] workers).")
@click.option("--scheduler", metavar="ADDRESS", help="Run on this Dask distributed cluster.")
@click.option("--rounds", type=click.IntRange(0, 10), default=2, show_default=True,
              help="Exchange rounds adding the validation samples a design leaves worst (as "
              "cosim design runs).")
def table_command(spec_file, final_time, distance, methods, output, workers, scheduler, rounds):
    """A lookup table of minimax designs over manoeuvres (final time, distance): one shaper per
    manoeuvre and method, all designed at once over the workers."""
    from cosim.common.files import check_writable_folder
    from cosim.lookup.tables import check_axis, design_table, write_table
    from cosim.spec.reader import MAX_SECONDS, load_spec

    final_times = check_axis("--final-time", parse_range(final_time, "--final-time"), True)
    distances = (None if distance is None else
                 check_axis("--distance", parse_range(distance, "--distance"), False))
    path = output_path(output, (".toml",))
    spec = load_spec(spec_file)
    if path is None:
        path = Path("out") / f"{spec.name}-table.toml"
        if path.parent.exists() and not path.parent.is_dir():
            raise BadInput(f"{path.parent}: exists and is not a folder")
        check_writable_folder(path.parent, str(path))
    if final_times[-1] > MAX_SECONDS:
        raise BadInput(f"--final-time: must be at most {MAX_SECONDS:g} s, not {final_times[-1]:g}")
    bar = Phases(f"table {spec.name}")
    try:
        table = design_table(spec, final_times, distances, methods or None, workers=workers,
                             scheduler=scheduler, progress=bar, rounds=rounds)
    finally:
        bar.close()
    path.parent.mkdir(parents=True, exist_ok=True)
    write_table(table, path)
    click.echo(f"{spec.name}: {len(table.entries)} shapers for {len(table.final_times)} final "
               f"times x {len(table.distances)} distances x {len(table.methods)} method(s)")
    click.echo(f"  {'method':<14} {'T [s]':>8} {'d':>8} {'worst cost':>12} {'max residual':>13}"
               "   (residual: peak |y - y_f| after T, validation samples)")
    for e in table.entries:
        flag = "" if e.converged else "  (did not converge)"
        click.echo(f"  {e.method:<14} {e.final_time:>8g} {e.distance:>8g} {e.worst_cost:>12.5g}"
                   f" {e.residual:>13.5g}{flag}")
    click.echo(f"wrote {path}")


@click.command("lookup")
@click.argument("table_file", metavar="TABLE.toml")
@click.option("--final-time", "final_time", required=True, metavar="T",
              help="The manoeuvre's final time [s].")
@click.option("--distance", metavar="D", help="The move distance (needed when the "
              "table has several).")
@click.option("--method", metavar="NAME", help="The design method (needed when the table has "
              "several).")
@click.option("-o", "--output", metavar="S.toml", help="Write the shaper file (default: print it).")
def lookup_command(table_file, final_time, distance, method, output):
    """The shaper TABLE.toml gives for a manoeuvre: the entry itself, interpolated between
    entries, or the nearest entry, and which."""
    from cosim.lookup.tables import lookup, read_table
    from cosim.shapers.filter import write_shaper

    path = output_path(output, (".toml",))
    final_time = _number(final_time, "--final-time", final_time)
    if not final_time > 0:
        raise BadInput(f"--final-time must be positive, not {final_time:g}")
    if distance is not None:
        distance = _number(distance, "--distance", distance)
    table = read_table(table_file)
    shaper, how = lookup(table, final_time, distance, method)
    distance = table.distances[0] if distance is None else distance
    click.echo(how)
    shaper = shaper.without_negligible()
    if path is None:
        click.echo(str(shaper))
        return
    write_shaper(shaper, path, lookup={"table": str(Path(table_file).resolve()),
                                       "spec": table.spec, "final_time": final_time,
                                       "distance": distance, "how": how})
    click.echo(f"wrote {path}")
