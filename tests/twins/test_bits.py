"""The twin tests' exact comparison catches what it must: a last-bit difference, a type change,
a NamedTuple for a plain tuple, a NaN against a number; and passes equal nested results."""

from __future__ import annotations

import math
from typing import NamedTuple

import pytest

from tests.twins.bits import assert_identical, leaves


class _P(NamedTuple):
    x: float
    y: tuple


def test_equal_nested_results_pass_and_leaves_walk_depth_first():
    a = _P(1.5, (2.0, (math.nan, True)))
    assert_identical(a, _P(1.5, (2.0, (math.nan, True))))
    assert [type(v) for v in leaves(a)] == [float, float, float, bool]


@pytest.mark.parametrize("b", [
    _P(1.5, (2.0 + 2.0 ** -51, (math.nan, True))),  # the last bit
    _P(1.5, (2.0, (0.0, True))),  # a number for NaN
    _P(1.5, (2.0, (math.nan, 1))),  # an int for a bool
    (1.5, (2.0, (math.nan, True))),  # a plain tuple for the NamedTuple
    _P(1.5, (2.0, (math.nan,))),  # a leaf missing
])
def test_any_difference_fails(b):
    with pytest.raises(AssertionError):
        assert_identical(_P(1.5, (2.0, (math.nan, True))), b)
