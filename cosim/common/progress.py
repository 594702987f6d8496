"""Progress shown while a design or a lookup table runs, in the form the place it runs in can
show: tqdm's bars in a terminal, tqdm's widget in a notebook that has ipywidgets, and one plain
line per phase everywhere else (a log file, CI, a notebook without ipywidgets), so a log never
holds a bar redrawn with carriage returns and a notebook cell never fills with partial lines."""

from __future__ import annotations

import sys
import time

__all__ = ["Phases", "Quiet", "display_kind"]


def _in_notebook_kernel() -> bool:
    """Whether this process is a Jupyter kernel (a notebook, JupyterLab, VS Code's)."""
    shell_module = sys.modules.get("IPython")
    if shell_module is None:
        return False
    try:
        shell = shell_module.get_ipython()
    except Exception:  # an IPython too old or half imported: not a kernel cosim can draw in
        return False
    return shell is not None and "IPKernelApp" in getattr(shell, "config", {})


def _has_widgets() -> bool:
    try:
        import ipywidgets  # noqa: F401
    except ImportError:
        return False
    return True


def display_kind(stream=None) -> str:
    """How progress shows here: ``"widget"`` (a notebook with ipywidgets), ``"bar"`` (a
    terminal) or ``"lines"`` (anything else: one plain line per phase)."""
    if _in_notebook_kernel():
        return "widget" if _has_widgets() else "lines"
    stream = sys.stderr if stream is None else stream
    try:
        return "bar" if stream.isatty() else "lines"
    except (AttributeError, ValueError):  # no stream, or a closed one
        return "lines"


class _Count:
    """A phase counted without drawing anything: what a plain line reports when it ends."""

    def __init__(self, total: int):
        self.total = total
        self.n = 0
        self.note = ""
        self.started = time.monotonic()

    def set_postfix_str(self, note: str, refresh: bool = False) -> None:
        self.note = note

    def update(self, count: int) -> None:
        self.n += count

    def close(self) -> None:
        pass


class Phases:
    """A design's progress as one line per phase, each with its total known when the phase
    begins: linearizing samples, designing, validating, report. ``phase(name, total)`` ends the
    line before and begins the next; ``step(note)`` advances it. Called as a start's progress
    callback (``phases(label)``, ``phases(None, more=n)``), it counts the finished start; the
    designing phase's total already holds every start it may run, so ``more`` adds nothing.

    ``kind`` (default: ``display_kind()``) picks the display; with ``"lines"`` each phase
    prints one line to ``stream`` (default stderr) when it ends: its name, count, time and last
    note."""

    def __init__(self, title: str, kind: str | None = None, stream=None):
        self.title = title
        self.bar = None
        self.kind = kind or display_kind(stream)
        self.stream = stream
        self._name = ""
        self._unit = "step"

    def phase(self, name: str, total: int, unit: str = "step") -> None:
        self.close()
        total = max(int(total), 1)
        self._name, self._unit = name, unit
        if self.kind == "lines":
            self.bar = _Count(total)
            return
        if self.kind == "widget":
            from tqdm.notebook import tqdm
        else:
            from tqdm import tqdm
        self.bar = tqdm(total=total, desc=f"{self.title}: {name}", unit=unit,
                        dynamic_ncols=True, file=self.stream)

    def step(self, note: str | None = None, count: int = 1) -> None:
        if self.bar is None:
            return
        if note:
            self.bar.set_postfix_str(note, refresh=False)
        self.bar.update(min(count, self.bar.total - self.bar.n))  # never past the total

    def finish(self, note: str | None = None) -> None:
        """Fill the phase: the steps it might have needed and did not (exchange rounds that
        found nothing to add)."""
        if self.bar is not None and self.bar.n < self.bar.total:
            self.step(note, self.bar.total - self.bar.n)

    def __call__(self, label, more: int = 0) -> None:
        if label is not None:
            self.step(label)

    def close(self) -> None:
        bar, self.bar = self.bar, None
        if bar is None:
            return
        bar.close()
        if isinstance(bar, _Count):
            self._line(bar)

    def _line(self, count: _Count) -> None:
        unit = self._unit if count.n == 1 else f"{self._unit}s"
        note = f" ({count.note})" if count.note else ""
        line = (f"{self.title}: {self._name}: {count.n}/{count.total} {unit} in "
                f"{time.monotonic() - count.started:.1f} s{note}")
        stream = self.stream if self.stream is not None else sys.stderr
        print(line, file=stream, flush=True)


class Quiet(Phases):
    """Phases that show nothing."""

    def __init__(self):
        super().__init__("", kind="lines")

    def phase(self, name: str, total: int, unit: str = "step") -> None:
        pass
