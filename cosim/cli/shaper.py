"""``cosim shaper``: a classic input shaper for one mode, or several convolved, as a shaper file.

The file goes to ``-o S.toml``, or to stdout as TOML with ``-o -`` or whenever stdout is not a
terminal (``cosim shaper zvd --frequency 0.5 > zvd.toml``); the summary then goes to stderr. In a
terminal without ``-o`` the summary alone is printed.
"""

from __future__ import annotations

import sys

import click

from cosim.cli.common import FINITE, output_path
from cosim.errors import BadInput

TOLERANT = ("ei", "2hump_ei", "si")  # the shapers with a vibration tolerance
FREQUENCIES = (1e-6, 1e6)  # Hz: delays from half a microsecond to about six days


@click.command("shaper")
@click.argument("name")
@click.option("--frequency", "frequencies", type=FINITE, multiple=True, required=True,
              metavar="HZ", help="Natural frequency of a mode [Hz]; repeat for several modes.")
@click.option("--damping", "dampings", type=FINITE, multiple=True, metavar="Z",
              help="Damping ratio: one for all modes or one per --frequency (default 0).")
@click.option("--tolerance", "tolerance", type=FINITE, metavar="V",
              help="For ei, 2hump_ei and si: the residual vibration allowed, as a fraction of "
              "the unshaped step's (default 0.05, i.e. 5 %).")
@click.option("-o", "--output", metavar="S.toml", help="Write the shaper file; '-' writes its TOML "
              "to stdout (the default when stdout is not a terminal, as in `> S.toml`).")
def shaper_command(name, frequencies, dampings, tolerance, output):
    """The classic shaper NAME (zv, zvd, zvdd, ei, 2hump_ei, si); several --frequency give one
    shaper per mode, convolved."""
    from cosim.shapers.classic import multi_mode
    from cosim.shapers.filter import shaper_toml, write_shaper

    to_stdout = output == "-" or (output is None and not stdout_is_terminal())
    path = None if to_stdout else output_path(output, (".toml",))
    for frequency in frequencies:
        if not FREQUENCIES[0] <= frequency <= FREQUENCIES[1]:
            raise BadInput(f"--frequency {frequency:g}: must lie between {FREQUENCIES[0]:g} and "
                           f"{FREQUENCIES[1]:g} Hz (a shaper's delays are about 1/(2f))")
    if not dampings:
        dampings = (0.0,) * len(frequencies)
    elif len(dampings) == 1:
        dampings = dampings * len(frequencies)
    elif len(dampings) != len(frequencies):
        raise BadInput(f"give one --damping or one per --frequency ({len(frequencies)}), "
                       f"not {len(dampings)}")
    options = {}
    if tolerance is not None:
        if name not in TOLERANT:
            raise BadInput(f"--tolerance applies to {', '.join(TOLERANT)} only; {name} has no "
                           "vibration tolerance (its residual vibration is zero at the mode)")
        options["vtol"] = tolerance
    shaper = multi_mode(name, zip(frequencies, dampings), **options)
    if path is None and not to_stdout:
        click.echo(str(shaper))
        return
    provenance = {"classic": name, "frequencies": list(frequencies), "dampings": list(dampings),
                  **({"tolerance": tolerance} if tolerance is not None else {})}
    if to_stdout:
        click.echo(shaper_toml(shaper, provenance=provenance), nl=False)
        click.echo(str(shaper), err=True)
        return
    write_shaper(shaper, path, provenance=provenance)
    click.echo(f"wrote {path}")


def stdout_is_terminal() -> bool:
    """Whether stdout is a terminal (a person reading), not a file or a pipe."""
    stream = sys.stdout
    return bool(getattr(stream, "isatty", None) and stream.isatty())
