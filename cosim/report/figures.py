"""Figures, as matplotlib Figure objects; saving them is the caller's business."""

from __future__ import annotations

import io
import warnings

import matplotlib
import matplotlib.colors
import matplotlib.pyplot as plt
import numpy as np

from cosim.common.expression import REFERENCE

matplotlib.use("Agg")  # cosim draws to files; it never needs a screen

# Units the FMU declares that say nothing on an axis (dimensionless).
SILENT_UNITS = {"", "1", "-"}


def study_units(study) -> dict[str, str]:
    """The units the study's FMU declares, by variable name (``time`` in s; the reference a loop
    cosim closes in its position's unit), read once from the FMU and kept on the study."""
    units = getattr(study, "units", None)
    if units is None:
        units = _fmu_units(study.spec)
        spec = study.spec
        if spec.controller is not None and study.input_name not in units:
            position = units.get(spec.controller.position)
            if position:
                units[study.input_name] = position
        try:
            study.units = units
        except AttributeError:  # a frozen or slotted stand-in: read again next time
            pass
    return units


def _fmu_units(spec) -> dict[str, str]:
    from cosim.fmi.plant import Plant

    try:
        with Plant(spec.fmu) as plant:
            units = {v.name: v.unit for v in plant.variables.values() if v.unit}
    except Exception:  # the FMU moved or changed since the study ran: a report without units
        units = {}
    units["time"] = "s"
    return units


def unit_of(name: str, units: dict[str, str]) -> str:
    """The unit ``name`` carries, "" where it has none or is dimensionless."""
    unit = units.get(name, "")
    return "" if unit in SILENT_UNITS else unit


def with_unit(text: str, unit: str) -> str:
    """``text [unit]``, or ``text`` alone without a unit."""
    return f"{text} [{unit}]" if unit else text


def performance_symbol(spec) -> str:
    """What tables and axes call the performance index: its name where it is one variable, "F"
    where it is an expression (the page defines F once)."""
    return spec.performance if spec.performance.isidentifier() else "F"


def hz_text(omega: float) -> str:
    """An angular frequency in rad/s with the same in Hz beside it."""
    return f"{omega:.3g} rad/s ({omega / (2 * np.pi):.3g} Hz)"


def trajectory_figure(trajectory: np.ndarray, names: list[str], input_name: str, title: str,
                      units: dict[str, str] | None = None, step: np.ndarray | None = None,
                      shaper_end: float | None = None):
    """``names`` over time, one panel each sharing the time axis, each axis labelled with its
    unit; the input drawn as the staircase it is. ``step``: the unshaped step's run over the
    same times, dashed beside the shaped one. ``shaper_end``: a vertical line at the last
    impulse, after which the plant runs with the input held."""
    units = units or {}

    def label(name):
        return f"{name} [{units[name]}]" if units.get(name) else name

    figure, axes = plt.subplots(len(names), 1, sharex=True, figsize=(8, 1.9 * len(names) + 0.8),
                                squeeze=False)
    time = trajectory["time"]
    for axis, name in zip(axes[:, 0], names):
        draw = axis.step if name == input_name else axis.plot
        extra = {"where": "post"} if name == input_name else {}
        if step is not None:
            draw(time, step[name], color="#888888", linestyle=(0, (5, 3)), label="unshaped step",
                 **extra)
        draw(time, trajectory[name], color="black" if name == input_name else None,
             label="shaped" if step is not None else None, **extra)
        if shaper_end is not None and shaper_end > 0:
            axis.axvline(shaper_end, color="#999999", linewidth=0.8)
        axis.set_ylabel(label(name))
        axis.grid(True, alpha=0.3)
    if step is not None:
        axes[0, 0].legend(loc="best", fontsize="small")
    axes[-1, 0].set_xlabel(label("time") if units.get("time") else "time [s]")
    axes[0, 0].set_title(title)
    figure.tight_layout()
    return figure


