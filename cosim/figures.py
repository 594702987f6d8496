"""Figures, as matplotlib Figure objects; saving them is the caller's business."""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")  # cosim draws to files; it never needs a screen
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def trajectory_figure(trajectory: np.ndarray, input_name: str, outputs: list[str], title: str):
    """The reference and each output over time, one panel each, sharing the time axis."""
    names = [input_name, *outputs]
    figure, axes = plt.subplots(len(names), 1, sharex=True, figsize=(8, 1.9 * len(names) + 0.8),
                                squeeze=False)
    time = trajectory["time"]
    for axis, name in zip(axes[:, 0], names):
        if name == input_name:
            axis.step(time, trajectory[name], where="post", color="black")
        else:
            axis.plot(time, trajectory[name])
        axis.set_ylabel(name)
        axis.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].set_title(title)
    figure.tight_layout()
    return figure


def png_bytes(figure) -> bytes:
    """The figure as PNG data; the figure is closed."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    plt.close(figure)
    return buffer.getvalue()
