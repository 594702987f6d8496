"""``cosim linearize`` and ``cosim modes``: thin shells over cosim.linearize and cosim.modal.

Registered on the ``cosim`` group by cosim.cli. Both linearize at the equilibrium of the
reference input's start value, through the FMU's Model Exchange interface.
"""

from __future__ import annotations

import json
import warnings

import click
import numpy as np

from cosim.cli_common import parse_assignments

_SET = click.option(
    "--set", "assignments", multiple=True, metavar="NAME=VALUE",
    help="Set a parameter before linearizing (repeatable).",
)


def _linear_model(fmu: str, assignments):
    # python-control takes a second to import: only the commands that need it pay for it
    from cosim.linearize import linear_model
    from cosim.plant import Plant

    values = parse_assignments(assignments)
    with Plant(fmu) as plant:
        plant.set_parameters(values)
        model = plant.model_functions()
        try:
            u = np.array([plant.input.start or 0.0])
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                lin = linear_model(model, u)
        finally:
            model.close()
    for warning in caught:
        click.echo(f"cosim: warning: {warning.message}", err=True)
    return lin


@click.command("linearize")
@click.argument("fmu")
@_SET
@click.option("--json", "as_json", is_flag=True, help="Print the model as one JSON object: "
              "names, A, B, C, D, eigenvalues (and M, K with an energy output).")
def linearize_command(fmu, assignments, as_json):
    """State-space model of FMU at the equilibrium of its reference: eigenvalues, frequencies,
    damping ratios; with --json the matrices A, B, C, D (and M, K from the energy output)."""
    from cosim.linearize import contract_dict, eigenvalues

    lin = _linear_model(fmu, assignments)
    if as_json:
        click.echo(json.dumps(contract_dict(lin), indent=2))
        return
    click.echo(str(lin).splitlines()[0])
    click.echo(f"states:  {', '.join(lin.states)}")
    click.echo(f"inputs:  {', '.join(lin.inputs)}")
    click.echo(f"outputs: {', '.join(lin.outputs)}")
    click.echo("equilibrium: " + ", ".join(f"{n}={v:.6g}" for n, v in zip(lin.states, lin.x)))
    if lin.equilibrium is not None:
        click.echo(f"  ({lin.equilibrium.message})")
    click.echo(f"\n{'eigenvalue':>28}  {'natural omega':>13}  {'damped omega':>13}  "
               f"{'natural f':>10}  {'damping':>9}")
    click.echo(f"{'lambda':>28}  {'|lambda|':>13}  {'|Im lambda|':>13}  {'[Hz]':>10}")
    for value in eigenvalues(lin.system):
        omega = abs(value)
        damping = -value.real / omega if omega > 0 else float("nan")
        click.echo(f"{value.real:>13.6g} {value.imag:>+13.6g}j  {omega:>13.6g}  "
                   f"{abs(value.imag):>13.6g}  {omega / (2 * np.pi):>10.4g}  {damping:>9.4g}")
    click.echo("omega in rad/s; natural: |lambda|, the undamped natural frequency of each "
               "eigenvalue; damped: |Im lambda| = natural * sqrt(1 - damping^2), the frequency "
               "the mode rings at (cosim modes shows the frequencies of M and K alone)")
    if lin.mass_stiffness is not None:
        ms = lin.mass_stiffness
        click.echo(f"\nM and K over {', '.join(ms.positions)} "
                   f"(Hessian of {ms.energy_output} at the equilibrium):")
        click.echo(np.array2string(ms.M, precision=6, prefix=""))
        click.echo(np.array2string(ms.K, precision=6, prefix=""))
    for note in lin.notes:
        click.echo(f"note: {note}")


@click.command("modes")
@click.argument("fmu")
@click.option("--output", "output", required=True, metavar="NAME",
              help="The output whose modal weights to compute (e.g. y).")
@_SET
def modes_command(fmu, output, assignments):
    """Modes of FMU at the equilibrium of its reference, seen from output NAME: each mode's
    frequency, damping, modal weight alpha_i (Eq. 27) and observability gamma_i^2 (Eq. 30)."""
    from cosim.modal import modal_analysis

    lin = _linear_model(fmu, assignments)
    click.echo(str(modal_analysis(lin, output)))
