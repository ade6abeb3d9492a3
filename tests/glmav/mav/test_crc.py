"""CRC-16/MCRF4XX: the crc_hqx bit-reversal path against pymavlink's x25crc and a table loop."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.generator.mavcrc import x25crc, x25crc_slow

from glmav.mav import crc


def test_fast_path_is_in_use():
    # fastcrc (a pymavlink dependency) is installed and agrees; the binascii identity of the
    # module doc holds on this interpreter too (the fallback without fastcrc)
    assert crc.FASTCRC and crc.FAST_PATH
    assert crc.crc16 is crc._fastcrc


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300), st.integers(0, 0xFFFF))
def test_the_three_implementations_agree(data, init):
    ref = crc.crc16_table(data, init)
    assert crc._fastcrc(data, init) == ref
    assert crc._crc16_hqx(data, init) == ref
    assert crc._fastcrc(bytearray(data), init) == ref  # the parser's buffer may be a bytearray


@pytest.mark.parametrize(
    "data, expected",
    [(b"123456789", 0x6F91),  # the catalogued check value of CRC-16/MCRF4XX
     (b"", 0xFFFF)],
)
def test_check_values(data, expected):
    assert crc.crc16(data) == expected
    assert crc.crc16_table(data) == expected


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300))
def test_matches_pymavlink_x25crc(data):
    ref = x25crc_slow(data).crc
    assert crc.crc16(data) == ref
    assert crc.crc16_table(data) == ref
    assert x25crc(data).crc == ref


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=100), st.binary(max_size=100), st.integers(0, 0xFFFF))
def test_chaining_and_arbitrary_init(a, b, init):
    ref = x25crc_slow()
    ref.crc = init
    ref.accumulate(a + b)
    assert crc.crc16(a + b, init) == ref.crc
    assert crc.crc16(b, crc.crc16(a, init)) == ref.crc


@settings(max_examples=200, deadline=None)
@given(st.binary(min_size=1, max_size=280), st.integers(0, 255))
def test_mavlink_crc_includes_crc_extra(data, extra):
    assert crc.mavlink_crc(data, extra) == x25crc_slow(data + bytes((extra,))).crc
    assert crc.crc_accumulate_byte(crc.crc16(data), extra) == crc.mavlink_crc(data, extra)
