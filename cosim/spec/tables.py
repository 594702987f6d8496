"""The spec's tables, one reader each: ``[plant]``, ``[parameters]``, ``[uncertainty]`` with its
``[uncertainty.parameters.*]``, ``[controller]``, ``[manoeuvre]``, ``[filter]``, ``[design]`` and
``[execution]``, and the checks that span tables (the samples and the design's work against the
``[execution]`` limits). Each reader takes the ``Reader`` and the table as ``SCHEMA`` checked
it, bounds every value, and returns the ``Spec`` fields the table gives; cosim.spec.reader.load_spec
calls them in the order in which their mistakes are reported.
"""

from __future__ import annotations

import difflib
import math
from pathlib import Path

from cosim.common.arrays import array_value
from cosim.common.expression import parse_expression
from cosim.common.files import shown
from cosim.control import controller as control
from cosim.errors import BadInput
from cosim.runtime.status import MIN_WORKER_MEMORY
from cosim.shapers.export import MAX_HISTORY
from cosim.shapers.filter import read_shaper
from cosim.spec import workload
from cosim.spec.model import DISTRIBUTIONS, METHODS, MODE_ROUTES, SAMPLINGS, UncertainParameter
from cosim.spec.schema import NUMBER, Reader, finite, short

# Hard bounds of keys with no use beyond them (the work they cause has its own, raisable limits).
SEED_LIMIT = 2**63 - 1  # numpy's and scipy's generators take seeds from 0 to here
MAX_IMPULSES = 1000
MAX_ITERATIONS = 1_000_000
MAX_SECONDS = 1e6  # final_time and time_limit: 11.6 days
# A normal distribution's mean may lie outside the range, but not so far that every sample's
# probability density is negligible (beyond about 38 std it is 0 in double precision).
MEAN_REACH = 10.0


# The schema: table -> key -> (type, required, default). Types are checked as TOML gives them.
SCHEMA: dict[str, dict[str, tuple]] = {
    "plant": {
        "fmu": (str, True, None),
        "input": (str, False, None),
        "output": (str, True, None),
        "performance": (str, True, None),
        "energy": (str, False, None),
        "interface": (str, False, None),
        "tolerance": (NUMBER, False, None),
        "modes": (str, False, None),
    },
    "parameters": {},  # free names, numbers; checked against the FMU
    "uncertainty": {
        "sampling": (str, False, "grid"),
        "samples": (int, False, 9),
        "seed": (int, False, 0),
        "validation_factor": (int, False, 4),
        "parameters": (dict, True, None),
    },
    "manoeuvre": {
        "initial": (NUMBER, False, 0.0),
        "final": (NUMBER, False, 1.0),
        "final_time": (NUMBER, True, None),
        "settle_window": (NUMBER, False, None),
        "settle_band": (NUMBER, False, 0.02),
        "cycle_time": (NUMBER, False, None),
    },
    "filter": {
        "impulses": (int, True, None),
        "amplitude_bounds": (list, False, [0.0, 1.0]),
        "min_spacing": (NUMBER, False, 0.0),
    },
    "design": {
        "methods": (list, False, ["energy", "modal", "observability"]),
        "direct_with_energy": (bool, False, None),  # gone; named only to say so
        "baselines": (list, False, []),
        "starts": (int, False, 6),
        "seed": (int, False, 0),
        "tolerance": (NUMBER, False, 1e-10),
        "max_iterations": (int, False, 200),
    },
    "execution": {
        "workers": (int, False, 2),
        "time_limit": (NUMBER, False, 60.0),
        "skip_failed_samples": (bool, False, False),
        "superposition": (str, False, "auto"),
        "max_samples": (int, False, workload.MAX_SAMPLES),
        "max_work": (int, False, workload.MAX_WORK),
        "max_memory": (int, False, workload.MAX_MEMORY),
        "max_worker_memory": (int, False, None),
    },
    "controller": {},  # cosim.control.controller.read_controller checks it
}
_UNCERTAIN_KEYS = {"range": (list, True, None), "nominal": (NUMBER, False, None),
                   "distribution": (str, False, "uniform"), "mean": (NUMBER, False, None),
                   "std": (NUMBER, False, None)}
# The tables SCHEMA checks key by key; [parameters] and [controller] have readers of their own.
CHECKED = ("plant", "uncertainty", "manoeuvre", "filter", "design", "execution")


