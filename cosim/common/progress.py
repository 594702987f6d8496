"""Progress shown while a design or a lookup table runs: tqdm's bars, in a notebook as its
widget (tqdm.auto) and in a terminal as text."""

from __future__ import annotations

__all__ = ["Phases", "Quiet"]


class Phases:
    """A design's progress as one line per phase, each with its total known when the phase
    begins: linearizing samples, designing, validating, report. ``phase(name, total)`` ends the
    line before and begins the next; ``step(note)`` advances it. Called as a start's progress
    callback (``phases(label)``, ``phases(None, more=n)``), it counts the finished start; the
    designing phase's total already holds every start it may run, so ``more`` adds nothing."""

    def __init__(self, title: str):
        self.title = title
        self.bar = None

    def phase(self, name: str, total: int, unit: str = "step") -> None:
        from tqdm.auto import tqdm

        self.close()
        self.bar = tqdm(total=max(int(total), 1), desc=f"{self.title}: {name}", unit=unit,
                        dynamic_ncols=True)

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
        if self.bar is not None:
            self.bar.close()
        self.bar = None


class Quiet(Phases):
    """Phases that show nothing."""

    def __init__(self):
        super().__init__("")

    def phase(self, name: str, total: int, unit: str = "step") -> None:
        pass
