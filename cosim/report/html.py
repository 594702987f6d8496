"""The study as an HTML page with its figures beside it: what was designed and
how much better it does, the paper's kinds of figure (Kumar & Singh 2010, Figs. 4-9, 11-15),
the shaper parameters (Tables 1, 3) and how the design went. Plain HTML with inline CSS; the
page needs no network and no JavaScript. A thin shell over cosim.study.run and cosim.report.figures.
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.common.files import write_atomically
from cosim.report import figures

FIGURE_FOLDER = "figures"

CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 2em auto;
       max-width: 1150px; padding: 0 1em; color: #1d1d1d; line-height: 1.45; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; }
h2 { font-size: 1.25em; margin-top: 2em; border-bottom: 1px solid #ccc; padding-bottom: 0.2em; }
.sub { color: #555; margin-top: 0; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.88em; }
th, td { border: 1px solid #d0d0d0; padding: 0.25em 0.55em; text-align: right; }
th { background: #f1f3f5; white-space: nowrap; }
td { white-space: nowrap; }
td.name, th.name { text-align: left; }
td.name { white-space: normal; }
td.best { background: #d9f2d9; font-weight: bold; }
.wide { overflow-x: auto; }
figure { margin: 1.5em 0; }
figure img { max-width: 100%; border: 1px solid #e3e3e3; }
figcaption { font-size: 0.9em; color: #333; margin-top: 0.3em; }
.swatch { display: inline-block; width: 0.9em; height: 0.9em; border-radius: 2px;
          margin-right: 0.35em; vertical-align: -0.1em; }
ul.summary li { margin: 0.25em 0; }
.ok { color: #1b7a1b; } .no { color: #b03a00; }
"""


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
    write_atomically(page, render(study, shown))
    if progress is not None:
        progress.step("report.html")
    return page


def data_uri(png: bytes) -> str:
    """A PNG as a data: URI, for an image the page carries itself."""
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def _figure_list(study) -> list[tuple[str, Callable, str]]:
    spec = study.spec
    F, T = spec.performance, spec.final_time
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
           "validation set."))),
        ("residual", figures.residual_figure,
         (f"The residual vibration after T, the peak of |{spec.output} - y_f| over each "
          "sample's settle window with the input held, over "
          f"{over} for every shaper, drawn as the paper draws {F} (Figs. 4 and 11). " +
          (f"One map per shaper over the {n_val} validation samples; crosses mark the {n_des} "
           "design samples." if two else
           f"Lines: the {n_val} validation samples; markers: the {n_des} design samples; "
           "horizontal lines: each shaper's mean over the validation set."))),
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


def render(study, shown: list[tuple[str, str]]) -> str:
    """The page's HTML, given the figures' sources (data: URIs or paths) and captions."""
    spec = study.spec
    title = f"cosim report: {spec.name}"
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{_e(title)}</title>",
        f"<style>{CSS}</style></head><body>",
        f"<h1>{_e(title)}</h1>",
        (f'<p class="sub">FMU <code>{_e(spec.fmu.name)}</code> ({_e(spec.fmu)}); spec '
         f"<code>{_e(spec.path)}</code>. Minimax time-delay filters after Kumar &amp; Singh "
         "(2010).</p>"),
        _summary(study),
        "<h2>Figures</h2>",
    ]
    for number, (source, caption) in enumerate(shown, start=1):
        parts.append(f'<figure><img src="{_e(source)}" alt="{_e(caption[:120])}">'
                     f"<figcaption><b>Figure {number}.</b> {_e(caption)}</figcaption></figure>")
    parts += [_shaper_table(study), _cycle_table(study), _cost_table(study),
              _controller_section(study), _design_details(study),
              _run_details(study), "</body></html>"]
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


def _settling_text(value: float) -> str:
    return "not settled" if not math.isfinite(value) else f"{value:.3g}"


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
    residual = {label: float(np.max(e.residual)) for label, e in validation.items()}
    worst = {label: float(np.max(e.performance)) for label, e in validation.items()}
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


def _summary(study) -> str:
    """What was designed and how it does: a paragraph, the findings, the ranked table."""
    standing = _standing(study)
    return "\n".join([*_summary_intro(study, standing), *_summary_findings(study, standing),
                      *_summary_table(study, standing)])