def check_tables(reader: Reader, document: dict) -> dict[str, dict]:
    """Refuse a table the spec does not know, then check each of the ``CHECKED`` tables against
    its schema; their values, defaults filled in."""
    for name in document:
        if name not in SCHEMA:
            close = difflib.get_close_matches(name, list(SCHEMA), n=1)
            hint = f"; did you mean [{close[0]}]?" if close else f"; known tables: {', '.join(SCHEMA)}"
            reader.fail(name, None, f"unknown table{hint}")
    return {name: reader.table(document.get(name, {}), name, SCHEMA[name]) for name in CHECKED}


def read_parameters(reader: Reader, fixed) -> dict[str, float]:
    """``[parameters]``: the plant's fixed parameters, NAME = finite number, or a whole FMI 3
    array as a TOML array (nested for matrices: a list of rows); an element is a key of its
    own, quoted: ``"A[2,1]" = -4.0``."""
    if not isinstance(fixed, dict):
        reader.fail("parameters", None, "must be a table of NAME = VALUE")
    parameters = {}
    for key, value in fixed.items():
        if isinstance(value, list):
            try:
                parameters[key] = array_value(value, "an array")
            except BadInput as error:
                reader.fail("parameters", key, str(error).removeprefix("an array: "))
            continue
        if isinstance(value, bool) or not isinstance(value, NUMBER) or not finite(value):
            reader.fail("parameters", key, f"must be a finite number or an array of them, not "
                        f"{short(value)}")
        parameters[key] = float(value)
    return parameters


def read_plant(reader: Reader, plant: dict, folder: Path) -> dict:
    """``[plant]``: the FMU (a file, relative to the spec's ``folder``), the expressions
    ``output`` and ``performance``, and the optional interface, modes route and tolerance."""
    for key in ("output", "performance"):
        try:
            parse_expression(plant[key])
        except BadInput as error:
            reader.fail("plant", key, str(error))
    fmu = (folder / plant["fmu"]).resolve()
    if not fmu.exists():
        reader.fail("plant", "fmu", f"FMU file {shown(fmu)} not found")
    if not fmu.is_file():
        reader.fail("plant", "fmu", f"{shown(fmu)} is not a regular file (a folder, device or "
                    "FIFO), so it cannot be an FMU")
    if plant["interface"] not in (None, "CoSimulation", "ModelExchange"):
        reader.fail("plant", "interface", "must be \"CoSimulation\" or \"ModelExchange\"")
    if plant["modes"] not in (None, *MODE_ROUTES):
        reader.fail("plant", "modes", 'must be "identified" (from co-simulated responses) or '
                    '"linearized" (from a linearization through Model Exchange)')
    if plant["tolerance"] is not None and not 0 < plant["tolerance"] < 1:
        reader.fail("plant", "tolerance", "must lie between 0 and 1")
    names = ("input", "output", "performance", "energy", "modes", "interface", "tolerance")
    return {"fmu": fmu, **{key: plant[key] for key in names}}


def read_uncertain(reader: Reader, entries: dict, parameters: dict) -> tuple[UncertainParameter, ...]:
    """``[uncertainty.parameters.*]``: the uncertain parameters, the box of Eq. 15; at least one,
    and none of them also fixed in ``[parameters]``."""
    uncertain = tuple(_uncertain(reader, name, entry, parameters) for name, entry in entries.items())
    if not uncertain:
        reader.fail("uncertainty.parameters", None, "name at least one uncertain parameter")
    return uncertain


def _uncertain(reader: Reader, name: str, entry, parameters: dict) -> UncertainParameter:
    """``[uncertainty.parameters.NAME]``: its range, its nominal value inside it (by default the
    middle) and the distribution that weights its samples."""
    table = f"uncertainty.parameters.{name}"
    if not isinstance(entry, dict):
        reader.fail("uncertainty.parameters", name, "must be a table with a 'range'")
    values = reader.table(entry, table, _UNCERTAIN_KEYS)
    low, high = _range(reader, table, values["range"])
    nominal = values["nominal"] if values["nominal"] is not None else 0.5 * (low + high)
    if not low <= nominal <= high:
        reader.fail(table, "nominal", f"{nominal:g} lies outside the range [{low:g}, {high:g}]")
    distribution = values["distribution"]
    if distribution not in DISTRIBUTIONS:
        reader.fail(table, "distribution", f"must be one of {', '.join(DISTRIBUTIONS)}")
    mean, std = _mean_and_std(reader, table, values, (low, high), nominal)
    if name in parameters:
        reader.fail(table, None, f"{name!r} is also given a fixed value in [parameters]")
    return UncertainParameter(name, low, high, float(nominal), distribution,
                              mean, None if std is None else float(std))


