"""The HTML report (cosim.report.html) of a real, small study, opened in headless Chromium; and the
filter-zero finder of cosim.report.figures against the closed-form zeros of two-impulse shapers."""

from __future__ import annotations

import base64
import html
import os
import re
import shutil
import struct
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from cosim.common.toml import read_toml
from cosim.control.controller import Controller
from cosim.report.figures import filter_zeros, study_units
from cosim.report.html import (
    FIGURE_FOLDER,
    amplitude_text,
    best_design,
    misjudged,
    render,
    settle_estimate,
    settling_text,
    shown_path,
    times_text,
)
from cosim.report.outputs import write_design
from cosim.spec.reader import load_spec
from cosim.study.run import run_study

ROOT = Path(__file__).resolve().parents[1]
# the module's study and report (fixtures) are made once: its tests on one xdist worker
pytestmark = pytest.mark.xdist_group("report-study")
CHROMIUM = Path("/usr/bin/chromium")
FIGURES = ["performance", "residual", "after", "performance_box", "references", "response",
           "modal_weights", "zeros"]


def small_spec(folder: Path) -> Path:
    """specs/oscillator.toml shrunk to a few seconds: 3 design samples, a validation set twice
    as fine, one start of three iterations, three methods, no given baselines."""
    text = (ROOT / "specs" / "oscillator.toml").read_text(encoding="utf-8")
    replacements = [
        (r'fmu = ".*"', f'fmu = "{(ROOT / "fmus" / "ThreeMassOscillator.fmu").as_posix()}"'),
        (r"samples = \d+", "samples = 3"),
        (r"validation_factor = \d+", "validation_factor = 2"),
        (r"starts = \d+", "starts = 1"),
        (r"max_iterations = \d+", "max_iterations = 3"),
        (r"workers = \d+", "workers = 1"),
        (r"methods = \[.*\]", 'methods = ["energy", "modal", "direct"]'),
        (r"baselines = \[.*\]\n", ""),
        (r"final_time = 12.0", "final_time = 12.0\ncycle_time = 0.25"),
    ]
    for pattern, replacement in replacements:
        text, count = re.subn(pattern, replacement, text)
        assert count == 1, pattern
    path = folder / "small.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    return run_study(load_spec(small_spec(tmp_path_factory.mktemp("spec"))), workers=1)


@pytest.fixture(scope="module")
def report(study, tmp_path_factory):
    """The design folder's page (with the shaper files and results.json beside it)."""
    return write_design(study, tmp_path_factory.mktemp("out") / "report")


class _Page(HTMLParser):
    """The image sources and the text of each table (by id) of a page."""

    def __init__(self):
        super().__init__()
        self.images: list[str] = []
        self.tables: dict[str, str] = {}
        self._table: str | None = None

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "img":
            self.images.append(attrs["src"])
        if tag == "table" and attrs.get("id"):
            self._table = attrs["id"]
            self.tables[self._table] = ""

    def handle_endtag(self, tag):
        if tag == "table":
            self._table = None

    def handle_data(self, data):
        if self._table:
            self.tables[self._table] += data + " "


