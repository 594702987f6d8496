"""``cosim shaper``: a classic input shaper for one mode, or several convolved, as a shaper file."""

from __future__ import annotations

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
@click.option("-o", "--output", metavar="S.toml", help="Write the shaper file (default: print it).")
def shaper_command(name, frequencies, dampings, tolerance, output):
    """The classic shaper NAME (zv, zvd, zvdd, ei, 2hump_ei, si); several --frequency give one
    shaper per mode, convolved."""
    from cosim.shapers.classic import multi_mode
    from cosim.shapers.filter import write_shaper

    path = output_path(output, (".toml",))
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
    if path is None:
        click.echo(str(shaper))
        return
    provenance = {"classic": name, "frequencies": list(frequencies), "dampings": list(dampings),
                  **({"tolerance": tolerance} if tolerance is not None else {})}
    write_shaper(shaper, path, provenance=provenance)
    click.echo(f"wrote {path}")