def png_bytes(figure) -> bytes:
    """The figure as PNG data; the figure is closed."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    plt.close(figure)
    return buffer.getvalue()


# ---------------------------------------------------------------------------------------------
# The report's figures (Kumar & Singh 2010, Figs. 4-9 and 11-15), drawn from a study
# (cosim.study.results.StudyResult).

# Designed methods get strong colours; baselines (the step, classic shapers) muted greys with
# dashes; given shapers (the paper's tables) a pale version of their method's colour, dotted.
METHOD_COLOURS = {"energy": "#1f4e9c", "modal": "#d62728", "observability": "#2a9d2a",
                  "direct": "#8e44ad"}
EXTRA_COLOURS = ["#e67e00", "#00a6a6", "#c2185b", "#6d4c41"]
BASELINE_STYLES = {"step": ("#222222", (0, (6, 3))), "zv": ("#8a8a8a", (0, (4, 2, 1, 2))),
                   "zvd": ("#a89f91", (0, (2, 2))), "ei": ("#7f9aa8", (0, (6, 2, 1, 2, 1, 2)))}
MARKERS = ["o", "s", "^", "D", "v", "P", "X", "*", "<", ">", "h", "p"]

# Start points for the filter-zero search per expected zero spacing 2 pi / span (see
# filter_zeros), and the relative margin by which the start grid overhangs the search box.
STARTS_PER_SPACING = 3
START_OVERHANG = 0.1
# Newton's limits closer than this fraction of the spacing are one zero: a double zero (a ZVD's)
# converges only linearly and its limits scatter by ~1e-5 of the spacing.
SAME_ZERO = 1e-3


def _lighter(colour: str, amount: float = 0.5) -> tuple[float, float, float]:
    rgb = np.array(matplotlib.colors.to_rgb(colour))
    return tuple(rgb + (1.0 - rgb) * amount)


def css_colour(colour) -> str:
    """A matplotlib colour (name, hex or RGB tuple) as a CSS hex colour."""
    return matplotlib.colors.to_hex(colour)


def shaper_styles(study) -> dict[str, dict]:
    """Line colour, dash and marker per shaper label, the same in every figure."""
    styles, extra = {}, iter(EXTRA_COLOURS * 4)
    for k, (label, evaluation) in enumerate(study.shapers().items()):
        marker = MARKERS[k % len(MARKERS)]
        if evaluation.role == "designed":
            colour = METHOD_COLOURS.get(label) or next(extra)
            styles[label] = {"color": colour, "linestyle": "-", "linewidth": 2.0, "marker": marker}
        elif evaluation.role == "baseline":
            colour, dash = BASELINE_STYLES.get(label, ("#999999", (0, (3, 2))))
            styles[label] = {"color": colour, "linestyle": dash, "linewidth": 1.3,
                             "marker": marker}
        else:
            method = next((m for m in METHOD_COLOURS if m in label.lower()), None)
            colour = _lighter(METHOD_COLOURS[method]) if method else _lighter(next(extra), 0.3)
            styles[label] = {"color": colour, "linestyle": (0, (1, 1.5)), "linewidth": 1.8,
                             "marker": marker}
    return styles


def display_name(label: str, role: str) -> str:
    if role == "designed":
        return f"{label} (designed)"
    if label == "step":
        return "unshaped step"
    if role == "baseline":
        return f"{label.upper()} (nominal modes)"
    return label


def _line(style: dict) -> dict:
    return {k: style[k] for k in ("color", "linestyle", "linewidth")}


def _needs_log(values: np.ndarray, spread: float = 30.0) -> bool:
    positive = np.asarray(values)[np.asarray(values) > 0]
    return positive.size > 1 and positive.max() > spread * positive.min()


def _validation(study):
    return study.sets.get("validation") or study.sets["design"]


def performance_figure(study):
    """The performance index over the uncertain parameter for every shaper (Figs. 4, 11):
    validation set as lines, design samples as markers, each mean as a horizontal line of the
    shaper's colour. With two or more uncertain parameters, one map per shaper over the first
    two instead."""
    F = performance_symbol(study.spec)
    unit = unit_of(study.spec.performance, study_units(study))
    return _over_uncertainty(study, lambda e: e.performance,
                             with_unit(f"{F} at the final time", unit), with_unit(F, unit),
                             "performance")


def residual_figure(study):
    """The residual vibration after T, peak |y - y_f| over each sample's settle window, over
    the uncertain parameter for every shaper, drawn as Figs. 4 and 11 draw F."""
    unit = unit_of(study.spec.output, study_units(study))
    return _over_uncertainty(study, lambda e: e.residual,
                             with_unit(f"peak |{study.spec.output} - y_f| after T", unit),
                             with_unit("residual after T", unit), "residual")


def _over_uncertainty(study, value_of, axis_label: str, name: str, quantity: str):
    """One line per shaper over the validation set, its design samples as markers, its mean
    as a horizontal line, and a star where the worst found between the samples
    (cosim.study.worst) lies above the samples' own."""
    if len(study.spec.uncertain) >= 2:
        return _performance_maps(study, value_of, name)
    styles = shaper_styles(study)
    validation = study.evaluations["validation"]
    design = study.evaluations["design"]
    x_val = study.sets["validation"].samples.values[:, 0]
    x_des = study.sets["design"].samples.values[:, 0]
    order = np.argsort(x_val)
    figure, axis = plt.subplots(figsize=(10.5, 5.2), layout="constrained")
    everything, stars = [], 0
    for label, evaluation in validation.items():
        style = styles[label]
        y = value_of(evaluation)
        everything.append(y)
        axis.plot(x_val[order], y[order], **_line(style),
                  label=display_name(label, evaluation.role))
        axis.plot(x_des, value_of(design[label]), linestyle="none", marker=style["marker"],
                  color=style["color"], markersize=5, markeredgecolor="white",
                  markeredgewidth=0.5)
        axis.axhline(np.mean(y), color=style["color"], linewidth=0.9, alpha=0.8,
                     linestyle=style["linestyle"])
        worst = evaluation.worst.get(quantity)
        if worst is not None and worst.value > np.max(y):
            stars += 1
            axis.plot([worst.parameters[study.spec.uncertain[0].name]], [worst.value],
                      linestyle="none", marker="*", markersize=11, color=style["color"],
                      markeredgecolor="black", markeredgewidth=0.6)
    if _needs_log(np.concatenate(everything)):
        axis.set_yscale("log")
    parameter = study.spec.uncertain[0]
    axis.set_xlabel(with_unit(parameter.name, unit_of(parameter.name, study_units(study))))
    axis.set_ylabel(axis_label)
    axis.set_title(f"{name} over {parameter.name} (lines: validation set, markers: design "
                   "samples, horizontal: means" + (", stars: worst between the samples" if stars
                                                   else "") + ")", fontsize=10)
    axis.grid(True, which="both", alpha=0.25)
    axis.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return figure