def _summary_intro(study, standing: _Standing) -> list[str]:
    """The heading and the paragraph saying what was designed, for what, and how it is judged."""
    spec = study.spec
    designed = standing.designed
    parameters = "; ".join(f"{p.name} in [{p.low:g}, {p.high:g}] (nominal {p.nominal:g})"
                           for p in spec.uncertain)
    return [
        "<h2>What was designed and why it is better</h2>",
        (f"<p>{len(designed)} minimax time-delay filter{'s' if len(designed) != 1 else ''} "
         f"({_e(', '.join(designed))}) of {spec.impulses} impulses for a move of "
         f"{_e(study.input_name)} from {spec.initial:g} to {spec.final:g} in T = "
         f"{spec.final_time:g} s, "
         "each minimising its method's worst cost over the design samples (Eq. 18), robust "
         f"over {_e(parameters)}. Every shaper is judged by what the machine does after the "
         f"move: the residual, the peak of |{_e(spec.output)} - y_f| over a settle window after "
         "T with the input held (by default three periods of the slowest mode at each sample), "
         f"on a validation set of {len(study.sets['validation'].samples)} samples "
         f"({spec.validation_factor} times finer than the {len(study.sets['design'].samples)} "
         f"design samples); the performance index {_e(spec.performance)} read at the single "
         "instant T is shown beside it.</p>"),
    ]


def _summary_findings(study, standing: _Standing) -> list[str]:
    """The list of findings: each designed shaper's residual against the energy shaper's and
    the step's, the best, those F at T misjudges, the late ones and those that start late."""
    F = study.spec.performance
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
            f"<li><b>{_e(label)}</b>: worst-case residual {_number(residual[label])}, mean "
            f"{_number(s.residual_mean[label])}" +
            (f"; worst case {_e(', '.join(comparisons))}" if comparisons else "") +
            f"; worst-case {_e(F)} at T {_number(worst[label])}.</li>")
    lines.append(f"<li>Lowest worst-case residual among shapers that end by T: "
                 f"<b>{_e(s.best)}</b> ({_number(residual[s.best])}).</li>")
    for label in misjudged({k: worst[k] for k in fair}, {k: residual[k] for k in fair}):
        lines.append(
            f"<li><b>{_e(label)}</b> has one of the lowest worst-case {_e(F)} at T (rank "
            f"{s.by_F[label]} of {len(fair)}) but one of the highest residuals after T (rank "
            f"{s.by_residual[label]} of {len(fair)}, {_number(residual[label])}): {_e(F)} at "
            "the single instant T misses the vibration that follows; judge it by the "
            "residual.</li>")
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


def _summary_table(study, standing: _Standing) -> list[str]:
    """The shapers ranked by worst residual on the validation set, the late ones last."""
    spec = study.spec
    F = spec.performance
    s = standing
    validation = study.evaluations["validation"]
    design = study.evaluations["design"]
    styles = figures.shaper_styles(study)
    band = f"{100 * spec.settle_band:g}% of the move"
    lines = [
        "<p>Ranked by the worst-case residual after T on the validation set; the settling "
        f"time is the longest over the samples until |{_e(spec.output)} - y_f| stays within "
        f"{_e(band)}.</p>"
        '<div class="wide"><table id="summary-table"><tr>'
        '<th>rank</th><th class="name">shaper</th><th>role</th><th>impulses</th>'
        "<th>last impulse [s]</th>"
        "<th>worst residual<br>validation</th><th>mean residual<br>validation</th>"
        "<th>worst settling<br>time [s]</th>"
        f"<th>worst {_e(F)} at T<br>validation</th><th>rank<br>by {_e(F)}</th>"
        f"<th>worst {_e(F)}<br>design samples</th>"
        '<th class="name">worst residual vs energy</th>'
        '<th class="name">worst residual vs step</th></tr>']
    order = sorted(s.fair, key=s.residual.get) + [label for label in validation
                                                  if label in s.late]
    best_F = min(s.fair, key=s.worst.get)
    for label in order:
        evaluation = validation[label]
        colour = figures.css_colour(styles[label]["color"])
        dagger = " &dagger;" if label in s.late else ""
        ratios = []
        for name in ("energy", "step"):
            text = ""
            if evaluation.role == "designed" and name in s.residual and label != name:
                text = times_text(s.residual[name], s.residual[label])
            ratios.append(f'<td class="name">{_e(text) or "&ndash;"}</td>')
        lines.append(
            f"<tr><td>{s.by_residual.get(label, '&ndash;')}</td>"
            f'<td class="name"><span class="swatch" style="background:{colour}"></span>'
            f"{_e(label)}{dagger}</td><td>{_e(evaluation.role)}</td>"
            f"<td>{len(evaluation.shaper.times)}</td>"
            f"<td>{evaluation.shaper.final_time:.3f}</td>"
            f"<td{_best(label == s.best)}>{_number(s.residual[label])}</td>"
            f"<td>{_number(s.residual_mean[label])}</td>"
            f"<td>{_settling_text(s.settling[label])}</td>"
            f"<td{_best(label == best_F)}>{_number(s.worst[label])}</td>"
            f"<td>{s.by_F.get(label, '&ndash;')}</td>"
            f"<td>{_number(float(np.max(design[label].performance)))}</td>"
            + "".join(ratios) + "</tr>")
    lines.append("</table></div>")
    return lines


