"""The design spec: one TOML file naming the plant, its uncertainty, the manoeuvre, the filter, the
methods and how to run them. Paths in it are relative to the spec's own folder.

Every problem is a ``BadInput`` naming the file, the key and its line, so that a user can go
straight to what to fix. ``load_spec`` checks the file on its own; ``check_against`` checks it
against the FMU it names (variables exist, ranges inside the FMU's declared min/max).
"""

from __future__ import annotations

import difflib
import math
import re
from pathlib import Path

from cosim.common.expression import parse_expression
from cosim.common.files import is_utf8, shown
from cosim.common.toml import read_toml
from cosim.control.controller import GAINS, read_controller
from cosim.errors import BadInput
from cosim.shapers.export import MAX_HISTORY
from cosim.shapers.filter import read_shaper
from cosim.spec import workload
from cosim.spec.model import DISTRIBUTIONS, METHODS, MODE_ROUTES, SAMPLINGS, Spec, UncertainParameter

# Hard bounds of keys with no use beyond them (the work they cause has its own, raisable limits).
SEED_LIMIT = 2**63 - 1  # numpy's and scipy's generators take seeds from 0 to here
MAX_IMPULSES = 1000
MAX_ITERATIONS = 1_000_000
MAX_SECONDS = 1e6  # final_time and time_limit: 11.6 days
# A normal distribution's mean may lie outside the range, but not so far that every sample's
# probability density is negligible (beyond about 38 std it is 0 in double precision).
MEAN_REACH = 10.0


# The schema: table -> key -> (type, required, default). Types are checked as TOML gives them.
_NUMBER = (int, float)
_SCHEMA: dict[str, dict[str, tuple]] = {
    "plant": {
        "fmu": (str, True, None),
        "input": (str, False, None),
        "output": (str, True, None),
        "performance": (str, True, None),
        "energy": (str, False, None),
        "interface": (str, False, None),
        "tolerance": (_NUMBER, False, None),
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
        "initial": (_NUMBER, False, 0.0),
        "final": (_NUMBER, False, 1.0),
        "final_time": (_NUMBER, True, None),
        "settle_window": (_NUMBER, False, None),
        "settle_band": (_NUMBER, False, 0.02),
        "cycle_time": (_NUMBER, False, None),
    },
    "filter": {
        "impulses": (int, True, None),
        "amplitude_bounds": (list, False, [0.0, 1.0]),
        "min_spacing": (_NUMBER, False, 0.0),
    },
    "design": {
        "methods": (list, False, ["energy", "modal", "observability"]),
        "direct_with_energy": (bool, False, None),  # gone; named only to say so
        "baselines": (list, False, []),
        "starts": (int, False, 6),
        "seed": (int, False, 0),
        "tolerance": (_NUMBER, False, 1e-10),
        "max_iterations": (int, False, 200),
    },
    "execution": {
        "workers": (int, False, 2),
        "time_limit": (_NUMBER, False, 60.0),
        "skip_failed_samples": (bool, False, False),
        "superposition": (str, False, "auto"),
        "max_samples": (int, False, workload.MAX_SAMPLES),
        "max_work": (int, False, workload.MAX_WORK),
        "max_memory": (int, False, workload.MAX_MEMORY),
    },
    "controller": {},  # cosim.control.controller.read_controller checks it
}
_UNCERTAIN_KEYS = {"range": (list, True, None), "nominal": (_NUMBER, False, None),
                   "distribution": (str, False, "uniform"), "mean": (_NUMBER, False, None),
                   "std": (_NUMBER, False, None)}