def _performance_maps(study, value_of, name: str):
    validation = study.evaluations["validation"]
    first, second = study.spec.uncertain[:2]
    points = study.sets["validation"].samples.values[:, :2]
    design_points = study.sets["design"].samples.values[:, :2]
    labels = list(validation)
    columns = min(4, len(labels))
    rows = -(-len(labels) // columns)
    figure, axes = plt.subplots(rows, columns, figsize=(3.1 * columns + 1.4, 2.8 * rows + 0.4),
                                squeeze=False, sharex=True, sharey=True, layout="constrained")
    values = np.concatenate([value_of(validation[label]) for label in labels])
    if _needs_log(values):
        positive = values[values > 0]
        # six decades are plenty to tell shapers apart; a classic shaper's exact zero would
        # otherwise stretch the scale over ten
        norm = matplotlib.colors.LogNorm(max(positive.min(), 1e-6 * positive.max()),
                                         positive.max())
    else:
        norm = matplotlib.colors.Normalize(values.min(), values.max())
    image = None
    for axis, label in zip(axes.flat, labels):
        evaluation = validation[label]
        y = np.clip(value_of(evaluation), norm.vmin, None)
        image = axis.tripcolor(points[:, 0], points[:, 1], y, norm=norm, shading="gouraud",
                               cmap="viridis")
        axis.plot(design_points[:, 0], design_points[:, 1], "x", color="white", markersize=4)
        axis.set_title(f"{display_name(label, evaluation.role)}\nmax {np.max(y):.3g}, "
                       f"mean {np.mean(y):.3g}", fontsize=8)
    for k, axis in enumerate(axes.flat):
        if k >= len(labels):
            axis.set_visible(False)
        elif k + columns >= len(labels):  # the lowest map of its column carries the x axis
            axis.xaxis.set_tick_params(labelbottom=True)
            axis.set_xlabel(with_unit(first.name, unit_of(first.name, study_units(study))))
    for axis in axes[:, 0]:
        axis.set_ylabel(with_unit(second.name, unit_of(second.name, study_units(study))))
    figure.colorbar(image, ax=axes, shrink=0.8, label=name)
    return figure


def performance_box_figure(study):
    """Box plots of the performance index over the validation set, one per shaper (Figs. 5,
    12); the whiskers reach the extremes, as in the paper."""
    styles = shaper_styles(study)
    validation = study.evaluations["validation"]
    labels = list(validation)
    data = [validation[label].performance for label in labels]
    figure, axis = plt.subplots(figsize=(max(6.0, 0.9 * len(labels) + 2), 4.8))
    boxes = axis.boxplot(data, whis=(0, 100), patch_artist=True, widths=0.6,
                         medianprops={"color": "black"})
    for patch, label in zip(boxes["boxes"], labels):
        patch.set_facecolor(_lighter(styles[label]["color"], 0.55))
        patch.set_edgecolor(styles[label]["color"])
        patch.set_linewidth(1.5)
    axis.set_xticks(range(1, len(labels) + 1),
                    [display_name(label, validation[label].role).replace(" (", "\n(")
                     for label in labels], fontsize=8)
    if _needs_log(np.concatenate(data)):
        axis.set_yscale("log")
    F = performance_symbol(study.spec)
    axis.set_ylabel(with_unit(f"{F} at the final time",
                              unit_of(study.spec.performance, study_units(study))))
    axis.set_title(f"{F} over the validation set "
                   f"({len(study.sets['validation'].samples)} samples)", fontsize=10)
    axis.grid(True, axis="y", which="both", alpha=0.25)
    figure.tight_layout()
    return figure


def _groups(study) -> list[tuple[str, list[str]]]:
    shapers = study.shapers()
    groups = [("designed", [k for k, e in shapers.items() if e.role == "designed"]),
              ("given", [k for k, e in shapers.items() if e.role == "given"]),
              ("step and classic baselines",
               [k for k, e in shapers.items() if e.role == "baseline"])]
    return [(name, labels) for name, labels in groups if labels]


def reference_figure(study):
    """The shaped reference (staircase) of every shaper from 0 past T (Figs. 6, 13), one panel
    per group of shapers."""
    styles = shaper_styles(study)
    shapers = study.shapers()
    spec = study.spec
    groups = _groups(study)
    end = 1.04 * max([spec.final_time] + [e.stop_time for e in shapers.values()])
    figure, axes = plt.subplots(len(groups), 1, figsize=(10.5, 2.6 * len(groups) + 0.6),
                                sharex=True, squeeze=False, layout="constrained")
    reference = with_unit(study.input_name, unit_of(study.input_name, study_units(study)))
    for axis, (group, labels) in zip(axes[:, 0], groups):
        for label in labels:
            shaper = shapers[label].shaper
            t = np.concatenate([[-0.02 * end], shaper.times, [end]])
            axis.step(t, shaper.reference(t, spec.initial, spec.final), where="post",
                      **_line(styles[label]), label=display_name(label, shapers[label].role))
        axis.axvline(spec.final_time, color="black", linewidth=0.8, alpha=0.6)
        axis.set_ylabel(reference)
        axis.set_title(group, fontsize=9, loc="left")
        axis.grid(True, alpha=0.25)
        axis.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # beside the data
    axes[-1, 0].set_xlabel(f"time [s]  (vertical line: T = {spec.final_time:g} s)")
    return figure


def response_figure(study):
    """The output of interest at the nominal parameters for every shaper (Figs. 7, 14): the
    whole run, and a zoom on the time after 0.8 T (its y range set by the shaped runs, so the
    unshaped step may leave it)."""
    styles = shaper_styles(study)
    shapers = study.shapers()
    spec = study.spec
    output = spec.output
    T = spec.final_time
    figure, (whole, zoom) = plt.subplots(1, 2, figsize=(11, 5.4), layout="constrained",
                                         gridspec_kw={"width_ratios": [3, 2]})
    low, high = np.inf, -np.inf
    for label, trajectory in study.responses.items():
        style = _line(styles[label])
        name = display_name(label, shapers[label].role)
        time = trajectory["time"]
        values = {n: spec.final if n == REFERENCE else trajectory[n]
                  for n in spec.output_expression.names}
        y = np.broadcast_to(spec.output_expression.evaluate(values), time.shape)
        whole.plot(time, y, **style, label=name)
        zoom.plot(time, y, **style)
        window = time >= 0.8 * T
        if label != "step" and window.any():
            low, high = min(low, y[window].min()), max(high, y[window].max())
    end = max(trajectory["time"][-1] for trajectory in study.responses.values())
    for axis in (whole, zoom):
        axis.axvline(T, color="black", linewidth=0.8, alpha=0.6)
        axis.grid(True, alpha=0.25)
        axis.set_xlabel("time [s]")
    zoom.set_xlim(0.8 * T, end)
    if np.isfinite(low):
        pad = 0.1 * max(high - low, 1e-9 * max(1.0, abs(high)))
        zoom.set_ylim(low - pad, high + pad)
    whole.set_ylabel(with_unit(output, unit_of(output, study_units(study))))
    parameters = ", ".join(f"{k} = {v:g}" for k, v in spec.nominal.items())
    whole.set_title(f"{output} at the nominal plant ({parameters}); vertical line: T",
                    fontsize=10)
    zoom.set_title("near and after T", fontsize=10)
    figure.legend(*whole.get_legend_handles_labels(), loc="outside lower center", ncol=4,
                  fontsize=8)
    return figure


def after_figure(study):
    """y - y_f over the settle window after T for every shaper, at the nominal parameters and
    at each shaper's own worst validation sample by residual, the settle band dashed. The y
    range is set by the shaped runs, so the unshaped step may leave it."""
    styles = shaper_styles(study)
    shapers = study.shapers()
    band = study.spec.settle_band * abs(study.spec.final - study.spec.initial)
    figure, axes = plt.subplots(1, 2, figsize=(11, 6.2), layout="constrained", sharey=True)
    largest = 0.0
    for kind, axis in zip(("nominal", "worst"), axes):
        for label, views in study.after.items():
            parameters, times, values = views[kind]
            name = display_name(label, shapers[label].role)
            if kind == "worst":
                name += " at " + ", ".join(f"{k} = {v:.3g}" for k, v in parameters.items())
            axis.plot(times, values, **_line(styles[label]), label=name)
            if label != "step":
                largest = max(largest, float(np.max(np.abs(values))))
        for sign in (1, -1):
            axis.axhline(sign * band, color="black", linewidth=0.8, linestyle=(0, (4, 3)),
                         alpha=0.6)
        axis.grid(True, alpha=0.25)
        axis.set_xlabel("time after T [s]")
        # below the panel, never over the oscillation it explains
        axis.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)
    if largest > 0:
        axes[0].set_ylim(-1.15 * max(largest, band), 1.15 * max(largest, band))
    axes[0].set_ylabel(with_unit(f"{study.spec.output} - y_f",
                                 unit_of(study.spec.output, study_units(study))))
    nominal = ", ".join(f"{k} = {v:g}" for k, v in study.spec.nominal.items())
    axes[0].set_title(f"nominal plant ({nominal})", fontsize=10)
    axes[1].set_title("each shaper at its worst validation sample", fontsize=10)
    return figure


