"""What the twin tests share: exact comparison of nested results, and the drawn floats.

``assert_identical`` holds a compiled form to its reference: the same nested tuple structure,
the same NamedTuple types, the same leaf types, and for floats the same 64 bits (NaN: both NaN).
"""

from __future__ import annotations

import math
import struct

from hypothesis import strategies as st


def leaves(x):
    """The leaves of a nested tuple, depth first."""
    if isinstance(x, tuple):
        for y in x:
            yield from leaves(y)
    else:
        yield x


def assert_identical(a, b) -> None:
    """Same nested tuple structure, NamedTuple types, leaf types and float bits."""
    assert type(a) is type(b), (type(a), type(b))
    if isinstance(a, tuple):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            assert_identical(x, y)
        return
    if isinstance(a, float):
        if math.isnan(a):
            assert math.isnan(b)
        else:
            assert struct.pack("<d", a) == struct.pack("<d", b), (a, b)
    else:
        assert a == b


def finite(lo: float, hi: float):
    """Finite floats in [lo, hi]."""
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def vec3(lo: float, hi: float):
    """3-tuples of finite floats in [lo, hi]."""
    return st.tuples(finite(lo, hi), finite(lo, hi), finite(lo, hi))
