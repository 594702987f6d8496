"""The ``cosim`` command line: a thin shell over the library. Exit 0 on success, 2 on bad input of
any kind, 1 on a failure after a valid start (README: Commands)."""

from __future__ import annotations

import errno
import os
import signal
import sys

import click

from cosim.cli.common import FINITE, output_path, parse_assignments
from cosim.common.files import is_utf8, shown, write_failure
from cosim.errors import BadInput, CosimError, SimulationFailed


class Group(click.Group):
    """Turns cosim's errors into one line on stderr and the documented exit status."""

    def parse_args(self, ctx, args):
        # an argument that is not UTF-8 (a path in another encoding) is refused before any
        # command runs: cosim prints and writes the paths it is given
        ctx.meta["cosim.not_utf8"] = next((a for a in args if not is_utf8(a)), None)
        # a command's --help starts as fast as cosim --help (see main)
        options = args[:args.index("--")] if "--" in args else args
        ctx.meta["cosim.help"] = any(a in HELP_OPTIONS for a in options)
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
        except BrokenPipeError:
            _quiet_broken_pipe()
            ctx.exit(BROKEN_PIPE)
        except click.UsageError as error:  # click's own would add the usage: one line instead
            where = error.ctx.command_path if error.ctx else ctx.command_path
            click.echo(f"cosim: error: {error.format_message()} (see {where} --help)", err=True)
            ctx.exit(2)
        except (click.exceptions.Exit, click.exceptions.Abort, click.ClickException):
            raise
        except Exception as error:
            if os.environ.get("COSIM_DEBUG"):
                raise
            failure = last_resort(error)
            click.echo(f"cosim: error: {failure}", err=True)
            ctx.exit(failure.exit_code)


def last_resort(error: Exception) -> CosimError:
    """The one line for an exception that reached the command line without being cosim's own:
    what the system refused (a file, the memory, the stack) in words, with exit status 1; any
    other is a fault in cosim itself, said so, with how to see where it happened."""
    if isinstance(error, OSError):
        if error.filename is not None:
            return write_failure(error.filename, error) if error.errno in (
                errno.ENOSPC, errno.EDQUOT) else SimulationFailed(
                f"{shown(error.filename)}: {error.strerror or error}")
        return SimulationFailed(f"the system refused an operation ({error.strerror or error})")
    if isinstance(error, MemoryError):
        return SimulationFailed("out of memory; lower [execution] workers or the samples, or "
                                "run on a machine with more memory")
    if isinstance(error, RecursionError):
        return BadInput("an input is nested too deeply to read (a file of arrays or tables "
                        "within each other thousands deep); simplify it")
    return SimulationFailed(f"cosim stopped on an unexpected {type(error).__name__} ({error}), "
                            "a fault in cosim rather than in its input; set COSIM_DEBUG=1 to "
                            "see where, and please report it")


# The reader of our output went away (``cosim linearize FMU | head``): end quietly, with the
# status a process stopped by SIGPIPE would have.
BROKEN_PIPE = 128 + signal.SIGPIPE if hasattr(signal, "SIGPIPE") else 1


