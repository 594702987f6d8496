"""What a study leaves behind: its figures (the paper's kinds), the HTML report that carries
them inline, and the design folder's files (shaper files, ``results.json``, the report).
"""

from cosim.common.lazy import lazy_exports

__all__ = ["RESULTS_FILE", "png_bytes", "render", "results_document", "trajectory_figure",
           "write_design", "write_report"]

__getattr__, __dir__ = lazy_exports(__name__, {
    "figures": ("png_bytes", "trajectory_figure"),
    "html": ("render", "write_report"),
    "outputs": ("RESULTS_FILE", "results_document", "write_design"),
})