def _shaper_table(study) -> str:
    """Amplitude and time of each impulse, one column per shaper (Tables 1, 3)."""
    shapers = study.shapers()
    rows = max(len(e.shaper.times) for e in shapers.values())
    head = "".join(f"<th>{_e(label)}</th>" for label in shapers)
    lines = ["<h2>Shaper parameters</h2>",
             ("<p>A_i, t_i [s] of each impulse (paper: Tables 1 and 3); the last row is the "
              "sum of the amplitudes, G(0).</p>"),
             '<div class="wide"><table id="shaper-table">',
             f'<tr><th class="name">A_i, t_i</th>{head}</tr>']
    for i in range(rows):
        cells = []
        for evaluation in shapers.values():
            shaper = evaluation.shaper
            if i < len(shaper.times):
                cells.append(f"<td>{amplitude_text(shaper.amplitudes[i])}, "
                             f"{shaper.times[i]:.3f}</td>")
            else:
                cells.append("<td></td>")
        lines.append(f'<tr><td class="name">A_{i}, t_{i}</td>{"".join(cells)}</tr>')
    sums = "".join(f"<td>{amplitude_text(e.shaper.gain)}</td>" for e in shapers.values())
    lines.append(f'<tr><td class="name">sum A_i</td>{sums}</tr></table></div>')
    return "\n".join(lines)


def _cycle_table(study) -> str:
    """Each design as the machine runs it: rounded to the spec's controller cycle time."""
    if not study.at_cycle:
        return ""
    spec = study.spec
    F = spec.performance
    validation = study.evaluations["validation"]
    lines = [f"<h2>At the controller's cycle time ({spec.cycle_time:g} s)</h2>",
             ("<p>Each designed shaper with its impulse times rounded to whole cycles of "
              f"{spec.cycle_time:g} s, as <code>cosim export --cycle-time {spec.cycle_time:g}"
              "</code> writes it (impulses on one cycle merged, the sum of the amplitudes "
              "kept), evaluated again on the validation samples: the performance index at T "
              "and the residual, the peak of |y - y_f| over the settle window after T.</p>"),
             '<div class="wide"><table id="cycle-table"><tr><th class="name">shaper</th>'
             "<th>largest shift [s]</th><th>impulses</th>"
             f"<th>worst {_e(F)}<br>as designed</th><th>worst {_e(F)}<br>rounded</th>"
             f"<th>mean {_e(F)}<br>rounded</th><th>worst residual<br>as designed</th>"
             "<th>worst residual<br>rounded</th></tr>"]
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
    head = "".join(f"<th>{_e(m)}<br>design</th><th>{_e(m)}<br>validation</th>" for m in methods)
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
             f"<code>{_e(c.actuator)}</code>: {_e(law)}. The shaper drives its reference r; the "
             "closed loop's energy is the plant's plus 0.5 kp (position - r)<sup>2</sup>.</p>"]
    k = study.coupling
    if k is None:
        lines.append("<p>Coupling: exact. The plant's Model Exchange equations and the "
                     "controller are one ODE, integrated with error control and restarted at "
                     "every switching time.</p>")
    else:
        restarts = ("the design's neighbouring candidates restart from saved FMU states"
                    if k.restores else "the FMU cannot get and set its state, so every design "
                    "candidate's finite-difference neighbours are co-simulated from t = 0 (slower)")
        lines.append(
            f"<p>Coupling: at communication points every {_number(k.step)} s, the force held "
            f"over each step. The coupling error at T (largest state difference against "
            f"{_e(k.against)}, first shaper, nominal parameters) is {_number(k.error, 3)} at "
            f"this step and {_number(k.half_step_error, 3)} at half of it (order "
            f"{_number(k.order, 2)}; a held force is order one); {_e(restarts)}.</p>")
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


def _run_details(study) -> str:
    spec = study.spec
    fixed = ", ".join(f"{k} = {v:g}" for k, v in spec.parameters.items()) or "none"
    rows = [
        ("FMU", str(spec.fmu)),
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
