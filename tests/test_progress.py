"""Progress where it is shown (cosim.common.progress): one plain line per phase off a terminal,
tqdm's bar on one; and in a Jupyter kernel (nbclient + ipykernel) without ipywidgets, a quiet
line per phase with no TqdmWarning, and the docs' notebook cells run as they stand, their
shaper and evaluation shown as HTML with the figure inline."""

from __future__ import annotations

import io
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.common.progress import Phases, display_kind

ROOT = Path(__file__).resolve().parents[1]


def run_phases(phases: Phases) -> None:
    phases.phase("linearizing samples", 3)
    for k in range(3):
        phases.step(f"sample {k}")
    phases.phase("designing", 5, unit="start")
    phases.step("start 1", count=2)
    phases.finish("no more exchange rounds needed")
    phases.phase("report", 1, unit="file")
    phases.step("report.html")
    phases.close()


def test_off_a_terminal_each_phase_is_one_plain_line():
    stream = io.StringIO()
    phases = Phases("osc", stream=stream)
    assert phases.kind == "lines"
    run_phases(phases)
    text = stream.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert len(lines) == 3
    assert re.fullmatch(r"osc: linearizing samples: 3/3 steps in \d+\.\d s \(sample 2\)", lines[0])
    assert re.fullmatch(r"osc: designing: 5/5 starts in \d+\.\d s "
                        r"\(no more exchange rounds needed\)", lines[1])
    assert re.fullmatch(r"osc: report: 1/1 file in \d+\.\d s \(report.html\)", lines[2])


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_terminal_gets_the_bar_and_a_closed_stream_lines():
    assert display_kind(_Terminal()) == "bar"
    assert display_kind(io.StringIO()) == "lines"
    closed = io.StringIO()
    closed.close()
    assert display_kind(closed) == "lines"
    stream = _Terminal()
    run_phases(Phases("osc", stream=stream))
    assert "\r" in stream.getvalue() and "100%" in stream.getvalue()  # tqdm redraws its bar


def test_stderr_to_a_log_file_gets_one_line_per_phase(tmp_path):
    """A process whose stderr is a file, as under CI or ``2> log``: the default display."""
    log = tmp_path / "log.txt"
    code = ("from cosim.common.progress import Phases\n"
            "import sys; sys.path.insert(0, sys.argv[1])\n"
            "from test_progress import run_phases\n"
            "run_phases(Phases('osc'))\n")
    with log.open("w") as stderr:
        subprocess.run([sys.executable, "-c", code, str(Path(__file__).parent)], stderr=stderr,
                       check=True, timeout=60, env={**os.environ, "PYTHONPATH": str(ROOT)})
    text = log.read_text()
    assert "\r" not in text and "%|" not in text
    assert [line.split(":")[1].strip() for line in text.splitlines()] == [
        "linearizing samples", "designing", "report"]


def notebook_cells(page: Path = ROOT / "docs" / "python.md") -> list[str]:
    """The python blocks of the page's "In a notebook" section, one cell each."""
    text = page.read_text(encoding="utf-8")
    section = text.split("## In a notebook", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```python\n(.*?)```", section, re.S)


def run_notebook(cells: list[str], timeout: int = 240):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    notebook = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(c) for c in cells])
    client = nbclient.NotebookClient(notebook, timeout=timeout, kernel_name="python3",
                                     resources={"metadata": {"path": str(ROOT)}})
    client.execute()
    return notebook


# Makes the kernel as one without ipywidgets installed, whatever this machine has.
NO_WIDGETS = "import sys\nsys.modules['ipywidgets'] = None"


def _stderr(cell) -> list[str]:
    return [o["text"] for o in cell.outputs if o.get("name") == "stderr"]


def test_in_a_kernel_without_ipywidgets_progress_is_quiet_and_the_docs_cells_show():
    """A design's four phases of progress in a real kernel: one stderr line each, no
    TqdmWarning; and the docs' first notebook cell (a shaper), shown as HTML with its figure.
    The slow tier runs every cell."""
    cells = notebook_cells()
    assert len(cells) == 3 and "cosim.design(spec)" in cells[2]
    progress = ("from cosim.common.progress import Phases, display_kind\n"
                "print(display_kind())\n"
                "phases = Phases('osc')\n"
                "for name in ('linearizing samples', 'designing', 'validating', 'report'):\n"
                "    phases.phase(name, 60)\n"
                "    for k in range(60):\n"
                "        phases.step(f'step {k}')\n"
                "phases.close()\n")
    notebook = run_notebook([NO_WIDGETS, progress, cells[0]])
    shown = notebook.cells[1]
    assert [o["text"] for o in shown.outputs if o.get("name") == "stdout"] == ["lines\n"]
    lines = "".join(_stderr(shown)).splitlines()
    assert [line.split(":")[1].strip() for line in lines] == [
        "linearizing samples", "designing", "validating", "report"]
    assert len(shown.outputs) <= 5  # the stdout line and at most one output per phase
    for cell in notebook.cells:
        assert not any("TqdmWarning" in text or "IProgress" in text for text in _stderr(cell))
        assert not [o for o in cell.outputs if o["output_type"] == "error"]
    [result] = [o for o in notebook.cells[2].outputs if o["output_type"] == "execute_result"]
    assert 'src="data:image/png;base64,' in result["data"]["text/html"]
    assert "Shaper paper-modal" in result["data"]["text/html"]


@pytest.mark.slow
def test_the_docs_notebook_designs_in_a_kernel(tmp_path):
    """Every cell of the docs' notebook example, the design on the oscillator shrunk to a few
    seconds (the test_report spec): the study shows its ranked table and figure."""
    sys.path.insert(0, str(Path(__file__).parent))
    from test_report import small_spec

    spec = small_spec(tmp_path)
    cells = [cell.replace('"specs/oscillator.toml"', repr(str(spec))) for cell in notebook_cells()]
    notebook = run_notebook([NO_WIDGETS, *cells], timeout=900)
    for cell in notebook.cells[1:]:
        assert not [o for o in cell.outputs if o["output_type"] == "error"]
        [result] = [o for o in cell.outputs if o["output_type"] == "execute_result"]
        assert 'src="data:image/png;base64,' in result["data"]["text/html"]
    assert "residual after the stop time" in notebook.cells[2].outputs[-1]["data"]["text/html"]
    study = notebook.cells[-1]
    [result] = [o for o in study.outputs if o["output_type"] == "execute_result"]
    view = result["data"]["text/html"]
    assert 'id="summary-table"' in view and 'src="data:image/png;base64,' in view
    assert "Which file to take" in view
    assert len(_stderr(study)) <= 8 and not any("TqdmWarning" in t for t in _stderr(study))
