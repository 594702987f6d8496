"""Progress shown while a design runs: tqdm's bars, in a notebook as its widget (tqdm.auto)
and in a terminal as text."""

from __future__ import annotations

__all__ = ["StartsBar"]


class StartsBar:
    """A progress bar over optimizer starts, made when the first starts go out (so a spec that
    fails its checks shows none) and grown when more go out. Call it as the progress callback
    of cosim.study / cosim.lookup: ``bar(label)`` when a start is done, ``bar(None, more=n)``
    when n more start."""

    def __init__(self, description: str):
        self.description = description
        self.bar = None

    def __call__(self, label, more: int = 0) -> None:
        if more:
            if self.bar is None:
                from tqdm.auto import tqdm

                self.bar = tqdm(total=0, desc=self.description, unit="start", dynamic_ncols=True)
            self.bar.total += more
            self.bar.refresh()
        if label is not None and self.bar is not None:
            self.bar.set_postfix_str(label)
            self.bar.update()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