def modal_weights_figure(study):
    """Box plots of the modal weights over the validation samples (Figs. 8, 15): alpha_i of
    Eq. 27 and gamma_i^2 of Eq. 30, per mode (lowest frequency first)."""
    models = _validation(study).models
    if not models:
        raise ValueError("the study has no modes (no modal method was designed)")
    nominal = (study.nominal.modes.frequencies
               if study.nominal is not None and study.nominal.modes is not None else None)
    figure, axes = plt.subplots(1, 2, figsize=(10, 4.4), sharey=True)
    panels = [("modal", "alpha_i (Eq. 27)"), ("observability", "gamma_i^2 (Eq. 30)")]
    for axis, (method, title) in zip(axes, panels):
        weights = np.array([m.modes.weights[method] for m in models])
        boxes = axis.boxplot(list(weights.T), whis=(0, 100), patch_artist=True, widths=0.55,
                             medianprops={"color": "black"})
        for patch in boxes["boxes"]:
            patch.set_facecolor(_lighter(METHOD_COLOURS[method], 0.55))
            patch.set_edgecolor(METHOD_COLOURS[method])
        names = [f"mode {i + 1}" + (f"\n{nominal[i]:.3g} rad/s\n{nominal[i] / (2 * np.pi):.3g} Hz"
                                    if nominal is not None else "")
                 for i in range(weights.shape[1])]
        axis.set_xticks(range(1, weights.shape[1] + 1), names, fontsize=8)
        axis.set_title(title, fontsize=10)
        axis.grid(True, axis="y", which="both", alpha=0.25)
        if _needs_log(weights):
            axis.set_yscale("log")
    axes[0].set_ylabel(f"weight over {len(models)} samples [dimensionless]")
    figure.tight_layout()
    return figure


