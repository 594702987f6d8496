"""A spec checked against the FMU it names: every name exists with the right causality, the
methods asked for have what they need (an energy output for M, Model Exchange or identified
modes), and the route each sample's modes take.
"""

from __future__ import annotations

import difflib

from cosim.common.expression import parse_expression
from cosim.errors import BadInput
from cosim.spec.model import MASS_METHODS, MODAL_METHODS, Spec
from cosim.spec.schema import Reader


def modes_route(spec: Spec, plant) -> str:
    """Where the samples' modes come from: the spec's ``modes``, else "linearized" for an FMU
    with Model Exchange and "identified" for a Co-Simulation-only one."""
    if spec.modes is not None:
        return spec.modes
    return "linearized" if "ModelExchange" in plant.kinds else "identified"


def check_against(spec: Spec, plant, methods: tuple[str, ...] | None = None) -> None:
    """Check the spec's names and ranges against the plant it names (a cosim.fmi.plant.Plant, or the
    cosim.control.loop.ClosedLoop around it where the spec has a controller), and that the plant
    gives what ``methods`` (default: the spec's) need."""
    methods = spec.methods if methods is None else methods
    reader = Reader(spec.path, spec.extra.get("text", ""))
    if spec.controller is not None and not getattr(plant, "closed_loop", False):
        from cosim.control.loop import ClosedLoop, ControllerError

        try:
            plant = ClosedLoop(plant, spec.controller, spec.energy)
        except ControllerError as error:
            reader.fail("controller", error.key, str(error))
    _check_plant_names(reader, spec, plant)
    _check_methods(reader, spec, plant, methods)
    _check_parameters(reader, spec, plant)
    _check_energy(reader, spec, plant)


def _known(reader: Reader, plant, table: str, key: str, name: str, causality) -> None:
    """Refuse ``name`` (the value of ``table.key``) where the plant has no such variable."""
    try:
        plant.variable(name, causality)
    except BadInput as error:
        reader.fail(table, key, str(error))


def _check_plant_names(reader: Reader, spec: Spec, plant) -> None:
    """``[plant]``'s names: the input (or the plant's one real input), the output and
    performance expressions over outputs and states, and the energy output."""
    if spec.input is not None:
        _known(reader, plant, "plant", "input", spec.input, "input")
    else:
        try:
            _ = plant.input  # the FMU's one real input, or a BadInput saying why not
        except BadInput as error:
            reader.fail("plant", None, f"{error}; name it with 'input'")
    readable = [*plant.states, *(v.name for v in plant.outputs)]
    for key, text in (("output", spec.output), ("performance", spec.performance)):
        try:
            expression = parse_expression(text)
            for name in expression.plant_names:
                if name in plant.variables and name not in readable:
                    raise BadInput(f"{name!r} in {plant.name} is a "
                                   f"{plant.variables[name].causality} variable, not output or state")
            expression.check_names(readable, f"{plant.name}'s outputs and states")
        except BadInput as error:
            reader.fail("plant", key, str(error))
    outputs = [v.name for v in plant.outputs]
    if spec.energy is not None and spec.energy not in outputs:
        close = difflib.get_close_matches(spec.energy, outputs, n=1)
        hint = f"did you mean {close[0]!r}?" if close else "leave 'energy' out if there is none"
        reader.fail("plant", "energy", f"{plant.name} has no output {spec.energy!r}; {hint}")


def _check_methods(reader: Reader, spec: Spec, plant, methods: tuple[str, ...]) -> None:
    """The modes route the modal methods take is open to the plant, and the methods that need
    M (Eqs. 17, 31) have it: linearized modes and an energy output."""
    modal = [m for m in methods if m in MODAL_METHODS]
    route = modes_route(spec, plant)
    if modal and route == "linearized" and "ModelExchange" not in plant.kinds:
        reader.fail("plant", "modes", f"linearized modes need Model Exchange, and {plant.name} "
                    "offers Co-Simulation only: use modes = \"identified\" (the default for it)")
    needs_mass = [m for m in methods if m in MASS_METHODS]
    verb = "methods need" if len(needs_mass) > 1 else "method needs"
    if needs_mass and route == "identified":
        reader.fail("design", "methods", f"the {' and '.join(needs_mass)} {verb} M, which "
                    "identified modes (seen from the output alone) do not give: use modal or "
                    "direct, or modes = \"linearized\" with an energy output and Model Exchange")
    if spec.energy is None and needs_mass:
        reader.fail("design", "methods", f"the {' and '.join(needs_mass)} {verb} M, which comes "
                    "from an energy output, and [plant] names none: name the closed loop's "
                    "energy output with 'energy', or use modal or direct, which do without it")


def _check_parameters(reader: Reader, spec: Spec, plant) -> None:
    """The fixed parameters are the plant's and take their values; the uncertain ones are its
    parameters and their ranges stay inside the min and max it declares."""
    variables = getattr(plant, "variables", {})

    def sizes_first(item) -> bool:  # structural parameters give the arrays their shapes
        variable = variables.get(item[0])
        return variable is None or variable.causality != "structuralParameter"

    for name, value in sorted(spec.parameters.items(), key=sizes_first):
        _known(reader, plant, "parameters", name, name, ("parameter", "structuralParameter"))
        try:
            plant.set_parameters({name: value})
        except BadInput as error:
            reader.fail("parameters", name, str(error))
    for parameter in spec.uncertain:
        try:
            variable = plant.variable(parameter.name, "parameter")
        except BadInput as error:
            reader.fail("uncertainty.parameters", parameter.name, str(error))
        for bound in (parameter.low, parameter.high):
            if (variable.min is not None and bound < variable.min) or (
                variable.max is not None and bound > variable.max
            ):
                low = "-inf" if variable.min is None else f"{variable.min:g}"
                high = "inf" if variable.max is None else f"{variable.max:g}"
                reader.fail(f"uncertainty.parameters.{parameter.name}", "range",
                            f"[{parameter.low:g}, {parameter.high:g}] reaches outside "
                            f"{parameter.name}'s declared range [{low}, {high}] in "
                            f"{plant.path.name}")


def _check_energy(reader: Reader, spec: Spec, plant) -> None:
    """The output named ``energy`` is an energy: near the equilibrium of the FMU's own start
    values its Hessian in the rates (the mass matrix M of Eqs. 19-22) is positive definite. An
    output that is not (a rate, a position) is refused here, naming the key, before any work;
    where the check cannot be made (no Model Exchange, a closed loop, a model the linearization
    refuses) the samples' own linearizations judge it later."""
    if (spec.energy is None or getattr(plant, "closed_loop", False)
            or modes_route(spec, plant) != "linearized" or "ModelExchange" not in plant.kinds):
        return
    import warnings

    import numpy as np

    from cosim.modes.linearize import mass_stiffness

    try:
        model = plant.model_functions(spec.energy)
        try:
            if not model.positions:
                return
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                M = mass_stiffness(model).M
        finally:
            model.close()
    except Exception:  # whatever fails here fails again in the design, its sample named
        return
    try:
        np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        reader.fail("plant", "energy", f"{spec.energy!r} is not an energy of {plant.name}: its "
                    "second derivatives in the rates (the mass matrix) are not positive "
                    "definite; name the output that is the total mechanical energy, or leave "
                    "'energy' out and use modal or direct")
