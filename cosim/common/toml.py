"""A TOML file read whole: its text and the document it holds, or a BadInput naming the file."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

from cosim.common.files import read_text, shown
from cosim.errors import BadInput


def read_toml(path: str | os.PathLike, what: str) -> tuple[str, dict]:
    """The text of the ``what`` file ``path`` (e.g. "spec", "shaper", "table") and the TOML
    document it holds. The text is read as cosim.common.files.read_text reads it (within its size
    cap; a folder, device, FIFO or non-UTF-8 file refused); text that is not TOML is a BadInput
    naming the file and tomllib's reason with its line and column (or that it nests too
    deeply to read). The text is returned too, so
    that a caller can name the lines of its keys."""
    path = Path(path)
    text = read_text(path, what)
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise BadInput(f"{shown(path)}: not valid TOML: {error}") from None
    except RecursionError:  # tomllib reads nested arrays and tables by recursion
        raise BadInput(f"{shown(path)}: its arrays or tables are nested too deeply to read as a "
                       f"{what} file") from None
    return text, document