def _range(reader: Reader, table: str, bounds: list) -> tuple[float, float]:
    """An uncertain parameter's ``range``: low below high, its width a finite double."""
    low, high = reader.pair(table, "range", bounds)
    if not low < high:
        reader.fail(table, "range", f"low must be below high, not {bounds!r}")
    if not math.isfinite(high - low):
        reader.fail(table, "range", f"{bounds!r} is wider than a double can hold")
    return low, high


def _mean_and_std(reader: Reader, table: str, values: dict, bounds: tuple[float, float], nominal):
    """The mean and std of a normal distribution (the samples' weights, the remark after Eq. 18):
    the mean by default the nominal value and at most MEAN_REACH std outside the range, the std
    positive. A uniform distribution takes neither: (None, None)."""
    mean, std = values["mean"], values["std"]
    if values["distribution"] != "normal":
        for key in ("mean", "std"):
            if values[key] is not None:
                reader.fail(table, key, 'applies to distribution = "normal" only')
        return mean, std
    low, high = bounds
    mean = nominal if mean is None else float(mean)
    if std is None or not std > 0:
        reader.fail(table, "std", "a normal distribution needs a positive std")
    outside = max(low - mean, mean - high, 0.0) / std
    if outside > MEAN_REACH:
        reader.fail(table, "mean", f"{mean:g} lies {outside:.3g} std outside the range "
                    f"[{low:g}, {high:g}], so every sample would be all but impossible "
                    f"(at most {MEAN_REACH:g} std outside)")
    return mean, std


def read_controller(reader: Reader, raw, plant_input: str | None, uncertain, final_time: float):
    """``[controller]`` (``raw``, None where the spec has none) as
    cosim.control.controller.read_controller reads it. With it the shaper drives the
    controller's reference, so ``[plant] input`` is not given, and uncertain gains must stay
    positive."""
    if raw is None:
        return None
    if plant_input is not None:
        reader.fail("plant", "input", "with a [controller] the shaper drives the controller's "
                    "reference r; drop 'input' (the controller's 'actuator' names the plant input)")
    names = {p.name for p in uncertain}
    controller = control.read_controller(raw, lambda key, message: reader.fail("controller", key, message),
                                         names, final_time)
    for parameter in uncertain:
        if parameter.name in control.GAINS and not parameter.low > 0:
            reader.fail(f"uncertainty.parameters.{parameter.name}", "range",
                        f"the controller gain {parameter.name} must stay positive, not "
                        f"[{parameter.low:g}, {parameter.high:g}]")
    return controller


def read_uncertainty(reader: Reader, uncertainty: dict) -> dict:
    """``[uncertainty]``: how the design samples are drawn (a grid of at least two per
    parameter, or at least one point of a sequence), the validation set's factor and the seed."""
    if uncertainty["sampling"] not in SAMPLINGS:
        reader.fail("uncertainty", "sampling", f"must be one of {', '.join(SAMPLINGS)}")
    minimum = 2 if uncertainty["sampling"] == "grid" else 1
    reader.at_least("uncertainty", "samples", uncertainty["samples"], minimum)
    reader.at_least("uncertainty", "validation_factor", uncertainty["validation_factor"])
    reader.between("uncertainty", "seed", uncertainty["seed"], 0, SEED_LIMIT)
    return {"sampling": uncertainty["sampling"], "samples": uncertainty["samples"],
            "sampling_seed": uncertainty["seed"],
            "validation_factor": uncertainty["validation_factor"]}


def read_limits(reader: Reader, execution: dict) -> dict:
    """``[execution]``'s limits on the work a spec may ask for (cosim.spec.workload), each at
    least 1."""
    limits = {key: execution[key] for key in ("max_samples", "max_work", "max_memory")}
    for key, value in limits.items():
        reader.at_least("execution", key, value)
    return limits


def check_samples(reader: Reader, uncertainty: dict, dimensions: int, limit: int) -> None:
    """The design and validation sets within ``[execution] max_samples`` points each."""
    sampling, samples = uncertainty["sampling"], uncertainty["samples"]
    design = workload.points(sampling, samples, dimensions)
    grid = f" ({samples} per parameter, {dimensions} parameters)" if sampling == "grid" else ""
    if design > limit:
        reader.fail("uncertainty", "samples", f"{workload.largest(design)} design samples"
                    f"{grid} exceed [execution] max_samples = {limit:,}; lower it, or raise "
                    "max_samples to run it anyway")
    factor = uncertainty["validation_factor"]
    count = workload.validation_count(sampling, samples, factor)
    validation = workload.points(sampling, count, dimensions)
    if validation > limit:
        reader.fail("uncertainty", "validation_factor", f"{factor:,} times finer gives "
                    f"{workload.largest(validation)} validation samples, more than [execution] "
                    f"max_samples = {limit:,}; lower it, or raise max_samples to run it anyway")