def filter_zeros(amplitudes, times, real_range: tuple[float, float],
                 imag_range: tuple[float, float]) -> np.ndarray:
    """The zeros of the time-delay filter G(s) = sum_i A_i exp(-s t_i) (Eq. 16) inside the box
    ``real_range`` x ``imag_range`` of the s plane, sorted by imaginary part.

    G is an exponential polynomial: its zeros lie in a vertical strip and, far up the strip,
    about span / (2 pi) of them per unit of imaginary part (span = t_max - t_min). So Newton's
    method (vectorised, ``_newton``) starts from a grid over the box, a little larger
    than it, with ``STARTS_PER_SPACING`` points per expected spacing 2 pi / span in both
    directions; the limits that land in the box with |G| small are kept, one of each cluster.
    A simple zero is found to rounding; a multiple zero (a ZVD's double zero) converges only
    linearly and is found to about 1e-5 of the spacing, and limits closer than ``SAME_ZERO``
    spacings count as one zero."""
    a = np.asarray(amplitudes, dtype=float)
    t = np.asarray(times, dtype=float)
    keep = a != 0.0
    a, t = a[keep], t[keep] - np.min(t[keep])  # exp(s t_0) G(s) has G's zeros
    span = float(np.max(t)) if t.size else 0.0
    if span == 0.0:
        return np.empty(0, dtype=complex)  # a single impulse (or coincident ones): no zeros
    a = a / np.abs(a).sum()
    (re_low, re_high), (im_low, im_high) = sorted(real_range), sorted(imag_range)
    spacing = 2.0 * np.pi / span

    def grid(low, high):
        overhang = START_OVERHANG * (high - low) + 0.5 * spacing / STARTS_PER_SPACING
        count = int(np.clip(np.ceil((high - low + 2 * overhang) / spacing * STARTS_PER_SPACING),
                            2, 4000)) + 1
        return np.linspace(low - overhang, high + overhang, count)

    re, im = np.meshgrid(grid(re_low, re_high), grid(im_low, im_high))
    starts = (re + 1j * im).ravel()

    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        roots = _newton(a, t, starts)
        e = np.exp(-np.multiply.outer(roots, t))
        residual = np.abs(e @ a)
        scale = np.abs(e) @ np.abs(a)
    small = np.isfinite(residual) & (residual <= 1e-9 * scale)
    margin = 1e-9 * (1.0 + max(abs(re_low), abs(re_high), abs(im_low), abs(im_high)))
    inside = ((roots.real >= re_low - margin) & (roots.real <= re_high + margin)
              & (roots.imag >= im_low - margin) & (roots.imag <= im_high + margin))
    candidates = roots[small & inside]
    candidates = candidates[np.argsort(residual[small & inside])]
    zeros = np.empty(0, dtype=complex)
    for s in candidates:  # best first, so each cluster is represented by its most exact member
        if not np.any(np.abs(zeros - s) <= SAME_ZERO * spacing):
            zeros = np.append(zeros, s)
    return zeros[np.lexsort((zeros.real, zeros.imag))] if zeros.size else zeros


