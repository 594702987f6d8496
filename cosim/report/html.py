"""The study as an HTML page with its figures beside it: what was designed and
how much better it does, the paper's kinds of figure (Kumar & Singh 2010, Figs. 4-9, 11-15),
the shaper parameters (Tables 1, 3) and how the design went. Plain HTML with inline CSS; the
page needs no network and no JavaScript. A thin shell over cosim.study.run and cosim.report.figures.
"""

from __future__ import annotations

import base64
import html
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.common.files import write_atomically
from cosim.report import figures
from cosim.report.figures import performance_symbol, study_units, unit_of

FIGURE_FOLDER = "figures"

CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 2em auto;
       max-width: 1150px; padding: 0 1em; color: #1d1d1d; line-height: 1.45; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; }
h2 { font-size: 1.25em; margin-top: 2em; border-bottom: 1px solid #ccc; padding-bottom: 0.2em; }
.sub { color: #555; margin-top: 0; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.88em; }
th, td { border: 1px solid #d0d0d0; padding: 0.25em 0.55em; text-align: right; }
th { background: #f1f3f5; font-weight: 600; vertical-align: bottom; }
td { white-space: nowrap; }
td.name, th.name { text-align: left; }
td.name, td.text { white-space: normal; }
td.text { text-align: left; font-size: 0.95em; }
.nowrap { white-space: nowrap; }
td.best { background: #d9f2d9; font-weight: bold; }
.wide { overflow-x: auto; }
figure { margin: 1.5em 0; }
figure img { max-width: 100%; border: 1px solid #e3e3e3; }
figcaption { font-size: 0.9em; color: #333; margin-top: 0.3em; }
.swatch { display: inline-block; width: 0.9em; height: 0.9em; border-radius: 2px;
          margin-right: 0.35em; vertical-align: -0.1em; }
ul.summary li { margin: 0.25em 0; }
.ok { color: #1b7a1b; } .no { color: #b03a00; }
.advice { background: #fff6e0; border-left: 4px solid #e0a000; padding: 0.5em 0.9em; }
.take { background: #e8f4ea; border-left: 4px solid #2a8a3a; padding: 0.5em 0.9em; }
"""


def shown_path(path, out_dir=None) -> str:
    """How the page and the shaper files name a file: relative to the output folder, so the
    folder can move with its inputs and never tells this machine's layout; only the file's name
    where the two share nothing but the filesystem's root (or a drive)."""
    path = Path(path).resolve()
    if out_dir is None:
        return path.name
    base = Path(out_dir).resolve()
    try:
        common = Path(os.path.commonpath([path, base]))
    except ValueError:  # different drives
        return path.name
    if common == Path(common.anchor):
        return path.name
    return Path(os.path.relpath(path, base)).as_posix()


def figure_count(study) -> int:
    """How many figures ``write_report`` draws for ``study``."""
    return len(_figure_list(study))


def write_report(study, out_dir, progress=None) -> Path:
    """Write ``out_dir/report.html`` with its figures inline (data: URIs, so the page can be
    moved or mailed alone) and as ``out_dir/figures/*.png`` beside it, each file whole or not
    at all; returns the page's path."""
    out_dir = Path(out_dir)
    (out_dir / FIGURE_FOLDER).mkdir(parents=True, exist_ok=True)
    shown = []
    for name, draw, caption in _figure_list(study):
        png = figures.png_bytes(draw(study))
        write_atomically(out_dir / FIGURE_FOLDER / f"{name}.png", png)
        shown.append((data_uri(png), caption))
        if progress is not None:
            progress.step(f"figure {name}")
    page = out_dir / "report.html"
    write_atomically(page, render(study, shown, out_dir))
    if progress is not None:
        progress.step("report.html")
    return page


def data_uri(png: bytes) -> str:
    """A PNG as a data: URI, for an image the page carries itself."""
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def _figure_list(study) -> list[tuple[str, Callable, str]]:
    spec = study.spec
    F, T = performance_symbol(spec), spec.final_time
    n_val = len(study.sets["validation"].samples)
    n_des = len(study.sets["design"].samples)
    two = len(spec.uncertain) >= 2
    over = " and ".join(p.name for p in spec.uncertain[:2])
    items = [
        ("performance", figures.performance_figure,
         (f"The performance index {F} at the final time over {over} for every shaper "
          f"(paper: Figs. 4 and 11). " +
          (f"One map per shaper over the {n_val} validation samples; crosses mark the {n_des} "
           "design samples." if two else
           f"Lines: the {n_val} validation samples; markers: the {n_des} design samples; "
           "horizontal lines of the same colour and dash: each shaper's mean over the "
           "validation set; stars: a worst found between the validation samples, where it "
           "lies above theirs."))),
        ("residual", figures.residual_figure,
         (f"The residual vibration after T, the peak of |{spec.output} - y_f| over each "
          "sample's settle window with the input held, over "
          f"{over} for every shaper, drawn as the paper draws {F} (Figs. 4 and 11). " +
          (f"One map per shaper over the {n_val} validation samples; crosses mark the {n_des} "
           "design samples." if two else
           f"Lines: the {n_val} validation samples; markers: the {n_des} design samples; "
           "horizontal lines: each shaper's mean over the validation set; stars: a worst "
           "found between the validation samples, where it lies above theirs."))),
        ("after", figures.after_figure,
         (f"{spec.output} - y_f over the settle window after T for every shaper: at the "
          f"nominal parameters ({_nominal_text(spec)}), left, and at each shaper's own worst "
          "validation sample by residual, right; dashed: the settle band "
          f"(+-{100 * spec.settle_band:g}% of the move). The y range is set by the shaped "
          "runs, so the unshaped step may leave it.")),
        ("performance_box", figures.performance_box_figure,
         (f"Box plots of {F} over the validation set (paper: Figs. 5 and 12): box from the "
          "lower to the upper quartile, black line at the median, whiskers to the minimum and "
          "maximum.")),
        ("references", figures.reference_figure,
         (f"The shaped reference profiles, staircases from the initial to the final reference "
          f"(paper: Figs. 6 and 13); the vertical line marks T = {T:g} s. The classic "
          "baselines are built for the nominal plant's modes and may end after T.")),
        ("response", figures.response_figure,
         (f"The output of interest {spec.output} at the nominal parameters "
          f"({_nominal_text(spec)}) for every shaper, the whole run continued over the settle "
          "window, and a zoom after 0.8 T (paper: Figs. 7 and 14); the vertical line marks "
          f"T = {T:g} s. The zoom's range is set by the shaped runs, so the unshaped step may "
          "leave it.")),
    ]
    models = study.sets["validation"].models or study.sets["design"].models
    if models:
        count = len(models)
        if all(m.modes is not None for m in models):  # weights need M (an energy output)
            items.append(
                ("modal_weights", figures.modal_weights_figure,
                 (f"Box plots of the modal weights over {count} samples (paper: Figs. 8 and "
                  "15): alpha_i of Eq. 27 (modal displacement) and gamma_i^2 of Eq. 30 "
                  "(observability), modes by increasing frequency, labelled with the nominal "
                  "frequencies. Whiskers to the extremes.")))
        items += [
            ("zeros", figures.zeros_figure,
             ("Zeros of each time-delay filter, the roots of sum_i A_i exp(-s t_i) = 0 (Eq. 16), "
              f"against the root locus of the plant's poles over the {count} samples (dots) "
              "(paper: Fig. 9). Upper half plane (zeros and poles come in conjugate pairs). "
              "The zeros are found by Newton's method from a grid of starting points over the "
              "box shown (the poles' real parts widened by a quarter of the height, imaginary "
              "parts to 1.3 times the largest pole frequency), several per expected zero "
              "spacing 2 pi / (t_last - t_first), deduplicated; the legend counts the zeros "
              "found in the box.")),
        ]
    return items


def _nominal_text(spec) -> str:
    return ", ".join(f"{name} = {value:g}" for name, value in spec.nominal.items())


def _e(value) -> str:
    return html.escape(str(value))


def _number(value: float, digits: int = 4) -> str:
    if value is None or not math.isfinite(value):
        return "&ndash;"
    return _e(f"{value:.{digits}g}")


def render(study, shown: list[tuple[str, str]], out_dir=None) -> str:
    """The page's HTML, given the figures' sources (data: URIs or paths) and captions;
    ``out_dir``: the folder the page is written to, which the FMU's and spec's paths are
    given relative to (default: their file names alone)."""
    spec = study.spec
    title = f"cosim report: {spec.name}"
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{_e(title)}</title>",
        f"<style>{CSS}</style></head><body>",
        f"<h1>{_e(title)}</h1>",
        (f'<p class="sub">FMU <code>{_e(shown_path(spec.fmu, out_dir))}</code>; spec '
         f"<code>{_e(shown_path(spec.path, out_dir))}</code> (paths relative to this page's "
         "folder). Minimax time-delay filters after Kumar &amp; Singh (2010).</p>"),
        _summary(study),
        "<h2>Figures</h2>",
    ]
    for number, (source, caption) in enumerate(shown, start=1):
        parts.append(f'<figure><img src="{_e(source)}" alt="{_e(caption[:120])}">'
                     f"<figcaption><b>Figure {number}.</b> {_e(caption)}</figcaption></figure>")
    parts += [_shaper_table(study), _cycle_table(study), _cost_table(study),
              _controller_section(study), _design_details(study),
              _run_details(study, out_dir), "</body></html>"]
    return "\n".join(parts)


def _best(flag: bool) -> str:
    return ' class="best"' if flag else ""


def _ends_after_T(study, evaluation) -> bool:
    return evaluation.shaper.final_time > study.spec.final_time * (1 + 1e-12)


def times_text(reference: float, value: float, what: str | None = None) -> str:
    """How ``value`` compares with ``reference`` (named ``what``), read the right way round:
    "2.5 times lower than the energy shaper's", "1.6 times higher", never "0.615 times
    lower"."""
    if value <= 0 or reference <= 0:
        return ""
    ratio = reference / value
    than = f" than {what}" if what else ""
    if abs(ratio - 1.0) < 0.005:
        return f"the same as {what}" if what else "the same"
    if ratio >= 1.0:
        return f"{ratio:.3g} times lower{than}"
    return f"{1.0 / ratio:.3g} times higher{than}"


def _ranks(values: dict[str, float], labels: list[str]) -> dict[str, int]:
    order = sorted(labels, key=lambda label: values[label])
    return {label: order.index(label) + 1 for label in labels}


def misjudged(at_T: dict[str, float], residual: dict[str, float]) -> list[str]:
    """The shapers whose worst index at T is among the best third while their worst residual
    after T is among the worst third: those a reader of F alone would pick wrongly."""
    labels = list(at_T)
    third = max(1, len(labels) // 3)
    by_T, by_residual = _ranks(at_T, labels), _ranks(residual, labels)
    return [label for label in labels
            if by_T[label] <= third and by_residual[label] > len(labels) - third]


def settling_text(value: float) -> str:
    """A shaper's worst settling time after T as the ranking table writes it."""
    if not math.isfinite(value):
        return "not settled"
    if value == 0.0:
        return "in band at T"
    return f"{value:.3g}"


@dataclass
class _Standing:
    """How the shapers stand on the validation samples: each one's worst and mean residual
    after T, worst F at T and worst settling time; those that end after T (``late``, not
    ranked) and the others (``fair``, ranked by residual and by F, ``best`` by residual)."""

    residual: dict[str, float]
    residual_mean: dict[str, float]
    worst: dict[str, float]
    settling: dict[str, float]
    late: list[str]
    fair: list[str]
    by_residual: dict[str, int]
    by_F: dict[str, int]
    best: str
    designed: list[str]


def _standing(study) -> _Standing:
    validation = study.evaluations["validation"]
    residual = {label: e.worst_value("residual") for label, e in validation.items()}
    worst = {label: e.worst_value("performance") for label, e in validation.items()}
    late = [label for label, e in validation.items() if _ends_after_T(study, e)]
    fair = [label for label in validation if label not in late] or list(validation)
    return _Standing(
        residual=residual,
        residual_mean={label: float(np.mean(e.residual)) for label, e in validation.items()},
        worst=worst,
        settling={label: float(np.max(e.settling_time)) for label, e in validation.items()},
        late=late, fair=fair, by_residual=_ranks(residual, fair), by_F=_ranks(worst, fair),
        best=min(fair, key=residual.get),
        designed=[label for label, e in validation.items() if e.role == "designed"])


@dataclass
class _Units:
    """The units the page writes beside the output, the index and the input ("" for none)."""

    output: str
    performance: str
    input: str

    @classmethod
    def of(cls, study) -> _Units:
        units = study_units(study)
        spec = study.spec
        return cls(unit_of(spec.output, units), unit_of(spec.performance, units),
                   unit_of(study.input_name, units))


def _amount(value: float, unit: str) -> str:
    """A number with its unit after it, as running text writes it."""
    text = _number(value)
    return f"{text} {_e(unit)}" if unit and text != "&ndash;" else text


def _summary(study) -> str:
    """What was designed and how it does: a paragraph, the findings, the ranked table."""
    standing = _standing(study)
    return "\n".join([*_summary_intro(study, standing), *_summary_findings(study, standing),
                      *_take_this(study, standing), *_settle_advice(study, standing),
                      *_summary_table(study, standing)])


def _summary_intro(study, standing: _Standing) -> list[str]:
    """The heading and the paragraph saying what was designed, for what, and how it is judged."""
    spec = study.spec
    designed = standing.designed
    units = study_units(study)
    parameters = "; ".join(
        f"{p.name} in [{p.low:g}, {p.high:g}]{_unit_after(unit_of(p.name, units))} "
        f"(nominal {p.nominal:g})" for p in spec.uncertain)
    symbol = performance_symbol(spec)
    index = (f"the performance index {_e(symbol)}" if symbol == spec.performance else
             f"the performance index F = <code>{_e(spec.performance)}</code>")
    u = _Units.of(study)
    return [
        "<h2>What was designed and why it is better</h2>",
        (f"<p>{len(designed)} minimax time-delay filter{'s' if len(designed) != 1 else ''} "
         f"({_e(', '.join(designed))}) of {spec.impulses} impulses for a move of "
         f"{_e(study.input_name)} from {spec.initial:g} to {spec.final:g}{_unit_after(u.input)} "
         f"in T = {spec.final_time:g} s, "
         "each minimising its method's worst cost over the design samples (Eq. 18), robust "
         f"over {_e(parameters)}. Every shaper is judged by what the machine does after the "
         f"move: the residual, the peak of |{_e(spec.output)} - y_f|{_unit_in(u.output)} "
         "over a settle window after T with the input held (by default three periods of the "
         "slowest mode at each sample), "
         f"on a validation set of {len(study.sets['validation'].samples)} samples "
         f"({spec.validation_factor} times finer than the {len(study.sets['design'].samples)} "
         f"design samples); {index}{_unit_in(u.performance)} read at the single "
         "instant T is shown beside it.</p>"),
    ]


def _unit_after(unit: str) -> str:
    return f" {_e(unit)}" if unit else ""


def _unit_in(unit: str) -> str:
    return f" (in {_e(unit)})" if unit else ""


def _summary_findings(study, standing: _Standing) -> list[str]:
    """The list of findings: each designed shaper's residual against the energy shaper's and
    the step's, the best, those F at T misjudges, the late ones and those that start late."""
    F = performance_symbol(study.spec)
    u = _Units.of(study)
    s = standing
    residual, worst, fair = s.residual, s.worst, s.fair
    lines = ['<ul class="summary">']
    references = [(name, residual[name]) for name in ("energy", "step")
                  if name in residual and residual[name] > 0]
    for label in s.designed:
        what = {"energy": "the energy shaper's", "step": "the unshaped step's"}
        comparisons = [times_text(ref, residual[label], what[name])
                       for name, ref in references if name != label]
        comparisons = [c for c in comparisons if c]
        lines.append(
            f"<li><b>{_e(label)}</b>: worst-case residual {_amount(residual[label], u.output)}, "
            f"mean {_amount(s.residual_mean[label], u.output)}" +
            (f"; worst case {_e(', '.join(comparisons))}" if comparisons else "") +
            f"; worst-case {_e(F)} at T {_amount(worst[label], u.performance)}.</li>")
    lines.append(f"<li>Lowest worst-case residual among shapers that end by T: "
                 f"<b>{_e(s.best)}</b> ({_amount(residual[s.best], u.output)}).</li>")
    for label in misjudged({k: worst[k] for k in fair}, {k: residual[k] for k in fair}):
        lines.append(
            f"<li><b>{_e(label)}</b> has one of the lowest worst-case {_e(F)} at T (rank "
            f"{s.by_F[label]} of {len(fair)}) but one of the highest residuals after T (rank "
            f"{s.by_residual[label]} of {len(fair)}, {_amount(residual[label], u.output)}): "
            f"{_e(F)} at the single instant T misses the vibration that follows; judge it by "
            "the residual.</li>")
    if s.late:
        lines.append(f"<li>{_e(', '.join(s.late))} end{'s' if len(s.late) == 1 else ''} after "
                     "T (classic shapers take as long as their modes need) and are read at "
                     "their own last impulse, marked &dagger; below; they are not ranked.</li>")
    for label, evaluation in study.evaluations["validation"].items():
        start = evaluation.shaper.times[0]
        if start > 0:
            lines.append(f"<li><b>{_e(label)}</b> starts the move late, at {start:.4g} s: its "
                         "first impulses were negligible (below 1e-9 of the move) and were "
                         "dropped.</li>")
    lines.append("</ul>")
    return lines


def best_design(study) -> str | None:
    """The designed method to take: the lowest worst-case residual on the validation set among
    the designs that end by T (any design where none does)."""
    s = _standing(study)
    designed = [label for label in s.designed if label in s.fair] or s.designed
    return min(designed, key=s.residual.get) if designed else None


def _take_this(study, standing: _Standing) -> list[str]:
    """Which file of the folder to take to the machine, and the command that exports it."""
    method = best_design(study)
    if method is None:
        return []
    name = f"shaper-{method}.toml"
    cycle = study.spec.cycle_time
    cycle_text = f"{cycle:g}" if cycle is not None else "TS"
    c_command = f"cosim export {name} --format c --cycle-time {cycle_text} -o shaper-{method}.h"
    st_command = (f"cosim export {name} --format st --cycle-time {cycle_text} "
                  f"-o shaper-{method}.st")
    where = ("at the spec's controller cycle time" if cycle is not None else
             "with TS your controller's cycle time in seconds")
    others = ""
    if standing.best != method:
        role = study.evaluations["validation"][standing.best].role
        others = (f" The {_e(standing.best)} shaper (a {_e(role)} one) ranks above it here "
                  f"with {_number(standing.residual[standing.best])}; it is no file of this "
                  "folder: <code>cosim shaper</code> writes classic shapers.")
    return [(f'<p class="take" id="take-this"><b>Which file to take:</b> <code>{_e(name)}</code> '
             f"in this folder, the best-ranked design (lowest worst-case residual after T, "
             f"{_number(standing.residual[method])}{_unit_after(_Units.of(study).output)}). "
             f"Export it for the machine's controller with <code>{_e(c_command)}</code> (C) or "
             f"<code>{_e(st_command)}</code> (IEC 61131-3 Structured Text), {_e(where)}."
             f"{others}</p>")]


def _slowest_modes(models) -> list[tuple[float, float]]:
    """Each sample's slowest oscillating mode: (frequency omega [rad/s], decay rate sigma =
    -Re(pole) [1/s]), from the poles of its linearization; (nan, nan) where it has none."""
    found = []
    for model in models or []:
        poles = np.asarray(getattr(model, "poles", np.empty(0)), dtype=complex).ravel()
        scale = float(np.max(np.abs(poles))) if poles.size else 0.0
        oscillating = poles[poles.imag > 1e-9 * max(scale, 1.0)]
        if oscillating.size == 0:
            found.append((math.nan, math.nan))
            continue
        slowest = oscillating[np.argmin(oscillating.imag)]
        found.append((float(slowest.imag), float(-slowest.real)))
    return found


def settle_estimate(residual: float, band: float, step_residual: float | None,
                    frequencies: tuple[float, float], decay: float) -> dict[str, float]:
    """How far a design is from settling, for the slowest mode alone: ``wait``, the seconds
    after T its decay ``exp(-decay t)`` needs to bring ``residual`` into ``band`` (inf when it
    does not decay); and the length of the shortest ZV shaper convolved with itself (the ZVD
    family) that brings ``step_residual`` (the unshaped step's) into the band over the
    frequency range ``frequencies`` [rad/s]: ``copies`` ZVs of delay ``delay`` each, ``length``
    = copies x delay seconds, ``copies + 1`` impulses. A ZV of delay tau leaves |cos(omega
    tau / 2)| of an undamped mode's vibration; tau = 2 pi / (low + high) makes that equal, and
    smallest, at both ends of the range."""
    wait = math.log(residual / band) / decay if decay > 0 and residual > band else math.inf
    if residual <= band:
        wait = 0.0
    low, high = sorted(frequencies)
    delay = 2 * math.pi / (low + high)
    left = abs(math.cos(math.pi * low / (low + high)))  # the same at both ends of the range
    copies = math.nan
    if step_residual is not None and step_residual > band:
        copies = 1 if left < 1e-12 else math.ceil(math.log(band / step_residual)
                                                 / math.log(left) - 1e-9)
    return {"wait": wait, "delay": delay, "copies": copies, "length": copies * delay,
            "left": left}


def seconds_text(value: float) -> str:
    """A duration in seconds as running text writes it: three digits, whole seconds from 100."""
    return f"{value:.0f}" if value >= 100 else f"{value:.3g}"


def _settle_advice(study, standing: _Standing) -> list[str]:
    """Said once, where no shaper that ends by T settles at every validation sample: by how much
    the best misses the band, how long the slowest mode takes to bring it in, and about how long
    a shaper would have to be."""
    s = standing
    if any(math.isfinite(s.settling[label]) for label in s.fair):
        return []
    spec = study.spec
    u = _Units.of(study)
    validation = study.sets["validation"]
    evaluation = study.evaluations["validation"][s.best]
    worst_sample = int(np.argmax(evaluation.residual))
    windows = validation.windows or []
    band = (windows[worst_sample].band if worst_sample < len(windows) else
            spec.settle_band * abs(spec.final - spec.initial))
    percent = f"{100 * spec.settle_band:g}% of the move"
    text = [f"<b>No shaper of {spec.impulses} impulses in T = {spec.final_time:g} s settles.</b> "
            f"None that ends by T brings |{_e(spec.output)} - y_f| inside the settle band "
            f"(&plusmn;{_amount(band, u.output)}, {_e(percent)}) within the settle window at "
            f"every validation sample; the lowest worst-case residual, "
            f"{_amount(s.residual[s.best], u.output)} ({_e(s.best)}), is "
            f"{s.residual[s.best] / band:.3g} times the band."]
    modes = _slowest_modes(validation.models)
    known = [(w, d) for w, d in modes if math.isfinite(w)]
    if known and worst_sample < len(modes) and math.isfinite(modes[worst_sample][0]):
        omegas = [w for w, _ in known]
        low, high = min(omegas), max(omegas)
        omega, decay = modes[worst_sample]
        zeta = decay / math.hypot(omega, decay)
        step = s.residual.get("step")
        estimate = settle_estimate(s.residual[s.best], band, step, (low, high), decay)
        span = (f"{low:.3g}-{high:.3g} rad/s ({low / (2 * math.pi):.3g}-"
                f"{high / (2 * math.pi):.3g} Hz)" if high > low * (1 + 1e-6) else
                f"{low:.3g} rad/s ({low / (2 * math.pi):.3g} Hz)")
        if math.isfinite(estimate["wait"]):
            wait = (f"decays from that residual into the band only about "
                    f"{seconds_text(estimate['wait'])} s after T")
            wait += (", so waiting is no cure." if estimate["wait"] > 3 * spec.final_time else
                     "; accepting that wait is one way.")
        else:
            wait = "does not decay, so waiting is no cure."
        text.append(f"The slowest mode, {span} over the samples with damping ratio "
                    f"{zeta:.2g} at the worst sample, {wait}")
        if math.isfinite(estimate["copies"]):
            copies = int(estimate["copies"])
            length = estimate["length"]
            text.append(
                f"A longer shaper is: a ZV shaper for that frequency range convolved "
                f"{copies} times with itself ({copies + 1} impulses, {seconds_text(length)} s long) "
                f"would bring even the unshaped step's residual ({_amount(step, u.output)}), were it "
                "all in that mode, inside the band at every sample. As an estimate, "
                f"set <code>[manoeuvre] final_time</code> to about {seconds_text(length)} s and "
                f"<code>[filter] impulses</code> to at least {max(copies + 1, spec.impulses)}, "
                "and design again (a minimax design of that length usually does better than "
                "the ZV series); or widen <code>[manoeuvre] settle_band</code>.")
    return [f'<p class="advice" id="settle-advice">{" ".join(text)}</p>']


def _summary_table(study, standing: _Standing) -> list[str]:
    """The shapers ranked by worst residual on the validation set, the late ones last."""
    spec = study.spec
    F = performance_symbol(spec)
    u = _Units.of(study)
    s = standing
    validation = study.evaluations["validation"]
    design = study.evaluations["design"]
    styles = figures.shaper_styles(study)
    band = f"{100 * spec.settle_band:g}% of the move"
    residual_unit = f" [{_e(u.output)}]" if u.output else ""
    F_unit = f" [{_e(u.performance)}]" if u.performance else ""
    lines = [
        "<p>Ranked by the worst-case residual after T on the validation set (searched for "
        "between its samples too); the settling "
        f"time is the longest over the samples, in seconds after T, until "
        f"|{_e(spec.output)} - y_f| stays within {_e(band)} (&ldquo;in band at T&rdquo;: "
        "inside it from T on at every sample; &ldquo;not settled&rdquo;: outside it at the "
        "end of the settle window at some sample).</p>"
        '<div class="wide"><table id="summary-table"><tr>'
        '<th>rank</th><th class="name">shaper</th><th>role</th>'
        "<th>last impulse [s]</th>"
        f"<th>worst residual{residual_unit}</th><th>mean residual{residual_unit}</th>"
        "<th>worst settling after T [s]</th>"
        f"<th>worst {_e(F)} at T{F_unit}</th><th>rank by {_e(F)}</th>"
        f"<th>worst {_e(F)}, design samples{F_unit}</th>"
        '<th class="name">worst residual against energy, step</th></tr>']
    order = sorted(s.fair, key=s.residual.get) + [label for label in validation
                                                  if label in s.late]
    best_F = min(s.fair, key=s.worst.get)
    for label in order:
        evaluation = validation[label]
        colour = figures.css_colour(styles[label]["color"])
        dagger = " &dagger;" if label in s.late else ""
        ratios = []
        for name in ("energy", "step"):
            if evaluation.role == "designed" and name in s.residual and label != name:
                text = times_text(s.residual[name], s.residual[label])
                if text:
                    ratios.append(f"{_e(name)}: {_e(text)}")
        lines.append(
            f"<tr><td>{s.by_residual.get(label, '&ndash;')}</td>"
            f'<td class="name"><span class="nowrap"><span class="swatch" '
            f'style="background:{colour}"></span>{_e(label)}{dagger}</span></td>'
            f"<td>{_e(evaluation.role)}</td>"
            f"<td>{evaluation.shaper.final_time:.3f}</td>"
            f"<td{_best(label == s.best)}>{_number(s.residual[label])}</td>"
            f"<td>{_number(s.residual_mean[label])}</td>"
            f"<td>{settling_text(s.settling[label])}</td>"
            f"<td{_best(label == best_F)}>{_number(s.worst[label])}</td>"
            f"<td>{s.by_F.get(label, '&ndash;')}</td>"
            f"<td>{_number(float(np.max(design[label].performance)))}</td>"
            f'<td class="text">{"<br>".join(ratios) or "&ndash;"}</td></tr>')
    lines.append("</table></div>")
    return lines


# Shapers per table of impulses: more go to a further table below, so the page never scrolls
# sideways (a spec with the paper's shapers and every classic baseline has eleven).
SHAPER_COLUMNS = 7


def _shaper_table(study) -> str:
    """Amplitude and time of each impulse, one column per shaper (Tables 1, 3), at most
    ``SHAPER_COLUMNS`` shapers to a table."""
    shapers = list(study.shapers().items())
    lines = ["<h2>Shaper parameters</h2>",
             ("<p>A_i, t_i [s] of each impulse (paper: Tables 1 and 3); the last row is the "
              "sum of the amplitudes, G(0).</p>")]
    for part, first in enumerate(range(0, len(shapers), SHAPER_COLUMNS)):
        chunk = shapers[first:first + SHAPER_COLUMNS]
        rows = max(len(e.shaper.times) for _, e in chunk)
        head = "".join(f"<th>{_e(label).replace('-', '-<wbr>')}</th>" for label, _ in chunk)
        suffix = "" if part == 0 else f"-{part + 1}"
        lines += [f'<div class="wide"><table id="shaper-table{suffix}">',
                  f'<tr><th class="name">A_i, t_i</th>{head}</tr>']
        for i in range(rows):
            cells = []
            for _, evaluation in chunk:
                shaper = evaluation.shaper
                if i < len(shaper.times):
                    cells.append(f"<td>{amplitude_text(shaper.amplitudes[i])}, "
                                 f"{shaper.times[i]:.3f}</td>")
                else:
                    cells.append("<td></td>")
            lines.append(f'<tr><td class="name">A_{i}, t_{i}</td>{"".join(cells)}</tr>')
        sums = "".join(f"<td>{amplitude_text(e.shaper.gain)}</td>" for _, e in chunk)
        lines.append(f'<tr><td class="name">sum A_i</td>{sums}</tr></table></div>')
    return "\n".join(lines)


def _cycle_table(study) -> str:
    """Each design as the machine runs it: rounded to the spec's controller cycle time."""
    if not study.at_cycle:
        return ""
    spec = study.spec
    F = performance_symbol(spec)
    u = _Units.of(study)
    Fu, yu = (f" [{_e(unit)}]" if unit else "" for unit in (u.performance, u.output))
    validation = study.evaluations["validation"]
    lines = [f"<h2>At the controller's cycle time ({spec.cycle_time:g} s)</h2>",
             ("<p>Each designed shaper with its impulse times rounded to whole cycles of "
              f"{spec.cycle_time:g} s, as <code>cosim export --cycle-time {spec.cycle_time:g}"
              "</code> writes it (impulses on one cycle merged, the sum of the amplitudes "
              "kept), evaluated again on the validation samples: the performance index at T "
              "and the residual, the peak of |y - y_f| over the settle window after T.</p>"),
             '<div class="wide"><table id="cycle-table"><tr><th class="name">shaper</th>'
             "<th>largest shift [s]</th><th>impulses</th>"
             f"<th>worst {_e(F)} as designed{Fu}</th><th>worst {_e(F)} rounded{Fu}</th>"
             f"<th>mean {_e(F)} rounded{Fu}</th><th>worst residual as designed{yu}</th>"
             f"<th>worst residual rounded{yu}</th></tr>"]
    for method, (rounded, evaluation) in study.at_cycle.items():
        lines.append(
            f'<tr><td class="name">{_e(method)}</td><td>{rounded.largest_shift:.3g}</td>'
            f"<td>{len(rounded.delays)}</td>"
            f"<td>{_number(float(np.max(validation[method].performance)))}</td>"
            f"<td>{_number(float(np.max(evaluation.performance)))}</td>"
            f"<td>{_number(float(np.mean(evaluation.performance)))}</td>"
            f"<td>{_worst(validation[method].residual)}</td>"
            f"<td>{_worst(evaluation.residual)}</td></tr>")
    lines.append("</table></div>")
    return "\n".join(lines)


def _worst(values) -> str:
    return "&ndash;" if values is None else _number(float(np.max(values)))


def amplitude_text(value: float) -> str:
    """How the shaper table writes an amplitude."""
    return f"{value:.4f}"


def _cost_table(study) -> str:
    """Each design method's worst cost for every shaper, on both sets."""
    methods = [m for m in study.spec.methods
               if all(m in e.costs for s in study.evaluations.values() for e in s.values())]
    if not methods:
        return ""
    validation, design = study.evaluations["validation"], study.evaluations["design"]
    output = _Units.of(study).output
    unit = {"direct": f" [{_e(output)}]" if output else ""}  # direct's cost is the residual
    head = "".join(f"<th>{_e(m)}<br>design{unit.get(m, '')}</th>"
                   f"<th>{_e(m)}<br>validation{unit.get(m, '')}</th>" for m in methods)
    lines = ["<h2>Worst design cost of each method</h2>",
             ("<p>max over the samples of each method's cost (Eqs. 17, 28, 31; direct: the "
              "residual after T) for every shaper; lowest per column among shapers that end "
              "by T highlighted.</p>"),
             f'<div class="wide"><table id="cost-table"><tr><th class="name">shaper</th>{head}</tr>']
    fair = [label for label, e in validation.items() if not _ends_after_T(study, e)] or \
        list(validation)
    best = {}
    for m in methods:
        for name, evaluations in (("design", design), ("validation", validation)):
            best[m, name] = min(fair, key=lambda label: np.max(evaluations[label].costs[m]))
    for label in validation:
        cells = []
        for m in methods:
            for name, evaluations in (("design", design), ("validation", validation)):
                value = float(np.max(evaluations[label].costs[m]))
                cells.append(f"<td{_best(best[m, name] == label)}>{_number(value)}</td>")
        lines.append(f'<tr><td class="name">{_e(label)}</td>{"".join(cells)}</tr>')
    lines.append("</table></div>")
    return "\n".join(lines)


def _design_details(study) -> str:
    lines = ["<h2>Design details</h2>",
             ('<div class="wide"><table id="design-table"><tr><th class="name">method</th>'
              '<th>worst design cost</th><th>converged</th><th class="name">optimizer '
              "message</th><th>starts</th><th>candidates</th><th>co-simulations</th>"
              '<th class="name">starts: worst cost (converged)</th></tr>')]
    for method, result in study.designs.items():
        state = ('<span class="ok">yes</span>' if result.success
                 else '<span class="no">no</span>')
        starts = "; ".join(f"{s.start}: {s.worst:.4g} ({'yes' if s.success else 'no'}, "
                           f"{s.nit} it.)" for s in result.starts)
        lines.append(f'<tr><td class="name">{_e(method)}</td><td>{_number(result.worst)}</td>'
                     f'<td>{state}</td><td class="name">{_e(result.message)}</td>'
                     f"<td>{len(result.starts)}</td><td>{result.nfev}</td><td>{result.runs}</td>"
                     f'<td class="name">{_e(starts)}</td></tr>')
    lines.append("</table></div>")
    return "\n".join(lines)


def _controller_section(study) -> str:
    """The loop cosim closed around a bare plant: the law, the coupling and its error, and
    what each shaper asks of the drive at its worst validation sample."""
    c = study.spec.controller
    if c is None:
        return ""
    law = f"u = {c.kp:g} (r - {c.position})" if c.kp is not None else f"u = kp (r - {c.position})"
    rate = c.velocity or f"d{c.position}/dt (filtered, tau = kd/(20 kp))"
    law += f" - {c.kd:g} {rate}" if c.kd is not None else f" - kd {rate}"
    if c.kind == "pid":
        law += f" + {c.ki:g} integral(r - {c.position})" if c.ki is not None else " + ki integral"
    if c.limit is not None:
        law += f", clipped to |{c.actuator}| <= {c.limit:g}"
    lines = ["<h2>Controller</h2>",
             f"<p>cosim closes the bare plant with a {_e(c.kind.upper())} loop on "
             f"<code>{_e(c.actuator)}</code>: {_e(law)}. The shaper drives its reference r"
             + (f"; the closed loop's energy is the plant's {_e(study.spec.energy)} plus 0.5 kp "
                "(position - r)<sup>2</sup>" if study.spec.energy else "") + ".</p>"]
    k = study.coupling
    if k is None:
        lines.append("<p>Coupling: exact. The plant's Model Exchange equations and the "
                     "controller are one ODE, integrated with error control and restarted at "
                     "every switching time.</p>")
    else:
        restarts = ("the design's neighbouring candidates restart from saved FMU states"
                    if k.restores else "the FMU cannot get and set its state, so every design "
                    "candidate's finite-difference neighbours are co-simulated from t = 0 (slower)")
        from cosim.control.loop import COUPLINGS, coupling_of

        name = coupling_of(study.spec.fmu, c, {**study.spec.parameters, **study.spec.nominal},
                           k.step)
        how, expected = (f"{name}: {COUPLINGS[name][0]}", f"the {name} coupling is order "
                         f"{COUPLINGS[name][1]}") if name else ("", "")
        lines.append(
            f"<p>Coupling: at communication points every {_number(k.step)} s"
            + (f", {_e(how)}" if how else "") + ". The coupling error at T (largest state "
            f"difference against {_e(k.against)}, first shaper, nominal parameters) is "
            f"{_number(k.error, 3)} at this step and {_number(k.half_step_error, 3)} at half of "
            f"it (order {_number(k.order, 2)}" + (f"; {_e(expected)}" if expected else "")
            + f"); {_e(restarts)}.</p>")
    if study.actuator:
        head = "<tr><th class=\"name\">shaper</th><th>worst sample</th>"
        head += f"<th>peak |{_e(c.actuator)}|</th>"
        if c.limit is not None:
            head += "<th>saturated [s]</th><th>saturated short of r at T</th>"
        rows = [head + "</tr>"]
        for label, d in study.actuator.items():
            where = ", ".join(f"{n} = {v:g}" for n, v in d.parameters.items())
            row = (f'<tr><td class="name">{_e(label)}</td><td>{_e(where)}</td>'
                   f"<td>{_number(d.peak)}</td>")
            if c.limit is not None:
                row += (f"<td>{_number(d.saturated_time)}</td>"
                        f"<td>{'yes' if d.short_of_reference else 'no'}</td>")
            rows.append(row + "</tr>")
        lines += ["<p>Actuator demand over the manoeuvre at each shaper's worst validation "
                  "sample:</p>", '<table id="actuator-table">', *rows, "</table>"]
    return "\n".join(lines)


def modes_text(model) -> str:
    """A sample's flexible modes as frequency in Hz and rad/s and damping ratio, lowest first."""
    try:
        modes = model.flexible_modes()
    except (AttributeError, TypeError):  # no modes of either kind at this sample
        return ""
    return "; ".join(f"{hz:.4g} Hz ({2 * math.pi * hz:.4g} rad/s), damping {zeta:.3g}"
                     for hz, zeta in modes)


def _run_details(study, out_dir=None) -> str:
    spec = study.spec
    fixed = ", ".join(f"{k} = {v:g}" for k, v in spec.parameters.items()) or "none"
    rows = [
        ("FMU", shown_path(spec.fmu, out_dir)),
        ("spec", shown_path(spec.path, out_dir)),
        ("input / output of interest / performance index",
         f"{study.input_name} / {spec.output} / {spec.performance}"),
        ("fixed parameters", fixed),
        ("uncertain parameters", "; ".join(
            f"{p.name} in [{p.low:g}, {p.high:g}], nominal {p.nominal:g}, {p.distribution}"
            for p in spec.uncertain)),
        ("sampling", (f"{spec.sampling}: {len(study.sets['design'].samples)} design samples, "
                      f"{len(study.sets['validation'].samples)} validation samples")),
        ("filter", (f"{spec.impulses} impulses in [0, {spec.final_time:g}] s, amplitudes in "
                    f"[{spec.amplitude_bounds[0]:g}, {spec.amplitude_bounds[1]:g}], minimum "
                    f"spacing {spec.min_spacing:g} s")),
        *([("nominal flexible modes", modes_text(study.nominal))]
          if study.nominal is not None and modes_text(study.nominal) else []),
        ("optimizer", (f"{spec.starts} starts, seed {spec.seed}, tolerance "
                       f"{spec.optimizer_tolerance:g}, at most {spec.max_iterations} iterations")),
        ("co-simulations", f"{study.runs}"),
        ("elapsed", f"{study.elapsed:.1f} s"),
    ]
    if getattr(study, "interface_reason", None):  # which FMI interface ran, and why
        rows.append(("interface", study.interface_reason))
    lines = ["<h2>Run</h2>", '<table id="run-table">']
    lines += [f'<tr><th class="name">{_e(k)}</th><td class="name">{_e(v)}</td></tr>'
              for k, v in rows]
    lines.append("</table>")
    notes = list(study.notes)
    if study.nominal is not None and study.nominal.modes is not None:
        notes += [f"nominal modes: {note}" for note in study.nominal.modes.notes]
    lines.append("<h2>Notes</h2>")
    if notes:
        lines.append("<ul>" + "".join(f"<li>{_e(n)}</li>" for n in notes) + "</ul>")
    else:
        lines.append("<p>None.</p>")
    return "\n".join(lines)


# -- what a notebook shows (the _repr_html_ of cosim.Study and cosim.Evaluation) ---------------

NOTEBOOK_CSS = """
.cosim-view table { border-collapse: collapse; font-size: 0.9em; margin: 0.5em 0; }
.cosim-view th, .cosim-view td { border: 1px solid #d0d0d0; padding: 0.2em 0.5em;
  text-align: right; }
.cosim-view th { background: #f1f3f5; }
.cosim-view td.name, .cosim-view th.name, .cosim-view td.text { text-align: left; }
.cosim-view td.best { background: #d9f2d9; font-weight: bold; }
.cosim-view .swatch { display: inline-block; width: 0.9em; height: 0.9em; margin-right: 0.35em; }
.cosim-view .nowrap { white-space: nowrap; }
.cosim-view .advice { background: #fff6e0; border-left: 4px solid #e0a000; padding: 0.4em 0.8em; }
.cosim-view .take { background: #e8f4ea; border-left: 4px solid #2a8a3a; padding: 0.4em 0.8em; }
.cosim-view img { max-width: 100%; }
"""


def study_html(study) -> str:
    """A study as a notebook shows it: the ranked table, which design to take, the settle
    advice where nothing settles, and the residual over the uncertainty inline."""
    standing = _standing(study)
    image = data_uri(figures.png_bytes(figures.residual_figure(study)))
    take = [line.replace(" in this folder,", " (written by <code>study.write(DIR)</code>),")
            for line in _take_this(study, standing)]
    return "\n".join([
        f'<div class="cosim-view"><style>{NOTEBOOK_CSS}</style>',
        f"<p><b>cosim study {_e(study.spec.name)}</b>: {len(standing.designed)} designs of "
        f"{study.spec.impulses} impulses in T = {study.spec.final_time:g} s, "
        f"{study.runs} co-simulations in {study.elapsed:.1f} s.</p>",
        *take, *_settle_advice(study, standing), *_summary_table(study, standing),
        f'<img alt="the residual after T over the uncertainty" src="{image}">', "</div>"])


def evaluation_html(evaluation, title: str = "") -> str:
    """An evaluation (cosim.Evaluation) as a notebook shows it: the performance index and the
    residual over the samples as a table of max, mean, quartiles and min, and both drawn over
    the samples inline."""
    series = {"F at the final time": evaluation.performance}
    if evaluation.residual is not None:
        series["residual after the stop time"] = evaluation.residual
    statistics = ("max", "mean", "median", "q1", "q3", "min")
    head = "".join(f"<th>{name}</th>" for name in statistics)
    rows = []
    for name, values in series.items():
        values = np.asarray(values, dtype=float)
        q1, median, q3 = np.percentile(values, [25, 50, 75])
        cells = [np.max(values), np.mean(values), median, q1, q3, np.min(values)]
        rows.append(f'<tr><td class="name">{_e(name)}</td>'
                    + "".join(f"<td>{_number(float(v))}</td>" for v in cells) + "</tr>")
    if evaluation.settling_time is not None:
        worst = float(np.max(evaluation.settling_time))
        rows.append(f'<tr><td class="name">worst settling after the stop time [s]</td>'
                    f'<td colspan="6" class="text">{_e(settling_text(worst))}</td></tr>')
    image = data_uri(figures.png_bytes(figures.samples_figure(evaluation.samples, series)))
    return "\n".join([
        f'<div class="cosim-view"><style>{NOTEBOOK_CSS}</style>',
        f"<p><b>{_e(title or evaluation.label)}</b>: shaper {_e(evaluation.shaper.method)} of "
        f"{len(evaluation.shaper.times)} impulses, read at {evaluation.stop_time:g} s, over "
        f"{len(evaluation.samples)} samples.</p>",
        f'<table><tr><th class="name"></th>{head}</tr>{"".join(rows)}</table>',
        f'<img alt="the evaluation over the samples" src="{image}">', "</div>"])