def parse(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    return page


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", path
    return struct.unpack(">II", data[16:24])


def test_every_figure_is_a_png_of_sensible_size(report):
    for name in FIGURES:
        path = report.parent / FIGURE_FOLDER / f"{name}.png"
        width, height = png_size(path)
        assert 500 <= width <= 2500 and 300 <= height <= 2500, (name, width, height)
        assert path.stat().st_size > 10_000, name  # a drawn figure, not an empty canvas


def test_the_page_carries_every_figure_inline(report):
    """Each image is a data: URI holding exactly the PNG written beside the page."""
    page = parse(report)
    prefix = "data:image/png;base64,"
    assert len(page.images) == len(FIGURES)
    assert all(source.startswith(prefix) for source in page.images)
    inline = sorted(base64.b64decode(source[len(prefix):]) for source in page.images)
    assert inline == sorted((report.parent / FIGURE_FOLDER / f"{name}.png").read_bytes()
                            for name in FIGURES)
    text = re.sub(r'src="data:[^"]*"', 'src=""', report.read_text(encoding="utf-8"))
    for figure in ("Figs. 4 and 11", "Figs. 5 and 12", "Figs. 6 and 13", "Figs. 7 and 14",
                   "Figs. 8 and 15", "Fig. 9"):
        assert figure in text
    assert "<script" not in text and "http" not in text  # readable offline, no JavaScript


def test_the_shaper_table_lists_every_shaper(study, report):
    table = parse(report).tables["shaper-table"]
    words = table.replace(",", " ").split()
    for label, evaluation in study.shapers().items():
        assert label in words
        for amplitude, time in zip(evaluation.shaper.amplitudes, evaluation.shaper.times):
            assert f"{amplitude_text(amplitude)}, {time:.3f}" in table, (label, amplitude)
    assert {"energy", "modal", "direct", "step", "zv", "zvd", "ei"} <= set(study.shapers())


def test_the_summary_ranks_by_the_residual_with_f_beside_it(study, report):
    """The summary table: every shaper's worst residual after T and worst F at T on the
    validation set (the worst searched for between its samples, cosim.study.worst), rows in
    ascending worst residual (the late-ending classic shapers last, unranked), the designs'
    residuals against the energy shaper's and the step's in words."""
    table = parse(report).tables["summary-table"]
    validation = study.evaluations["validation"]
    worst = {label: e.worst_value("performance") for label, e in validation.items()}
    residual = {label: e.worst_value("residual") for label, e in validation.items()}
    for label, e in validation.items():  # never below the samples' own worst
        assert worst[label] >= float(np.max(e.performance))
        assert residual[label] >= float(np.max(e.residual))
    for label in validation:
        assert f"{worst[label]:.4g}" in table and f"{residual[label]:.4g}" in table
    assert times_text(residual["energy"], residual["modal"]) in table
    assert times_text(residual["step"], residual["modal"]) in table
    ending = [label for label, e in validation.items()
              if e.shaper.final_time <= study.spec.final_time]
    ranked = sorted(ending, key=residual.get)
    positions = [table.index(f" {label} {validation[label].role} ") for label in ranked]
    assert positions == sorted(positions)
    design = parse(report).tables["design-table"]
    for method, result in study.designs.items():
        assert method in design and result.message in design


def test_ratios_read_the_right_way_round():
    assert times_text(1.0, 0.4, "the energy shaper's") == "2.5 times lower than the energy shaper's"
    assert times_text(0.615, 1.0, "it") == "1.63 times higher than it"
    assert times_text(1.0, 1.001, "it") == "the same as it"
    assert times_text(2.0, 1.0) == "2 times lower"
    assert times_text(1.0, 0.0, "it") == ""


def test_a_shaper_best_at_t_but_worst_after_it_is_named():
    """Six shapers: 'direct' is first by F at T and last by the residual after T; 'modal' is
    good at both; 'step' bad at both."""
    at_T = {"direct": 0.01, "modal": 0.02, "energy": 0.05, "zv": 0.06, "ei": 0.07, "step": 0.5}
    residual = {"direct": 0.37, "modal": 0.12, "energy": 0.25, "zv": 0.2, "ei": 0.15,
                "step": 0.3}
    assert misjudged(at_T, residual) == ["direct"]
    assert misjudged(residual, residual) == []


def test_the_report_gives_each_design_at_the_cycle_time(study, report):
    """The spec's [manoeuvre] cycle_time: every design rounded to whole cycles (a shift of at
    most half a cycle, the sum of amplitudes kept) and its worst F there."""
    assert set(study.at_cycle) == set(study.designs)
    table = parse(report).tables["cycle-table"]
    for method, (rounded, evaluation) in study.at_cycle.items():
        assert rounded.largest_shift <= 0.125 + 1e-12
        assert all(abs(t / 0.25 - round(t / 0.25)) < 1e-9 for t in rounded.shaper.times)
        assert rounded.shaper.gain == pytest.approx(study.designs[method].shaper.gain, abs=1e-15)
        assert f"{float(np.max(evaluation.performance)):.4g}" in table
        assert f"{float(np.max(evaluation.residual)):.4g}" in table
        assert f"{rounded.largest_shift:.3g}" in table
    assert "At the controller's cycle time (0.25 s)" in report.read_text(encoding="utf-8")


def _chromium_or_skip() -> Path:
    if CHROMIUM.exists():
        return CHROMIUM
    if os.environ.get("CI"):
        pytest.fail(f"{CHROMIUM} is missing (apt-get install -y chromium)")
    pytest.skip(f"{CHROMIUM} is missing")


def test_every_image_loads_in_headless_chromium(report, tmp_path):
    chromium = _chromium_or_skip()
    # a copy of the page alone in a folder of its own (as if mailed: no figures folder) that
    # puts the count of images decoded with a nonzero size into its title once loaded
    alone = tmp_path / "alone"
    alone.mkdir()
    probe = alone / "probe.html"
    script = ("<script>window.addEventListener('load', function () {"
              "var all = document.images, ok = 0;"
              "for (var i = 0; i < all.length; i++) { if (all[i].complete && "
              "all[i].naturalWidth > 0) { ok++; } }"
              "document.title = 'loaded ' + ok + ' of ' + all.length; });</script>")
    probe.write_text(report.read_text(encoding="utf-8").replace("</body>", script + "</body>"),
                     encoding="utf-8")
    command = [str(chromium), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
               "--no-first-run", "--disable-background-networking",
               "--disable-component-update", "--disable-sync",
               f"--user-data-dir={tmp_path / 'profile'}", "--allow-file-access-from-files",
               "--virtual-time-budget=10000", "--dump-dom", probe.as_uri()]
    result = subprocess.run(command, capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 0, result.stderr[-2000:]
    title = re.search(r"<title>(.*?)</title>", result.stdout)
    assert title, result.stdout[:2000]
    assert title.group(1) == f"loaded {len(FIGURES)} of {len(FIGURES)}"
    shutil.rmtree(tmp_path / "profile", ignore_errors=True)


def _chromium_command(chromium: Path, profile: Path, page: Path, width: int) -> list[str]:
    return [str(chromium), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
            "--no-first-run", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", "--hide-scrollbars", f"--window-size={width},900",
            f"--user-data-dir={profile}", "--allow-file-access-from-files",
            "--virtual-time-budget=10000", "--dump-dom", page.as_uri()]


# After load, the page's layout as Chromium laid it out, written into the title as JSON: the
# document's scroll width, each table's right edge and each scroll wrapper's overflow, and the
# swatch labels drawn on more than one line.
LAYOUT_PROBE = """<script>window.addEventListener('load', function () {
var d = document.documentElement, tables = [], wrappers = [], split = [];
document.querySelectorAll('table').forEach(function (t) {
  tables.push([t.id, Math.ceil(t.getBoundingClientRect().right)]); });
document.querySelectorAll('.wide').forEach(function (w) {
  wrappers.push(w.scrollWidth - w.clientWidth); });
document.querySelectorAll('.swatch').forEach(function (s) {
  var label = s.parentNode, a = s.getBoundingClientRect(), r = document.createRange();
  r.selectNodeContents(label);
  var rects = r.getClientRects(), last = rects[rects.length - 1];
  if (Math.abs(last.top - a.top) > a.height) { split.push(label.textContent); } });
document.title = JSON.stringify({scroll: d.scrollWidth, client: d.clientWidth,
  tables: tables, wrappers: wrappers, split: split}); });</script>"""


def test_the_report_fits_1280_px_in_headless_chromium(report, tmp_path):
    """At a 1280 px wide window: no horizontal scroll of the page, no table past the window's
    edge or scrolled inside its wrapper, no colour swatch on a line of its own."""
    chromium = _chromium_or_skip()
    import json

    probe = tmp_path / "probe.html"
    probe.write_text(report.read_text(encoding="utf-8").replace("</body>", LAYOUT_PROBE + "</body>"),
                     encoding="utf-8")
    result = subprocess.run(_chromium_command(chromium, tmp_path / "profile", probe, 1280),
                            capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 0, result.stderr[-2000:]
    title = re.search(r"<title>(.*?)</title>", result.stdout, re.S)
    assert title, result.stdout[:2000]
    layout = json.loads(html.unescape(title.group(1)))
    assert layout["client"] == 1280
    assert layout["scroll"] <= 1280, layout
    assert {name for name, _ in layout["tables"]} >= {"summary-table", "shaper-table",
                                                      "cost-table", "design-table"}
    assert all(right <= 1280 for _, right in layout["tables"]), layout["tables"]
    assert all(overflow <= 0 for overflow in layout["wrappers"]), layout["wrappers"]
    assert len(layout["split"]) == 0, layout["split"]
    shutil.rmtree(tmp_path / "profile", ignore_errors=True)


def crowded(study, copies: int = 2):
    """The study with each shaper twice more under long labels, as a spec with the paper's
    given shapers and every classic baseline has them: fourteen or more columns of shapers."""
    import dataclasses

    def more(evaluations):
        out = dict(evaluations)
        for k in range(copies):
            for label, e in evaluations.items():
                name = f"paper-{label}-observability-{k}"
                out[name] = dataclasses.replace(e, label=name, role="given")
        return out

    evaluations = {name: more(set_) for name, set_ in study.evaluations.items()}
    return dataclasses.replace(study, evaluations=evaluations)


def test_a_report_of_many_shapers_fits_1280_px(study, tmp_path):
    chromium = _chromium_or_skip()
    import json

    page = tmp_path / "crowded.html"
    big = crowded(study)
    assert len(big.shapers()) == 3 * len(study.shapers())
    page.write_text(render(big, []).replace("</body>", LAYOUT_PROBE + "</body>"),
                    encoding="utf-8")
    result = subprocess.run(_chromium_command(chromium, tmp_path / "profile", page, 1280),
                            capture_output=True, text=True, timeout=120, check=False)
    layout = json.loads(html.unescape(re.search(r"<title>(.*?)</title>", result.stdout,
                                                re.S).group(1)))
    assert layout["scroll"] <= 1280, layout
    assert all(right <= 1280 for _, right in layout["tables"]), layout["tables"]
    assert all(overflow <= 0 for overflow in layout["wrappers"]), layout["wrappers"]
    assert layout["split"] == []
    shutil.rmtree(tmp_path / "profile", ignore_errors=True)


def _text(report: Path) -> str:
    return re.sub(r'src="data:[^"]*"', 'src=""', report.read_text(encoding="utf-8"))


def test_units_from_the_fmu_label_the_tables(study, report):
    """The oscillator FMU declares y in m and k in N/m (F is dimensionless, "1"): the ranking
    table's residual columns say [m], the intro gives k's range in N/m, the modes are in Hz
    beside rad/s."""
    units = study_units(study)
    assert units["y"] == "m" and units["k"] == "N/m" and units["r"] == "m" and units["F"] == "1"
    page = parse(report)
    table = page.tables["summary-table"]
    assert "worst residual [m]" in table and "mean residual [m]" in table
    assert "worst F at T " in table and "[1]" not in table  # a dimensionless unit says nothing
    text = _text(report)
    assert "k in [0.6, 1.4] N/m" in text and "from 0 to 1 m" in text
    hz, rad = re.search(r"([\d.]+) Hz \(([\d.]+) rad/s\)", page.tables["run-table"]).groups()
    assert float(rad) == pytest.approx(2 * np.pi * float(hz), rel=2e-3)


def test_the_settle_verdict_is_said_once_with_an_estimate(study, report):
    """No shaper of the shrunk oscillator settles by the end of its window: the page says so
    once, by how much the best misses the band, and estimates the length a shaper would need."""
    text = _text(report)
    assert text.count('id="settle-advice"') == 1
    advice = re.search(r'<p class="advice" id="settle-advice">(.*?)</p>', text, re.S).group(1)
    assert "No shaper of 6 impulses in T = 12 s settles." in advice
    residual = {label: float(np.max(e.residual)) for label, e in
                study.evaluations["validation"].items()}
    best = min((label for label in residual if label not in ("zvd", "ei")), key=residual.get)
    assert f"{residual[best]:.4g} m ({best})" in advice
    assert f"{residual[best] / 0.02:.3g} times the band" in advice
    length = float(re.search(r"final_time</code> to about ([\d.]+) s", advice).group(1))
    assert 12.0 < length < 60.0  # longer than T, and a few periods of the 0.46 rad/s mode
    table = parse(report).tables["summary-table"]
    assert table.count("not settled") == len(residual)


def test_shapers_inside_the_band_at_t_read_so_and_no_advice_is_given(study):
    """The crane's case: classic shapers inside the band from T on at every sample (settling
    time 0), a design settling 12.3 s after T. The table says "in band at T", never 0, and the
    page gives no settle advice, since a shaper settles."""
    import dataclasses

    validation = dict(study.evaluations["validation"])
    for label, seconds in (("zv", 0.0), ("modal", 12.3)):
        e = validation[label]
        validation[label] = dataclasses.replace(e, settling_time=np.full_like(e.residual, seconds))
    settled = dataclasses.replace(study, evaluations={**study.evaluations,
                                                      "validation": validation})
    text = render(settled, [])
    table = text.split('id="summary-table"')[1].split("</table>")[0]
    rows = {label: re.search(rf"^<tr>[^\n]*</span>{label}</span>[^\n]*$", table, re.M).group(0)
            for label in ("zv", "modal")}
    assert "<td>in band at T</td>" in rows["zv"] and "<td>0</td>" not in rows["zv"]
    assert "<td>12.3</td>" in rows["modal"]
    assert 'id="settle-advice"' not in text


def test_settling_reads_in_band_at_t_not_zero():
    assert settling_text(0.0) == "in band at T"
    assert settling_text(float("inf")) == "not settled"
    assert settling_text(3.14159) == "3.14"


@pytest.mark.parametrize("low, high", [(1.0, 1.0), (0.8, 1.2), (0.36, 0.66)])
def test_the_zv_series_estimate_is_the_shortest_that_settles(low, high):
    """The estimate's ZV series: n copies of a ZV of delay 2 pi / (low + high) leave
    |cos(omega tau / 2)|^n of an undamped mode's vibration at omega, checked against the impulse
    sums |sum_i A_i exp(i omega t_i)| of the convolved shaper itself over the range."""
    step, band = 1.0, 0.02
    estimate = settle_estimate(0.5, band, step, (low, high), 0.0)
    assert estimate["wait"] == float("inf")  # an undamped mode does not decay
    copies, delay = int(estimate["copies"]), estimate["delay"]

    def worst(n):
        amplitudes, times = np.array([1.0]), np.array([0.0])
        for _ in range(n):  # convolve with the ZV [1/2, 1/2] at [0, delay]
            amplitudes = np.concatenate([amplitudes, amplitudes]) / 2
            times = np.concatenate([times, times + delay])
        omega = np.linspace(low, high, 401)
        return float(np.max(np.abs(np.exp(1j * np.outer(omega, times)) @ amplitudes))) * step

    assert worst(copies) <= band * (1 + 1e-9)
    if copies > 1:
        assert worst(copies - 1) > band
    assert estimate["length"] == pytest.approx(copies * delay)


def test_the_wait_estimate_is_the_mode_s_decay():
    estimate = settle_estimate(0.1, 0.02, None, (1.0, 1.0), 0.1)
    assert estimate["wait"] == pytest.approx(np.log(5.0) / 0.1, rel=1e-12)
    assert np.isnan(estimate["copies"])  # no step to size the series from
    assert settle_estimate(0.01, 0.02, 1.0, (1.0, 1.0), 0.1)["wait"] == 0.0


def test_the_report_says_which_file_to_take_and_how_to_export_it(study, report):
    residual = {m: float(np.max(study.evaluations["validation"][m].residual))
                for m in study.designs}
    method = min(residual, key=residual.get)
    assert best_design(study) == method
    text = _text(report)
    take = re.search(r'<p class="take" id="take-this">(.*?)</p>', text, re.S).group(1)
    assert f"<code>shaper-{method}.toml</code> in this folder" in take
    assert (f"cosim export shaper-{method}.toml --format c --cycle-time 0.25 "
            f"-o shaper-{method}.h") in take
    assert f"cosim export shaper-{method}.toml --format st --cycle-time 0.25" in take
    assert (report.parent / f"shaper-{method}.toml").is_file()


def test_no_absolute_path_in_the_report_nor_the_shaper_files(study, report):
    """The FMU and spec are named relative to the output folder, or by their file names where
    the two share nothing but the root; the shaper files' [design] table likewise."""
    spec = study.spec
    text = _text(report)
    for absolute in (str(ROOT), str(spec.path.resolve().parent), str(report.parent)):
        assert absolute not in text
    for method in study.designs:
        _, document = read_toml(report.parent / f"shaper-{method}.toml", "shaper")
        design = document["design"]
        for key, path in (("spec", spec.path), ("fmu", spec.fmu)):
            assert not Path(design[key]).is_absolute()
            assert design[key] == shown_path(path, report.parent)
            if design[key] != path.name:
                assert (report.parent / design[key]).resolve() == path.resolve()
    # the spec shares the test session's temporary folder with the output; the FMU, in the
    # repository, shares only the root with it unless the repository is in that folder too
    assert shown_path(spec.path, report.parent).startswith("../")
    shares = Path(os.path.commonpath([spec.fmu.resolve(), report.parent.resolve()]))
    if shares == Path(shares.anchor):
        assert shown_path(spec.fmu, report.parent) == "ThreeMassOscillator.fmu"
    else:
        assert shown_path(spec.fmu, report.parent).startswith("../")


def test_a_performance_expression_is_named_f_and_no_energy_is_invented(study):
    """A bare plant's spec: the performance an expression, no energy output, a PD closed by
    cosim. The table headers say F, the page defines F once, the controller paragraph names no
    energy."""
    import dataclasses

    expression = "0.5*sqrt(v3**2 + (x3 - r)**2)"
    controller = Controller("pd", "force", "drive_pos", "drive_vel", 5.0, 0.1)
    spec = dataclasses.replace(study.spec, performance=expression, energy=None,
                               controller=controller)
    bare = dataclasses.replace(study, spec=spec, actuator={}, coupling=None, units={})
    page = _Page()
    page.feed(render(bare, []))
    assert expression not in page.tables["summary-table"]
    assert "worst F at T" in page.tables["summary-table"]
    text = render(bare, [])
    assert text.count(f"F = <code>{expression}</code>") == 1
    assert "energy" not in re.search(r"<h2>Controller</h2>\s*<p>(.*?)</p>", text, re.S).group(1)
    with_energy = dataclasses.replace(bare, spec=dataclasses.replace(spec, energy="E"))
    assert "closed loop's energy is the plant's E" in render(with_energy, [])


@pytest.mark.parametrize("fmu, coupling, order", [
    ("ThreeMassOscillatorPlant.fmu", "interpolated", 3),  # input and output derivatives, state
    ("ThreeMassOscillator.fmu", "extrapolated", 2),  # the compiled-in loop offers neither
])
def test_a_co_simulation_loop_names_its_coupling(study, fmu, coupling, order):
    """The controller paragraph, results.json and the coupling figures name the coupling the
    loop took (cosim.control.loop.COUPLINGS) and its order. The compiled-in FMU stands in for a
    plant without input interpolation: its input r takes the controller's force here."""
    import dataclasses

    from cosim.report.outputs import results_document
    from cosim.robust.demand import CouplingAccuracy

    measured = ("drive_pos", "drive_vel") if coupling == "interpolated" else ("x1", "v1")
    actuator = "force" if coupling == "interpolated" else "r"
    controller = Controller("pd", actuator, *measured, 5.0, 0.1)
    spec = dataclasses.replace(study.spec, fmu=ROOT / "fmus" / fmu, controller=controller)
    accuracy = CouplingAccuracy(0.05, 4.8e-5, 5.4e-6, "the Model Exchange loop", True)
    coupled = dataclasses.replace(study, spec=spec, actuator={}, coupling=accuracy)
    text = render(coupled, [])
    paragraph = re.search(r"<p>Coupling: (.*?)</p>", text, re.S).group(1)
    assert f"{coupling}: " in paragraph and f"the {coupling} coupling is order {order}" in paragraph
    entry = results_document(coupled)["controller"]
    assert entry["coupling_scheme"] == coupling and entry["coupling_scheme_order"] == order


def test_notebook_views_carry_a_table_and_a_figure(study):
    """The _repr_html_ of a study (cosim.Study and its result), an evaluation and a shaper."""
    import cosim
    from cosim.api import Evaluation

    prefix = 'src="data:image/png;base64,'
    view = cosim.Study(study, progress=False)._repr_html_()
    assert prefix in view and 'id="summary-table"' in view and "study.write(DIR)" in view
    compact = study._repr_html_()
    assert all(label in compact for label in study.evaluations["validation"])
    shaper = study.designs["modal"].shaper
    shown = shaper._repr_html_()
    assert prefix in shown and all(f"{t:.6g}" in shown for t in shaper.times)
    e = study.evaluations["validation"]["modal"]
    samples = [dict(zip(study.sets["validation"].samples.names, row))
               for row in study.sets["validation"].samples.values]
    evaluation = Evaluation(e.shaper, "modal", samples, e.performance, e.stop_time,
                            residual=e.residual, settling_time=e.settling_time)
    shown = evaluation._repr_html_()
    assert prefix in shown and f"{float(np.max(e.residual)):.4g}" in shown


def zv(omega: float, zeta: float) -> tuple[list[float], list[float], float]:
    """The ZV shaper: amplitudes 1/(1+K), K/(1+K) at 0 and half the damped period Td."""
    omega_d = omega * np.sqrt(1 - zeta**2)
    K = np.exp(-zeta * np.pi / np.sqrt(1 - zeta**2))
    return [1 / (1 + K), K / (1 + K)], [0.0, np.pi / omega_d], omega_d


@pytest.mark.parametrize("omega, zeta", [(1.0, 0.0), (2.0, 0.1), (0.45, 0.02), (5.0, 0.5)])
def test_zv_zeros_are_the_damped_poles_and_their_aliases(omega, zeta):
    amplitudes, times, omega_d = zv(omega, zeta)
    # exp(-s Td/2) = -1/K: s = -zeta omega + i omega_d (2k + 1), every 2 pi / (Td/2) = 2 omega_d
    height = 7.5 * omega_d
    zeros = filter_zeros(amplitudes, times, (-2 * omega, omega), (-height, height))
    k = np.arange(-4, 4)
    expected = -zeta * omega + 1j * omega_d * (2 * k + 1)
    assert zeros.size == expected.size
    np.testing.assert_allclose(zeros, expected, rtol=0, atol=1e-8)  # both by imaginary part


@pytest.mark.parametrize("t1", [0.5, 2.0, 12.0])
def test_equal_two_impulse_zeros_lie_on_the_imaginary_axis(t1):
    # 1/2 + 1/2 exp(-s t1) = 0: s = i pi (2k + 1) / t1
    top = 10.0 * np.pi / t1
    zeros = filter_zeros([0.5, 0.5], [0.0, t1], (-1.0, 1.0), (0.0, top))
    expected = 1j * np.pi * (2 * np.arange(5) + 1) / t1
    assert zeros.size == expected.size
    np.testing.assert_allclose(zeros, expected, rtol=0, atol=1e-8)


def test_zeros_of_a_delayed_filter_and_of_a_single_impulse():
    # delaying every impulse multiplies G by exp(-s d): the same zeros
    amplitudes, times, _ = zv(1.5, 0.05)
    box = ((-1.0, 1.0), (0.0, 8.0))
    np.testing.assert_allclose(filter_zeros(amplitudes, np.add(times, 3.0), *box),
                               filter_zeros(amplitudes, times, *box), rtol=0, atol=1e-8)
    assert filter_zeros([1.0], [0.0], *box).size == 0


def test_no_zero_is_missed_up_the_strip():
    # the count against the argument principle round the rectangle, and each zero a zero
    rng = np.random.default_rng(4)
    for _ in range(5):
        n = int(rng.integers(3, 8))
        amplitudes = rng.dirichlet(np.ones(n))
        times = np.concatenate([[0.0], np.sort(rng.uniform(0.5, 9.5, n - 2)), [10.0]])
        # every zero lies where neither end term outweighs all the others: for Re s > 0,
        # A_0 <= (1 - A_0) exp(-Re s t_1); for Re s < 0, A_n <= (1 - A_n) exp(Re s (T - t_n-1))
        right = max(0.0, np.log((1 - amplitudes[0]) / amplitudes[0]) / times[1])
        left = min(0.0, -np.log((1 - amplitudes[-1]) / amplitudes[-1]) / (times[-1] - times[-2]))
        height = 30.0
        zeros = filter_zeros(amplitudes, times, (left - 0.5, right + 0.5), (0.0, height))
        terms = np.exp(-np.multiply.outer(zeros, times)) * amplitudes
        assert np.all(np.abs(terms.sum(axis=1)) <= 1e-13 * np.abs(terms).sum(axis=1))
        m = 50_000  # points per side; G turns by at most T = 10 rad per unit up the sides
        x, y = np.linspace(left - 0.5, right + 0.5, m), np.linspace(0.0, height, m)
        contour = np.concatenate([x, x[-1] + 1j * y, x[::-1] + 1j * height, x[0] + 1j * y[::-1]])
        phase = np.unwrap(np.angle(np.exp(-np.multiply.outer(contour, times)) @ amplitudes))
        assert zeros.size == round((phase[-1] - phase[0]) / (2 * np.pi))


def test_the_figures_star_the_worst_found_between_the_samples(study):
    """Where the search between the validation samples (cosim.study.worst) found a worse point
    than the samples hold, the residual and F figures mark it with a star in the shaper's
    colour at (k, the worst found); none is drawn where the samples' own worst stands."""
    import matplotlib

    matplotlib.use("Agg")
    from cosim.report import figures

    for quantity, make in (("residual", figures.residual_figure),
                           ("performance", figures.performance_figure)):
        figure = make(study)
        stars = {(float(line.get_xdata()[0]), float(line.get_ydata()[0]))
                 for line in figure.axes[0].get_lines() if line.get_marker() == "*"}
        expected = set()
        for e in study.evaluations["validation"].values():
            worst = e.worst[quantity]
            if worst.value > np.max(getattr(e, quantity)):
                expected.add((worst.parameters["k"], worst.value))
        assert stars == expected
        assert ("stars: worst between the samples" in figure.axes[0].get_title()) == bool(stars)
    assert any(e.worst["performance"].value > np.max(e.performance)
               for e in study.evaluations["validation"].values())  # the test marks something
