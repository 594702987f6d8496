"""Lookup tables of minimax shapers over manoeuvres (paper, Sect. 2): one design per final
time and move distance, fanned out over the same workers, written to one TOML file, and the
shaper for a manoeuvre read from it, interpolated where the entries allow.
"""

from cosim.common.lazy import lazy_exports

__all__ = ["LookupTable", "TableEntry", "design_table", "lookup", "read_table", "write_table"]

__getattr__, __dir__ = lazy_exports(__name__, {
    "tables": ("LookupTable", "TableEntry", "design_table", "lookup", "read_table", "write_table"),
})
