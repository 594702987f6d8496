"""The ``cosim`` command line: a thin shell over the library. Exit 0 on success, 2 on bad input of
any kind, 1 on a failure after a valid start (CONTRACT: Command line)."""

from __future__ import annotations

import os
import signal
import sys

import click

from cosim.cli_common import FINITE, output_path, parse_assignments
from cosim.errors import BadInput, CosimError
from cosim.files import is_utf8, shown


class _Group(click.Group):
    """Turns cosim's errors into one line on stderr and the contract's exit status."""

    def parse_args(self, ctx, args):
        # an argument that is not UTF-8 (a path in another encoding) is refused before any
        # command runs: cosim prints and writes the paths it is given
        ctx.meta["cosim.not_utf8"] = next((a for a in args if not is_utf8(a)), None)
        return super().parse_args(ctx, args)

    def invoke(self, ctx):
        try:
            bad = ctx.meta.get("cosim.not_utf8")
            if bad is not None:
                raise BadInput(f"the argument {shown(bad)} is not UTF-8; give paths and names "
                               "in UTF-8 (rename the file or folder)")
            return super().invoke(ctx)
        except CosimError as error:
            click.echo(f"cosim: error: {error}", err=True)
            ctx.exit(error.exit_code)
        except KeyboardInterrupt:
            click.echo("cosim: interrupted", err=True)
            ctx.exit(130)
        except click.UsageError as error:  # click's own would add the usage: one line instead
            where = error.ctx.command_path if error.ctx else ctx.command_path
            click.echo(f"cosim: error: {error.format_message()} (see {where} --help)", err=True)
            ctx.exit(2)
        except (click.exceptions.Exit, click.exceptions.Abort, click.ClickException):
            raise
        except Exception as error:
            if os.environ.get("COSIM_DEBUG"):
                raise
            click.echo(
                f"cosim: internal error: {type(error).__name__}: {error} "
                "(set COSIM_DEBUG=1 for the traceback)",
                err=True,
            )
            ctx.exit(1)


def _terminated(signum, frame):
    raise KeyboardInterrupt  # SIGTERM ends a command as cleanly as Ctrl-C does


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="cosim")
def main():
    """Design robust input shapers for flexible machines modelled as FMUs."""
    from cosim.threads import pin_to_one_thread

    signal.signal(signal.SIGTERM, _terminated)
    pin_to_one_thread()  # results that do not depend on the machine's BLAS threading


def _open(fmu: str, interface: str | None = None):
    from cosim.plant import Plant

    return Plant(fmu, interface=interface)


@main.command()
@click.argument("fmu")
def info(fmu):
    """FMI version, kinds, parameters, inputs, outputs, states and default experiment of FMU."""
    with _open(fmu) as plant:
        click.echo(f"{plant.model_name}  (FMI {plant.fmi_version}: {', '.join(plant.kinds)})")
        click.echo(f"file: {plant.path}")

        def section(title, variables):
            click.echo(f"\n{title}:")
            if not variables:
                click.echo("  (none)")
            for variable in variables:
                click.echo(f"  {variable}")

        section("parameters", plant.parameters)
        if plant.calculated_parameters:
            section("calculated parameters", plant.calculated_parameters)
        section("inputs", plant.inputs)
        section("outputs", plant.outputs)
        click.echo("\nstates:")
        derivative_of = {v.derivative_of: v.name for v in plant.variables.values() if v.derivative_of}
        for name in plant.states:
            click.echo(f"  {plant.variables[name]}   (derivative: {derivative_of.get(name, '?')})")
        click.echo("\ndefault experiment:")
        if not plant.default_experiment:
            click.echo("  (none)")
        for key, value in plant.default_experiment.items():
            click.echo(f"  {key.replace('_', ' ')}: {value:g}")


@main.command()
@click.argument("fmu")
@click.option("--set", "assignments", multiple=True, metavar="NAME=VALUE",
              help="Set a parameter (repeatable).")