def read_manoeuvre(reader: Reader, manoeuvre: dict) -> dict:
    """``[manoeuvre]``: the move from ``initial`` to ``final`` by the final time T, how its
    settling is judged after T, and the controller's cycle time."""
    final_time = float(manoeuvre["final_time"])
    if not final_time > 0:
        reader.fail("manoeuvre", "final_time", f"must be positive, not {final_time:g}")
    reader.between("manoeuvre", "final_time", final_time, 0.0, MAX_SECONDS, " s")
    settle_window, settle_band = _settling(reader, manoeuvre)
    cycle_time = _cycle_time(reader, manoeuvre["cycle_time"], final_time)
    initial, final = manoeuvre["initial"], manoeuvre["final"]
    if initial == final:
        reader.fail("manoeuvre", "final", "equals the initial reference: there is no move to shape")
    if not math.isfinite(float(final) - float(initial)):
        reader.fail("manoeuvre", "final", f"the move from {initial:g} to {final:g} is larger "
                    "than a double can hold")
    return {"initial": float(initial), "final": float(final), "final_time": final_time,
            "settle_window": settle_window, "settle_band": settle_band, "cycle_time": cycle_time}


def _settling(reader: Reader, manoeuvre: dict) -> tuple[float | None, float]:
    """The settle window after T (seconds, or None for the default) and the settle band (a
    fraction of the move)."""
    settle_window = manoeuvre["settle_window"]
    if settle_window is not None:
        settle_window = float(settle_window)
        if not (settle_window > 0 and math.isfinite(settle_window)):
            reader.fail("manoeuvre", "settle_window", f"must be a positive number of seconds, "
                        f"not {settle_window:g}")
        reader.between("manoeuvre", "settle_window", settle_window, 0.0, MAX_SECONDS, " s")
    settle_band = float(manoeuvre["settle_band"])
    if not 0 < settle_band < 1:
        reader.fail("manoeuvre", "settle_band", f"must lie between 0 and 1 (a fraction of the "
                    f"move), not {settle_band:g}")
    return settle_window, settle_band


def _cycle_time(reader: Reader, cycle_time, final_time: float) -> float | None:
    """The controller's cycle, no longer than T, and short enough that an exported filter keeps
    T's worth of cycles (cosim.shapers.export.MAX_HISTORY)."""
    if cycle_time is None:
        return None
    if not 0 < cycle_time <= final_time:
        reader.fail("manoeuvre", "cycle_time", f"must be a positive number of seconds no longer "
                    f"than the final time {final_time:g} s, not {cycle_time:g}")
    if final_time / cycle_time >= MAX_HISTORY:
        reader.fail("manoeuvre", "cycle_time", f"{cycle_time:g} s makes the final time "
                    f"{final_time / cycle_time:.0f} cycles, more than the {MAX_HISTORY - 1} an "
                    "exported filter keeps")
    return float(cycle_time)


def read_filter(reader: Reader, filter_: dict, final_time: float) -> dict:
    """``[filter]``: the time-delay filter of Eq. 16, at least two impulses whose amplitudes
    within ``amplitude_bounds`` can sum to 1, ``min_spacing`` apart within the final time."""
    impulses = filter_["impulses"]
    if impulses < 2:
        reader.fail("filter", "impulses", f"a time-delay filter needs at least two impulses, not {impulses}")
    reader.between("filter", "impulses", impulses, 2, MAX_IMPULSES)
    a_low, a_high = reader.pair("filter", "amplitude_bounds", filter_["amplitude_bounds"])
    if not (a_low < a_high and a_low * impulses <= 1.0 <= a_high * impulses):
        reader.fail("filter", "amplitude_bounds",
                    f"[{a_low:g}, {a_high:g}] cannot hold {impulses} amplitudes that sum to 1")
    spacing = float(filter_["min_spacing"])
    if spacing < 0:
        reader.fail("filter", "min_spacing", "must not be negative")
    if spacing * (impulses - 1) > final_time:
        reader.fail("filter", "min_spacing",
                    f"{impulses} impulses {spacing:g} s apart do not fit in the final time "
                    f"{final_time:g} s (at most {final_time / (impulses - 1):g} s apart)")
    return {"impulses": impulses, "amplitude_bounds": (a_low, a_high), "min_spacing": spacing}