def _newton(a: np.ndarray, t: np.ndarray, starts: np.ndarray, tol: float = 1e-14,
            maxiter: int = 60) -> np.ndarray:
    """Newton's method on G(s) = sum_i a_i exp(-s t_i) from every start at once, each start
    dropped once its step is below ``tol`` (or not finite): where scipy.optimize.newton's
    vectorised form steps every start until the last one converges, and evaluates the
    exponentials twice per step (G and G'), this evaluates them once per step for the starts
    still going, which is most of the zeros figure's cost."""
    s = np.array(starts, dtype=complex)
    going = np.arange(s.size)
    slope = -a * t
    for _ in range(maxiter):
        if not going.size:
            break
        e = np.exp(-np.multiply.outer(s[going], t))
        step = (e @ a) / (e @ slope)
        s[going] -= step
        going = going[np.isfinite(step) & ~(np.abs(step) < tol)]
    return s


def pole_box(poles: np.ndarray) -> tuple[tuple[float, float], tuple[float, float]]:
    """The s-plane region of Fig. 9: the poles' real parts, widened on each side by a quarter of
    the height (lightly damped poles sit almost on a line), times imaginary parts from 0 to 1.3
    times the largest pole frequency (zeros come in conjugate pairs; the upper half shows all)."""
    poles = np.asarray(poles).ravel()
    height = 1.3 * float(np.max(np.abs(poles)))
    margin = 0.25 * height
    return ((float(poles.real.min()) - margin, float(max(poles.real.max(), 0.0)) + margin),
            (0.0, height))