def _quiet_broken_pipe() -> None:
    """Point stdout at the null device so that the interpreter's last flush at exit does not
    fail on the closed pipe a second time."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def _interrupted(signum, frame):
    """Ctrl-C or SIGTERM: end the command as cleanly as Ctrl-C does, once. A second signal
    while it cleans up (ending its workers takes well under two seconds) changes nothing, so
    that the exit is status 130 and one line, never a traceback from the cleanup."""
    for name in ("SIGINT", "SIGTERM"):
        if hasattr(signal, name):
            signal.signal(getattr(signal, name), signal.SIG_IGN)
    raise KeyboardInterrupt


HELP_OPTIONS = ("-h", "--help")


@click.group(cls=Group, context_settings={"help_option_names": list(HELP_OPTIONS)})
# cosim.__version__ (the package is imported before its cli): the same whatever name the
# distribution is installed under
@click.version_option(version=sys.modules["cosim"].__version__, prog_name="cosim")
def main():
    """Design robust input shapers for flexible machines modelled as FMUs."""
    import threading

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _interrupted)
        signal.signal(signal.SIGINT, _interrupted)
    ctx = click.get_current_context()
    if ctx.invoked_subcommand not in _NO_ALGEBRA and not ctx.meta.get("cosim.help"):
        from cosim.runtime import threads

        # results that do not depend on the machine's BLAS threading
        if ctx.invoked_subcommand in _PINNED_IN_SESSION:
            threads.pin_when_computing()
        else:
            threads.pin_to_one_thread()


# Commands that do no linear algebra: they start without loading BLAS and LAPACK (scipy.linalg
# alone takes a quarter of a second), which pinning them to one thread would need.
_NO_ALGEBRA = frozenset({"info"})
# Commands that compute only in a session: pinned as it starts, once its workers are starting
# (cosim.runtime.threads.pin_when_computing), so that loading BLAS and LAPACK here and the
# workers' own start overlap.
_PINNED_IN_SESSION = frozenset({"design", "evaluate"})


def _open(fmu: str, interface: str | None = None):
    from cosim.fmi.plant import Plant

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
        if plant.structural_parameters:
            section("structural parameters (sizes, set in configuration mode)",
                    plant.structural_parameters)
        others = [v for v in plant.arrays if v.causality != "parameter"]
        if others:
            section("arrays of inputs, outputs and states (elements are named x[i], from 1)",
                    others)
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
        _co_simulation_section(plant)


def _co_simulation_section(plant) -> None:
    """What the FMU's Co-Simulation interface declares it can do (cosim.control.interface)."""
    from cosim.control.interface import cs_capabilities

    capabilities = cs_capabilities(plant)
    if capabilities is None:
        return
    click.echo("\nCo-Simulation:")
    for key, value in capabilities.items():
        shown = (("not declared" if value is None else f"{value:g} s") if key ==
                 "fixed internal step" else str(value) if key.endswith("order")
                 else "yes" if value else "no")
        click.echo(f"  {key}: {shown}")


@main.command()
@click.argument("fmu")
@click.option("--set", "assignments", multiple=True, metavar="NAME=VALUE",
              help="Set a parameter (repeatable).")
@click.option("--shaper", "shaper_file", metavar="S.toml", help="Drive the input with this shaper.")
@click.option("--stop-time", type=FINITE, help="End of the run [s] (default: the shaper's end "
              "plus the settle window, so the plot shows what the machine does afterwards).")
@click.option("--settle-window", type=FINITE, metavar="S", help="How long to run past the "
              "shaper's end [s] (default: three periods of the slowest flexible mode).")
@click.option("--final", "final", type=FINITE, default=1.0, show_default=True,
              help="Final value of the reference (the step's height).")
@click.option("--compare-step", is_flag=True, help="Also run the unshaped step and draw it "
              "beside the shaped run (and add its columns to --csv).")
@click.option("--plot-var", "plot_vars", multiple=True, metavar="NAME", help="A variable to "
              "plot (repeatable; default: the input and the outputs).")
@click.option("--interface", type=click.Choice(["CoSimulation", "ModelExchange"]),
              help="Which FMI interface to run (default: Co-Simulation where there is one).")
@click.option("--csv", "csv_file", metavar="F.csv", help="Write the trajectory as CSV, each "
              "column headed with its name and unit.")
@click.option("--plot", "plot_file", metavar="F.png", help="Plot the reference and the outputs "
              "(or the --plot-var variables), axes with their units.")
@click.option("--points", type=click.IntRange(2, 1_000_000), default=601, show_default=True,
              help="Number of trajectory points for --csv and --plot.")
