"""Fixtures of the twin tests."""

from __future__ import annotations

import numba
import pytest


@pytest.fixture
def restore_threads():
    """The numba thread count of the test's thread put back after it (a test may set it)."""
    n = numba.get_num_threads()
    yield
    numba.set_num_threads(n)