class Reader:
    """Looks keys up and words errors with the file, the key and its line."""

    def __init__(self, path: Path, text: str):
        self.path = path
        self.lines = text.splitlines()

    def line_of(self, table: str, key: str | None = None) -> int | None:
        header = re.compile(r"^\s*\[+\s*([^\]]+?)\s*\]+")
        current = ""
        for number, line in enumerate(self.lines, start=1):
            match = header.match(line)
            if match:
                current = match.group(1).replace('"', "").replace(" ", "")
                if key is None and current == table:
                    return number
                continue
            if key is not None and current == table and re.match(
                rf'^\s*"?{re.escape(key)}"?\s*=', line
            ):
                return number
        if key is not None:  # the key may be a table of its own: [table.key]
            line = self.line_of(f"{table}.{key}")
            if line is not None:
                return line
        if key is not None and "." in table:  # a dotted key such as parameters.k = {...}
            parent, _, child = table.rpartition(".")
            return self.line_of(parent, child)
        return None

    def fail(self, table: str, key: str | None, message: str):
        where = f"[{table}]" if key is None else f"{table}.{key}"
        line = self.line_of(table, key)
        at = f" (line {line})" if line else ""
        raise BadInput(f"{shown(self.path)}: {where}{at}: {message}")

    def between(self, table: str, key: str, value, low, high, unit: str = "") -> None:
        """Refuse ``value`` outside [low, high], naming the bound it passes."""
        if not low <= value <= high:
            bound = f"at least {low:g}" if value < low else f"at most {high:g}"
            self.fail(table, key, f"must be {bound}{unit}, not {_short(value)}")

    def table(self, raw, name: str, schema: dict) -> dict:
        """Check the table ``raw`` (called ``name`` in messages) against ``schema``."""
        if not isinstance(raw, dict):
            self.fail(name, None, "must be a table")
        values = {}
        for key in raw:
            if key not in schema:
                close = difflib.get_close_matches(key, list(schema), n=1)
                hint = f"; did you mean {close[0]!r}?" if close else f"; known keys: {', '.join(schema)}"
                self.fail(name, key, f"unknown key{hint}")
        for key, (kind, required, default) in schema.items():
            if key not in raw:
                if required:
                    self.fail(name, None, f"missing required key {key!r}")
                values[key] = default
                continue
            value = raw[key]
            if isinstance(value, bool) and kind is not bool:
                self.fail(name, key, f"must be {_kind_name(kind)}, not a boolean")
            if not isinstance(value, kind):
                self.fail(name, key, f"must be {_kind_name(kind)}, not {value!r}")
            if kind == _NUMBER and not _finite(value):
                self.fail(name, key, f"must be a finite number, not {_short(value)}")
            values[key] = value
        return values


def _kind_name(kind) -> str:
    names = {str: "a string", int: "an integer", bool: "true or false", list: "a list",
             dict: "a table"}
    return "a number" if kind == _NUMBER else names.get(kind, str(kind))


def _finite(value) -> bool:
    """A finite number that converts to a double (an integer beyond 1.8e308 does not)."""
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def _short(value) -> str:
    """A number as a message shows it: whole while short, in powers of ten beyond."""
    if isinstance(value, int) and abs(value) >= 10**12:
        return f"{'-' if value < 0 else ''}about 1e{len(str(abs(value))) - 1}"
    return f"{value:g}" if isinstance(value, float) else str(value)