def zeros_figure(study):
    """The zeros of each time-delay filter against the root locus of the plant's poles over the
    validation samples (Fig. 9), one panel per group of shapers, upper half plane."""
    models = _validation(study).models
    if not models:
        raise ValueError("the study has no linear models (no modal method was designed)")
    styles = shaper_styles(study)
    shapers = study.shapers()
    poles = np.concatenate([m.poles for m in models])
    real_range, imag_range = pole_box(poles)
    groups = _groups(study)
    figure, axes = plt.subplots(1, len(groups), figsize=(4.6 * len(groups) + 1.2, 6.4),
                                sharey=True, squeeze=False, layout="constrained")
    for axis, (group, labels) in zip(axes[0], groups):
        upper = poles[poles.imag >= 0]
        axis.plot(upper.real, upper.imag, "o", color="black", markersize=4.5, zorder=3,
                  markeredgecolor="white", markeredgewidth=0.4, label="poles over the samples")
        for label in labels:
            shaper = shapers[label].shaper
            zeros = filter_zeros(shaper.amplitudes, shaper.times, real_range, imag_range)
            style = styles[label]
            axis.plot(zeros.real, zeros.imag, linestyle="none", marker=style["marker"],
                      markerfacecolor="none", markeredgecolor=style["color"], markersize=7,
                      markeredgewidth=1.5,
                      label=f"{display_name(label, shapers[label].role)}: {zeros.size}")
        axis.axvline(0.0, color="grey", linewidth=0.6)
        axis.set_xlim(real_range)
        axis.set_ylim(imag_range[0] - 0.02 * imag_range[1], imag_range[1])
        axis.set_title(group, fontsize=9)
        axis.set_xlabel("Re s [1/s]")
        axis.grid(True, alpha=0.25)
        axis.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12))  # below
    axes[0, 0].set_ylabel("Im s [rad/s]")
    hertz = axes[0, -1].secondary_yaxis("right", functions=(lambda w: w / (2 * np.pi),
                                                            lambda f: f * 2 * np.pi))
    hertz.set_ylabel("Im s / 2 pi [Hz]")
    return figure


def samples_figure(samples: list[dict[str, float]], series: dict[str, np.ndarray],
                   title: str = ""):
    """Values per sample (``series``: name -> one value per sample, one panel each) over the
    first uncertain parameter, or over the sample number where the samples vary more than one:
    what a notebook shows for an evaluation."""
    names = list(samples[0]) if samples else []
    one = len(names) == 1
    x = np.array([s[names[0]] for s in samples]) if one else np.arange(1, len(samples) + 1)
    order = np.argsort(x, kind="stable")
    figure, axes = plt.subplots(1, len(series), figsize=(4.6 * len(series), 3.0),
                                squeeze=False, layout="constrained")
    for axis, (name, values) in zip(axes[0], series.items()):
        values = np.asarray(values, dtype=float)
        axis.plot(x[order], values[order], marker="o", markersize=3.5, color="#1f4e9c")
        if _needs_log(values):
            axis.set_yscale("log")
        axis.set_xlabel(names[0] if one else "sample")
        axis.set_ylabel(name)
        axis.grid(True, which="both", alpha=0.25)
    if title:
        figure.suptitle(title, fontsize=10)
    return figure