def simulate(fmu, assignments, shaper_file, stop_time, settle_window, final, compare_step,
             plot_vars, interface, csv_file, plot_file, points):
    """One run of FMU: an unshaped step of the input, or the reference shaped by --shaper, run
    on past the shaper's end so that the residual vibration shows."""
    from cosim.common.files import write_atomically
    from cosim.evaluation.look import csv_text, look
    from cosim.shapers.filter import Shaper, read_shaper

    values = parse_assignments(assignments)
    csv_path = output_path(csv_file, (".csv",))
    plot_path = output_path(plot_file, (".png",))
    if stop_time is not None and not stop_time > 0:
        raise BadInput(f"--stop-time must be positive, not {stop_time:g}")
    if settle_window is not None and not settle_window > 0:
        raise BadInput(f"--settle-window must be positive, not {settle_window:g}")
    from cosim.spec.reader import MAX_SECONDS

    for option, seconds in (("--stop-time", stop_time), ("--settle-window", settle_window)):
        if seconds is not None and seconds > MAX_SECONDS:
            raise BadInput(f"{option} must be at most {MAX_SECONDS:g} s, not {seconds:g}")
    if settle_window is not None and stop_time is not None:
        raise BadInput("give --stop-time or --settle-window, not both")
    shaper = read_shaper(shaper_file) if shaper_file else Shaper.step()
    with _open(fmu, interface) as plant:
        inputs = [n for n in values if n in plant.variables
                  and plant.variables[n].causality == "input"]
        if inputs:
            raise BadInput(f"--set {inputs[0]}: {inputs[0]!r} is an input of {plant.name}; give "
                           "the reference's final value with --final")
        plant.set_parameters(values)
        seen = look(plant, shaper, final, points, stop_time, settle_window, compare_step,
                    tuple(plot_vars))
        result = seen.result
        click.echo(f"{plant.model_name}: {shaper.method} reference to {final:g}, "
                   f"{plant.interface}, t = {result.time:g} s")
        if seen.no_equilibrium:  # a bare plant: a constant force keeps it moving
            click.echo(f"  {seen.no_equilibrium} (a constant input keeps the plant moving): "
                       f"ran {seen.window_note}")
        elif seen.window_note:
            click.echo(f"  (ran {seen.window_note})")
        units = seen.units
        for name, value, kind in ([(plant.input.name, result.reference, "input")]
                                  + [(n, v, "output") for n, v in result.outputs.items()]
                                  + [(n, v, "state") for n, v in result.states.items()]):
            unit = f" {units[name]}" if units.get(name) else ""
            click.echo(f"  {name:<10} {value: .9g}{unit}   ({kind})")
        if csv_path:
            write_atomically(csv_path, csv_text(seen))
            click.echo(f"wrote {csv_path}")
        if plot_path:
            from cosim.evaluation.look import plotted
            from cosim.report.figures import png_bytes, trajectory_figure

            title = f"{plant.model_name}: {shaper.method} reference"
            if values:
                title += " (" + ", ".join(f"{k}={v:g}" for k, v in values.items()) + ")"
            names = list(plot_vars) or [plant.input.name, *(v.name for v in plant.outputs)]
            # drawn from a little before t = 0, the input at rest there: a step shows as one
            trajectory, step = plotted(seen, plant.input.name, [v.name for v in plant.outputs])
            figure = trajectory_figure(trajectory, names, plant.input.name, title, units, step,
                                       shaper.final_time)
            write_atomically(plot_path, png_bytes(figure))
            click.echo(f"wrote {plot_path}")


from cosim.cli.design import design_command, evaluate_command  # noqa: E402
from cosim.cli.examples import examples_command  # noqa: E402
from cosim.cli.export import export_command  # noqa: E402
from cosim.cli.linear import linearize_command, modes_command  # noqa: E402
from cosim.cli.shaper import shaper_command  # noqa: E402
from cosim.cli.table import lookup_command, table_command  # noqa: E402

main.add_command(design_command)
main.add_command(evaluate_command)
main.add_command(examples_command)
main.add_command(export_command)
main.add_command(linearize_command)
main.add_command(modes_command)
main.add_command(shaper_command)
main.add_command(table_command)
main.add_command(lookup_command)