@click.option("--shaper", "shaper_file", metavar="S.toml", help="Drive the input with this shaper.")
@click.option("--stop-time", type=FINITE, help="End of the run [s] (default: the shaper's final "
              "time, or the FMU's default stop time for a step).")
@click.option("--final", "final", type=FINITE, default=1.0, show_default=True,
              help="Final value of the reference (the step's height).")
@click.option("--interface", type=click.Choice(["CoSimulation", "ModelExchange"]),
              help="Which FMI interface to run (default: Co-Simulation where there is one).")
@click.option("--csv", "csv_file", metavar="F.csv", help="Write the trajectory as CSV.")
@click.option("--plot", "plot_file", metavar="F.png", help="Plot the reference and the outputs.")
@click.option("--points", type=click.IntRange(2, 1_000_000), default=601, show_default=True,
              help="Number of trajectory points for --csv and --plot.")
def simulate(fmu, assignments, shaper_file, stop_time, final, interface, csv_file, plot_file, points):
    """One run of FMU: an unshaped step of the input, or the reference shaped by --shaper."""
    from cosim.files import write_atomically
    from cosim.shaper import Shaper, read_shaper
    from cosim.spec import MAX_SECONDS

    values = parse_assignments(assignments)
    csv_path = output_path(csv_file, (".csv",))
    plot_path = output_path(plot_file, (".png",))
    if stop_time is not None and not stop_time > 0:
        raise BadInput(f"--stop-time must be positive, not {stop_time:g}")
    if stop_time is not None and stop_time > MAX_SECONDS:
        raise BadInput(f"--stop-time must be at most {MAX_SECONDS:g} s, not {stop_time:g}")
    shaper = read_shaper(shaper_file) if shaper_file else Shaper.step()
    with _open(fmu, interface) as plant:
        plant.set_parameters(values)
        wanted = points if (csv_path or plot_path) else None
        result = plant.run(shaper, stop_time=stop_time, final=final, trajectory=wanted)
        click.echo(f"{plant.model_name}: {shaper.method} reference to {final:g}, "
                   f"{plant.interface}, t = {result.time:g} s")
        click.echo(f"  {plant.input.name:<10} {result.reference: .9g}")
        for name, value in result.outputs.items():
            click.echo(f"  {name:<10} {value: .9g}   (output)")
        for name, value in result.states.items():
            click.echo(f"  {name:<10} {value: .9g}   (state)")
        if csv_path:
            trajectory = result.trajectory
            lines = [",".join(trajectory.dtype.names)]
            lines += [",".join(f"{value:.12g}" for value in row) for row in trajectory]
            write_atomically(csv_path, "\n".join(lines) + "\n")
            click.echo(f"wrote {csv_path}")
        if plot_path:
            from cosim.figures import png_bytes, trajectory_figure

            title = f"{plant.model_name}: {shaper.method} reference"
            if values:
                title += " (" + ", ".join(f"{k}={v:g}" for k, v in values.items()) + ")"
            figure = trajectory_figure(result.trajectory, plant.input.name,
                                       [v.name for v in plant.outputs], title)
            write_atomically(plot_path, png_bytes(figure))
            click.echo(f"wrote {plot_path}")


from cosim.cli_design import design_command, evaluate_command  # noqa: E402
from cosim.cli_export import export_command  # noqa: E402
from cosim.cli_linear import linearize_command, modes_command  # noqa: E402
from cosim.cli_shaper import shaper_command  # noqa: E402
from cosim.cli_table import lookup_command, table_command  # noqa: E402

main.add_command(design_command)
main.add_command(evaluate_command)
main.add_command(export_command)
main.add_command(linearize_command)
main.add_command(modes_command)
main.add_command(shaper_command)
main.add_command(table_command)
main.add_command(lookup_command)


if __name__ == "__main__":
    sys.exit(main())
