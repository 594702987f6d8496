"""``cosim linearize`` and ``cosim modes``: thin shells over cosim.modes.linearize and cosim.modes.modal.

Registered on the ``cosim`` group by cosim.cli. Both linearize at the equilibrium of a value of
the input (``--reference``, default 0), through the FMU's Model Exchange interface; M and K come
only from an energy output named with ``--energy``.
"""

from __future__ import annotations

import difflib
import json
import warnings

import click

from cosim.cli.common import parse_assignments, parse_number
from cosim.errors import BadInput

_SET = click.option(
    "--set", "assignments", multiple=True, metavar="NAME=VALUE",
    help="Set a parameter before linearizing (repeatable).",
)
_REFERENCE = click.option(
    "--reference", "reference", default="0", show_default=True, metavar="R",
    help="Linearize at the equilibrium of this value of the input.",
)
_ENERGY = click.option(
    "--energy", "energy", metavar="NAME",
    help="The closed loop's energy output; its Hessian gives M and K (Eq. 33).",
)


def _linear_model(fmu: str, assignments, reference: str, energy: str | None,
                  with_outputs: bool = False):
    # python-control takes a second to import: only the commands that need it pay for it
    import numpy as np

    from cosim.fmi.plant import Plant
    from cosim.modes.linearize import linear_model

    values = parse_assignments(assignments)
    r = parse_number(reference, "--reference")
    with Plant(fmu) as plant:
        inputs = [n for n in values if n in plant.variables
                  and plant.variables[n].causality == "input"]
        if inputs:
            raise BadInput(f"--set {inputs[0]}: {inputs[0]!r} is an input of {plant.name}; "
                           f"linearize at another value of it with --reference")
        if energy is not None:
            outputs = [v.name for v in plant.outputs]
            if energy not in outputs:
                close = difflib.get_close_matches(energy, outputs, n=1)
                hint = f"; did you mean {close[0]!r}?" if close else f"; outputs: {', '.join(outputs)}"
                raise BadInput(f"--energy {energy}: {plant.name} has no output {energy!r}{hint}")
        plant.set_parameters(values)
        model = plant.model_functions(energy)
        try:
            u = np.array([r])
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                lin = linear_model(model, u, energy=energy is not None)
            y0 = model.output_values(lin.x, u) if with_outputs else None
        finally:
            model.close()
    for warning in caught:
        click.echo(f"cosim: warning: {warning.message}", err=True)
    return (lin, y0, r) if with_outputs else lin


@click.command("linearize")
@click.argument("fmu")
@_SET
@_REFERENCE
@_ENERGY
@click.option("--json", "as_json", is_flag=True, help="Print the model as one JSON object: "
              "names, A, B, C, D, eigenvalues (and M, K with --energy).")
def linearize_command(fmu, assignments, reference, energy, as_json):
    """State-space model of FMU at the equilibrium of its reference: eigenvalues, frequencies,
    damping ratios; with --json the matrices A, B, C, D (and M, K from the energy output)."""
    import numpy as np

    from cosim.modes.linearize import eigenvalues, json_document

    lin = _linear_model(fmu, assignments, reference, energy)
    if as_json:
        click.echo(json.dumps(json_document(lin), indent=2))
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
    # the frequencies of M and K alone exist only where an energy output gave M and K
    alone = (" (cosim modes shows the frequencies of M and K alone)"
             if lin.mass_stiffness is not None else "")
    click.echo("omega in rad/s; natural: |lambda|, the undamped natural frequency of each "
               "eigenvalue; damped: |Im lambda| = natural * sqrt(1 - damping^2), the frequency "
               f"the mode rings at{alone}")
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
              help="The output (or an expression over outputs and states) whose modes to show.")
@_SET
@_REFERENCE
@_ENERGY
def modes_command(fmu, output, assignments, reference, energy):
    """Modes of FMU at the equilibrium of the reference, seen from output NAME: each mode's
    frequency and damping; with --energy also its modal weight alpha_i (Eq. 27) and
    observability gamma_i^2 (Eq. 30), which need M."""
    import numpy as np

    from cosim.common.expression import parse_expression
    from cosim.modes.modal import modal_analysis
    from cosim.modes.model import output_row
    from cosim.modes.output_modes import check_row, from_linearization

    expression = parse_expression(output)
    lin, y0, r = _linear_model(fmu, assignments, reference, energy, with_outputs=True)
    known = [*lin.states, *lin.outputs]
    if expression.variable is not None and expression.variable not in lin.outputs:
        raise BadInput(f"--output: {output!r} is not an output of the model; outputs: "
                       f"{', '.join(lin.outputs)}")
    expression.check_names(known, "the model's outputs and states")
    row = output_row(lin, expression, y0, r)
    check_row(row, np.asarray(lin.system.C, dtype=float), output)
    if energy is not None:
        click.echo(str(modal_analysis(lin, output, row=row)))
        return
    click.echo(str(from_linearization(np.asarray(lin.system.A, dtype=float), row, lin.states,
                                      output)))
    click.echo("(no --energy: the modal weights alpha_i and gamma_i^2 need M; the modal method "
               "uses each mode's residual amplitude in the output instead)")