def read_design(reader: Reader, design: dict, folder: Path) -> dict:
    """``[design]``: the methods, the baseline shaper files (relative to the spec's
    ``folder``), and the optimizer's starts, seed, tolerance and iterations."""
    methods = _methods(reader, design["methods"])
    if design["direct_with_energy"] is not None:
        reader.fail("design", "direct_with_energy", "is gone: direct now minimises the residual "
                    "vibration after T, which no shaper satisfies by not moving; remove the key")
    baselines = _baselines(reader, design["baselines"], folder)
    for key in ("starts", "max_iterations"):
        reader.at_least("design", key, design[key])
    reader.between("design", "max_iterations", design["max_iterations"], 1, MAX_ITERATIONS)
    reader.between("design", "seed", design["seed"], 0, SEED_LIMIT)
    if not 0 < design["tolerance"] < 1:
        reader.fail("design", "tolerance", "must lie between 0 and 1")
    return {"methods": methods, "baselines": baselines, "starts": design["starts"],
            "seed": design["seed"], "optimizer_tolerance": float(design["tolerance"]),
            "max_iterations": design["max_iterations"]}


def _methods(reader: Reader, methods: list) -> tuple[str, ...]:
    """The design methods: at least one, each known, none twice."""
    if not methods:
        reader.fail("design", "methods", "name at least one method")
    for method in methods:
        if method not in METHODS:
            close = difflib.get_close_matches(str(method), METHODS, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            reader.fail("design", "methods", f"unknown method {method!r}{hint} "
                        f"(known: {', '.join(METHODS)})")
    if len(set(methods)) != len(methods):
        reader.fail("design", "methods", "names a method twice")
    return tuple(methods)


def _baselines(reader: Reader, entries: list, folder: Path) -> tuple[Path, ...]:
    """The baseline shaper files, resolved against ``folder``, each one a shaper file."""
    baselines = []
    for entry in entries:
        if not isinstance(entry, str):
            reader.fail("design", "baselines", f"must be a list of shaper file paths, not {entry!r}")
        baseline = (folder / entry).resolve()
        try:
            read_shaper(baseline)
        except BadInput as error:
            reader.fail("design", "baselines", str(error))
        baselines.append(baseline)
    return tuple(baselines)


def check_work(reader: Reader, uncertainty: dict, design: dict, impulses: int, dimensions: int,
               max_work: int) -> None:
    """The design's work (cosim.spec.workload.design_work: samples x starts x methods x
    impulses) within ``[execution] max_work``; beyond it, the largest factor is named."""
    design_points = workload.points(uncertainty["sampling"], uncertainty["samples"], dimensions)
    starts, methods = design["starts"], len(design["methods"])
    work = workload.design_work(design_points, starts, methods, impulses)
    if work > max_work:
        sizes = {"starts": starts, "impulses": impulses, "samples": design_points}
        key = max(sizes, key=sizes.get)
        table = {"starts": "design", "impulses": "filter", "samples": "uncertainty"}[key]
        reader.fail(table, key, f"the design's work, {workload.largest(design_points)} samples "
                    f"x {workload.largest(starts)} starts x {methods} methods x "
                    f"{workload.largest(impulses)} impulses = {workload.largest(work)}, exceeds "
                    f"[execution] max_work = {max_work:,}; lower it, or raise "
                    "max_work to run it anyway")


def read_execution(reader: Reader, execution: dict) -> dict:
    """``[execution]``: the workers, the time limit of a run, whether a sample whose run fails is
    skipped, whether superposition may stand in for runs, and each worker's memory bound."""
    reader.at_least("execution", "workers", execution["workers"])
    if execution["superposition"] not in ("auto", "off"):
        reader.fail("execution", "superposition", 'must be "auto" (use it where the plant passes '
                    'the linearity check) or "off"')
    if not execution["time_limit"] > 0:
        reader.fail("execution", "time_limit", "must be a positive number of seconds")
    reader.between("execution", "time_limit", execution["time_limit"], 0.0, MAX_SECONDS, " s")
    memory = execution["max_worker_memory"]
    if memory is not None:  # MiB; None: from the machine's memory and the worker count
        reader.at_least("execution", "max_worker_memory", memory, MIN_WORKER_MEMORY)
    return {"workers": execution["workers"], "time_limit": float(execution["time_limit"]),
            "skip_failed_samples": execution["skip_failed_samples"],
            "superposition": execution["superposition"], "max_worker_memory": memory}
