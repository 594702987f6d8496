"""``python -m cosim.cli``: the same as the ``cosim`` command."""

import sys

from cosim.cli.group import main

sys.exit(main())
