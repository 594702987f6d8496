"""The ``cosim`` command line: a thin shell over the library, one module per group of commands.

``group`` holds the click group (exit 0 on success, 2 on bad input of any kind, 1 on a failure
after a valid start), ``info`` and ``simulate``; ``design`` (design, evaluate), ``table`` (table,
lookup), ``linear`` (linearize, modes), ``shaper``, ``export`` and ``examples`` hold the others;
``common`` what they share.
"""

from cosim.cli.group import main

__all__ = ["main"]
