"""``cosim export``: a shaper file as source for a machine controller or as a table; a thin
shell over cosim.shapers.export."""

from __future__ import annotations

import click

from cosim.cli.common import output_path, parse_number

SUFFIXES = {"c": (".h",), "st": (".st",), "csv": (".csv",), "json": (".json",)}


@click.command("export")
@click.argument("shaper_file", metavar="SHAPER.toml")
@click.option("--format", "form", type=click.Choice(["c", "st", "csv", "json"]), required=True,
              help="c: a C header with the filter; st: an IEC 61131-3 Structured Text function "
              "block (TwinCAT, CODESYS, ...); csv or json: the impulse table.")
@click.option("--cycle-time", "cycle_time", metavar="TS", help="The controller's cycle time in "
              "seconds: impulse times are rounded to whole cycles (needed for c and st).")
@click.option("--name", "name", metavar="NAME", help="c: the prefix of every identifier "
              "(NAME_filter, NAME_reset, NAME_step) and of the include guard (NAME_SHAPER_H); "
              "default: the shaper file's stem and method. st: the function block's name "
              "(default FB_Shaper_ and the method).")
@click.option("--st-type", "real", type=click.Choice(["LREAL", "REAL"]), default="LREAL",
              show_default=True, help="st: the block's number type; REAL (single precision) "
              "for PLCs without LREAL.")
@click.option("-o", "--output", "output_file", metavar="FILE", help="Write to FILE instead of "
              "printing.")
def export_command(shaper_file, form, cycle_time, name, real, output_file):
    """Turn a shaper file into a filter a controller runs once per cycle, or a table.

    The filter takes the unshaped reference each cycle and gives the shaped one: a step becomes
    the shaper's staircase. With --cycle-time each impulse moves to the nearest whole cycle;
    impulses on the same cycle are merged, so the amplitudes keep their sum, and the largest
    shift is printed on stderr. The files name the shaper file, never its folders.
    """
    from cosim.common.files import write_atomically
    from cosim.shapers.export import export
    from cosim.shapers.filter import read_shaper

    ts = None if cycle_time is None else parse_number(cycle_time, "--cycle-time")
    path = output_path(output_file, SUFFIXES[form])
    shaper = read_shaper(shaper_file)
    text, rounded = export(shaper, form, ts, source=str(shaper_file), name=name,
                           real=real)
    if rounded is not None:
        click.echo(f"cosim: {rounded.describe()}", err=True)
    if path is None:
        click.echo(text, nl=False)
    else:
        write_atomically(path, text)
        click.echo(f"wrote {path}", err=True)