def load_spec(path: str | Path) -> Spec:
    """Read and check a spec file on its own (not yet against its FMU).

    Every key is checked for its type and its bounds, and the work the spec asks for is
    estimated against the ``[execution]`` limits (cosim.spec.workload), so that a spec that cannot
    run, or would run out of memory or time, is refused before any work starts.

    Raises
    ------
    BadInput
        naming the file, the key and its line, for anything that cannot be used.
    """
    path = Path(path)
    if not is_utf8(path.resolve()):
        raise BadInput(f"{shown(path.resolve())}: the spec's path is not UTF-8; cosim writes it "
                       "into its results, so rename the folder or the file")
    text, document = read_toml(path, "spec")
    reader = Reader(path, text)
    for name in document:
        if name not in _SCHEMA:
            close = difflib.get_close_matches(name, list(_SCHEMA), n=1)
            hint = f"; did you mean [{close[0]}]?" if close else f"; known tables: {', '.join(_SCHEMA)}"
            reader.fail(name, None, f"unknown table{hint}")
    plant = reader.table(document.get("plant", {}), "plant", _SCHEMA["plant"])
    uncertainty = reader.table(document.get("uncertainty", {}), "uncertainty", _SCHEMA["uncertainty"])
    manoeuvre = reader.table(document.get("manoeuvre", {}), "manoeuvre", _SCHEMA["manoeuvre"])
    filter_ = reader.table(document.get("filter", {}), "filter", _SCHEMA["filter"])
    design = reader.table(document.get("design", {}), "design", _SCHEMA["design"])
    execution = reader.table(document.get("execution", {}), "execution", _SCHEMA["execution"])

    fixed = document.get("parameters", {})
    if not isinstance(fixed, dict):
        reader.fail("parameters", None, "must be a table of NAME = VALUE")
    parameters = {}
    for key, value in fixed.items():
        if isinstance(value, bool) or not isinstance(value, _NUMBER) or not _finite(value):
            reader.fail("parameters", key, f"must be a finite number, not {_short(value)}")
        parameters[key] = float(value)

    for key in ("output", "performance"):
        try:
            parse_expression(plant[key])
        except BadInput as error:
            reader.fail("plant", key, str(error))

    fmu = (path.parent / plant["fmu"]).resolve()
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

    uncertain = []
    for name, entry in uncertainty["parameters"].items():
        table = f"uncertainty.parameters.{name}"
        if not isinstance(entry, dict):
            reader.fail("uncertainty.parameters", name, "must be a table with a 'range'")
        values = reader.table(entry, table, _UNCERTAIN_KEYS)
        bounds = values["range"]
        if len(bounds) != 2 or not all(
            isinstance(b, _NUMBER) and not isinstance(b, bool) and _finite(b) for b in bounds
        ):
            reader.fail(table, "range", f"must be [low, high], two finite numbers, not {bounds!r}")
        low, high = float(bounds[0]), float(bounds[1])
        if not low < high:
            reader.fail(table, "range", f"low must be below high, not {bounds!r}")
        if not math.isfinite(high - low):
            reader.fail(table, "range", f"{bounds!r} is wider than a double can hold")
        nominal = values["nominal"] if values["nominal"] is not None else 0.5 * (low + high)
        if not low <= nominal <= high:
            reader.fail(table, "nominal", f"{nominal:g} lies outside the range [{low:g}, {high:g}]")
        distribution = values["distribution"]
        if distribution not in DISTRIBUTIONS:
            reader.fail(table, "distribution", f"must be one of {', '.join(DISTRIBUTIONS)}")
        mean, std = values["mean"], values["std"]
        if distribution == "normal":
            mean = nominal if mean is None else float(mean)
            if std is None or not std > 0:
                reader.fail(table, "std", "a normal distribution needs a positive std")
            outside = max(low - mean, mean - high, 0.0) / std
            if outside > MEAN_REACH:
                reader.fail(table, "mean", f"{mean:g} lies {outside:.3g} std outside the range "
                            f"[{low:g}, {high:g}], so every sample would be all but impossible "
                            f"(at most {MEAN_REACH:g} std outside)")
        else:
            for key in ("mean", "std"):
                if values[key] is not None:
                    reader.fail(table, key, 'applies to distribution = "normal" only')
        if name in parameters:
            reader.fail(table, None, f"{name!r} is also given a fixed value in [parameters]")
        uncertain.append(UncertainParameter(name, low, high, float(nominal), distribution,
                                            mean, None if std is None else float(std)))
    if not uncertain:
        reader.fail("uncertainty.parameters", None, "name at least one uncertain parameter")
    controller = _controller(reader, document, plant, uncertain, manoeuvre)

    if uncertainty["sampling"] not in SAMPLINGS:
        reader.fail("uncertainty", "sampling", f"must be one of {', '.join(SAMPLINGS)}")
    minimum_samples = 2 if uncertainty["sampling"] == "grid" else 1
    if uncertainty["samples"] < minimum_samples:
        reader.fail("uncertainty", "samples", f"must be at least {minimum_samples}")
    if uncertainty["validation_factor"] < 1:
        reader.fail("uncertainty", "validation_factor", "must be at least 1")
    reader.between("uncertainty", "seed", uncertainty["seed"], 0, SEED_LIMIT)
    for key in ("max_samples", "max_work", "max_memory"):
        if execution[key] < 1:
            reader.fail("execution", key, "must be at least 1")
    _check_samples(reader, uncertainty, len(uncertain), execution["max_samples"])

    final_time = float(manoeuvre["final_time"])
    if not final_time > 0:
        reader.fail("manoeuvre", "final_time", f"must be positive, not {final_time:g}")
    reader.between("manoeuvre", "final_time", final_time, 0.0, MAX_SECONDS, " s")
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
    cycle_time = manoeuvre["cycle_time"]
    if cycle_time is not None and not 0 < cycle_time <= final_time:
        reader.fail("manoeuvre", "cycle_time", f"must be a positive number of seconds no longer "
                    f"than the final time {final_time:g} s, not {cycle_time:g}")
    if cycle_time is not None and final_time / cycle_time >= MAX_HISTORY:
        reader.fail("manoeuvre", "cycle_time", f"{cycle_time:g} s makes the final time "
                    f"{final_time / cycle_time:.0f} cycles, more than the {MAX_HISTORY - 1} an "
                    "exported filter keeps")
    if manoeuvre["initial"] == manoeuvre["final"]:
        reader.fail("manoeuvre", "final", "equals the initial reference: there is no move to shape")
    if not math.isfinite(float(manoeuvre["final"]) - float(manoeuvre["initial"])):
        reader.fail("manoeuvre", "final", f"the move from {manoeuvre['initial']:g} to "
                    f"{manoeuvre['final']:g} is larger than a double can hold")

    impulses = filter_["impulses"]
    if impulses < 2:
        reader.fail("filter", "impulses", f"a time-delay filter needs at least two impulses, not {impulses}")
    reader.between("filter", "impulses", impulses, 2, MAX_IMPULSES)
    bounds = filter_["amplitude_bounds"]
    if len(bounds) != 2 or not all(isinstance(b, _NUMBER) and not isinstance(b, bool)
                                   and _finite(b) for b in bounds):
        reader.fail("filter", "amplitude_bounds", f"must be [low, high], two finite numbers, "
                    f"not {bounds!r}")
    a_low, a_high = float(bounds[0]), float(bounds[1])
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

    methods = design["methods"]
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
    if design["direct_with_energy"] is not None:
        reader.fail("design", "direct_with_energy", "is gone: direct now minimises the residual "
                    "vibration after T, which no shaper satisfies by not moving; remove the key")
    baselines = []
    for entry in design["baselines"]:
        if not isinstance(entry, str):
            reader.fail("design", "baselines", f"must be a list of shaper file paths, not {entry!r}")
        baseline = (path.parent / entry).resolve()
        try:
            read_shaper(baseline)
        except BadInput as error:
            reader.fail("design", "baselines", str(error))
        baselines.append(baseline)
    for key in ("starts", "max_iterations"):
        if design[key] < 1:
            reader.fail("design", key, "must be at least 1")
    reader.between("design", "max_iterations", design["max_iterations"], 1, MAX_ITERATIONS)
    reader.between("design", "seed", design["seed"], 0, SEED_LIMIT)
    if not 0 < design["tolerance"] < 1:
        reader.fail("design", "tolerance", "must lie between 0 and 1")
    design_points = workload.points(uncertainty["sampling"], uncertainty["samples"],
                                    len(uncertain))
    work = workload.design_work(design_points, design["starts"], len(methods), impulses)
    if work > execution["max_work"]:
        key = max(("starts", "impulses", "samples"), key=lambda k: {
            "starts": design["starts"], "impulses": impulses, "samples": design_points}[k])
        table = {"starts": "design", "impulses": "filter", "samples": "uncertainty"}[key]
        reader.fail(table, key, f"the design's work, {workload.largest(design_points)} samples "
                    f"x {workload.largest(design['starts'])} starts x {len(methods)} methods x "
                    f"{workload.largest(impulses)} impulses = {workload.largest(work)}, exceeds "
                    f"[execution] max_work = {execution['max_work']:,}; lower it, or raise "
                    "max_work to run it anyway")
    if execution["workers"] < 1:
        reader.fail("execution", "workers", "must be at least 1")
    if execution["superposition"] not in ("auto", "off"):
        reader.fail("execution", "superposition", 'must be "auto" (use it where the plant passes '
                    'the linearity check) or "off"')
    if not execution["time_limit"] > 0:
        reader.fail("execution", "time_limit", "must be a positive number of seconds")
    reader.between("execution", "time_limit", execution["time_limit"], 0.0, MAX_SECONDS, " s")

    return Spec(
        path=path,
        fmu=fmu,
        input=plant["input"],
        output=plant["output"],
        performance=plant["performance"],
        energy=plant["energy"],
        modes=plant["modes"],
        interface=plant["interface"],
        tolerance=plant["tolerance"],
        parameters=parameters,
        uncertain=tuple(uncertain),
        sampling=uncertainty["sampling"],
        samples=uncertainty["samples"],
        sampling_seed=uncertainty["seed"],
        validation_factor=uncertainty["validation_factor"],
        initial=float(manoeuvre["initial"]),
        final=float(manoeuvre["final"]),
        final_time=final_time,
        settle_window=settle_window,
        settle_band=settle_band,
        impulses=impulses,
        amplitude_bounds=(a_low, a_high),
        min_spacing=spacing,
        methods=tuple(methods),
        baselines=tuple(baselines),
        starts=design["starts"],
        seed=design["seed"],
        optimizer_tolerance=float(design["tolerance"]),
        max_iterations=design["max_iterations"],
        workers=execution["workers"],
        time_limit=float(execution["time_limit"]),
        skip_failed_samples=execution["skip_failed_samples"],
        superposition=execution["superposition"],
        controller=controller,
        max_samples=execution["max_samples"],
        max_work=execution["max_work"],
        max_memory=execution["max_memory"],
        extra={"text": text},
        cycle_time=None if cycle_time is None else float(cycle_time),
    )


def _controller(reader: Reader, document: dict, plant: dict, uncertain, manoeuvre):
    """The ``[controller]`` table, or None; with it the shaper drives the controller's
    reference, so ``[plant] input`` is not given, and uncertain gains must stay positive."""
    if "controller" not in document:
        return None
    if plant["input"] is not None:
        reader.fail("plant", "input", "with a [controller] the shaper drives the controller's "
                    "reference r; drop 'input' (the controller's 'actuator' names the plant input)")
    names = {p.name for p in uncertain}
    final_time = manoeuvre["final_time"]
    final_time = float(final_time) if isinstance(final_time, _NUMBER) else math.inf
    controller = read_controller(document["controller"],
                                 lambda key, message: reader.fail("controller", key, message),
                                 names, final_time)
    for parameter in uncertain:
        if parameter.name in GAINS and not parameter.low > 0:
            reader.fail(f"uncertainty.parameters.{parameter.name}", "range",
                        f"the controller gain {parameter.name} must stay positive, not "
                        f"[{parameter.low:g}, {parameter.high:g}]")
    return controller


def _check_samples(reader: Reader, uncertainty: dict, dimensions: int, limit: int) -> None:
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
