"""Small pieces every layer uses: expressions over a plant's variables (the spec's
``performance`` and ``output``), the user's files read within size caps and written whole or not
at all, TOML documents read with their line numbers, progress bars, and the lazily loaded faces
of the subpackages, and array values of parameters.
"""

from cosim.common.lazy import lazy_exports

__all__ = ["ArrayValue", "Expression", "ExpressionError", "FolderLock", "LOCK_FILE", "Phases",
           "Quiet", "REFERENCE", "TEXT_LIMIT", "array_value", "check_writable_folder",
           "parse_expression", "parse_number", "parse_value", "read_json", "read_text",
           "read_toml", "shown", "temporary_folder", "write_atomically", "write_failure"]

__getattr__, __dir__ = lazy_exports(__name__, {
    "arrays": ("ArrayValue", "array_value", "parse_number", "parse_value"),
    "expression": ("Expression", "ExpressionError", "REFERENCE", "parse_expression"),
    "files": ("FolderLock", "LOCK_FILE", "TEXT_LIMIT", "check_writable_folder", "read_json",
              "read_text", "shown", "temporary_folder", "write_atomically", "write_failure"),
    "progress": ("Phases", "Quiet"),
    "toml": ("read_toml",),
})
