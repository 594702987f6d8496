"""Session fixtures shared by test modules."""

import pytest
from foreign import ForeignFMUs


@pytest.fixture(scope="session")
def foreign_fmus(tmp_path_factory):
    """The foreign test FMUs (tests/foreign.py), each built on first use into one session tmp
    folder: ``foreign_fmus["CartChain"]`` is a path."""
    return ForeignFMUs(tmp_path_factory.mktemp("foreign-fmus"))
