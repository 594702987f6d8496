"""Time-delay filters (Kumar & Singh 2010, Eq. 16): the ``Shaper`` and its TOML file, the
classic shapers (ZV, ZVD, ZVDD, EI, two-hump EI, SI) as short functions in one registry, and the
export of a shaper to a machine controller (a C header, an IEC 61131-3 function block, tables).
"""

from cosim.common.lazy import lazy_exports

__all__ = ["MAX_HISTORY", "SHAPERS", "Shaper", "c_header", "convolve", "multi_mode", "read_shaper",
           "residual_vibration", "round_to_cycles", "structured_text", "write_shaper"]

__getattr__, __dir__ = lazy_exports(__name__, {
    "filter": ("Shaper", "read_shaper", "write_shaper"),
    "classic": ("SHAPERS", "convolve", "multi_mode", "residual_vibration"),
    "export": ("MAX_HISTORY", "c_header", "round_to_cycles", "structured_text"),
})
