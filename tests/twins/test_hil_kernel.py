"""The compiled frame writers (glmav.mav.hil_kernel) against the one-call encoders of
glmav.mav.hil_fast, byte for byte, over random and edge-case inputs (saturating int16 fields,
float32 overflow and integer fields out of range take the reference's route and its error), and
CPython's math.hypot, which the geodetic projection calls, bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from glmav.mav import hil, hil_fast, hil_kernel

HOME = (math.radians(48.58), math.radians(7.75), 150.0)
RNG = np.random.default_rng(26)


def _vec(scale: float, n: int = 3) -> tuple[float, ...]:
    return tuple(float(v) for v in RNG.normal(0.0, scale, n))


@pytest.mark.parametrize("i", range(300))
def test_state_frame_is_hil_fast(i):
    scale = 10.0 ** RNG.uniform(-3, 3.7)  # up to 5 km and 5000 m/s: the int16 fields saturate
    home = HOME if i % 2 else (float(RNG.uniform(-1.5, 1.5)), float(RNG.uniform(-3, 3)),
                               float(RNG.uniform(-100, 3000)))
    args = (float(RNG.uniform(0, 1e5)), _vec(scale), _vec(scale), _vec(1.0, 4), _vec(scale),
            _vec(scale), home)
    seq, sysid = int(RNG.integers(0, 256)), int(RNG.integers(1, 256))
    assert hil_kernel.encode_hil_state_si(*args, seq, sysid, 1) == \
        hil_fast.encode_hil_state_si(*args, seq, sysid, 1)


@pytest.mark.parametrize("i", range(300))
def test_sensor_frame_is_hil_fast(i):
    args = (float(RNG.uniform(0, 1e5)), _vec(20.0), _vec(5.0), _vec(0.5),
            float(RNG.uniform(500, 1100)), float(RNG.normal(0, 1)), float(RNG.normal(100, 300)),
            float(RNG.normal(15, 10)),
            hil.FIELDS_ACCEL | hil.FIELDS_GYRO | hil.FIELDS_MAG | hil.FIELDS_BARO)
    seq = int(RNG.integers(0, 256))
    assert hil_kernel.encode_hil_sensor_si(*args, seq, 7, 1) == \
        hil_fast.encode_hil_sensor_si(*args, seq, 7, 1)


def test_zero_payload_and_sequence_wrap():
    z = (0.0, 0.0, 0.0)
    for seq in (0, 255, 256, 300):
        assert hil_kernel.encode_hil_sensor_si(0.0, z, z, z, 0.0, 0.0, 0.0, 0.0, 0, seq) == \
            hil_fast.encode_hil_sensor_si(0.0, z, z, z, 0.0, 0.0, 0.0, 0.0, 0, seq)
        args = (0.0, z, z, (0.0, 0.0, 0.0, 0.0), z, z, (0.0, 0.0, 0.0))
        assert hil_kernel.encode_hil_state_si(*args, seq) == hil_fast.encode_hil_state_si(
            *args, seq)


@pytest.mark.parametrize("bad", [1e39, -1e39, math.inf, math.nan])
def test_values_the_wire_cannot_take_give_the_reference_error_or_bytes(bad):
    z = (0.0, 0.0, 0.0)
    sensor = (0.5, (bad, 0.0, 0.0), z, z, 1000.0, 0.0, 0.0, 15.0, 7)
    state = (0.5, (0.0, 0.0, 0.0), (bad, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), z, z, HOME)
    for fast, ref, args in ((hil_kernel.encode_hil_sensor_si, hil_fast.encode_hil_sensor_si,
                             sensor),
                            (hil_kernel.encode_hil_state_si, hil_fast.encode_hil_state_si, state)):
        try:
            want = ref(*args)
        except (OverflowError, ValueError, struct_error) as exc:
            with pytest.raises(type(exc)):
                fast(*args)
        else:
            assert fast(*args) == want


struct_error = __import__("struct").error


_mag = st.sampled_from([1e-300, 1e-12, 1e-9, 1e-7, 1e-5, 1e-3, 1.0, 1e3, 1e150, 1e300])


@settings(max_examples=2000, deadline=None)
@given(a=st.floats(-1.0, 1.0), b=st.floats(-1.0, 1.0), sa=_mag, sb=_mag)
def test_hypot_is_cpythons(a, b, sa, sb):
    x, y = a * sa, b * sb
    got = hil_kernel._hypot(x, y)
    if got >= 0.0 or math.isnan(got):
        assert got == math.hypot(x, y) or (math.isnan(got) and math.isnan(math.hypot(x, y)))
    else:  # -1: the subnormal route, taken by the caller's fallback
        assert max(abs(x), abs(y)) < 2.0 ** -1022


def test_hypot_over_many_draws():
    rng = np.random.default_rng(7)
    for scale in (1e-9, 1e-6, 1e-3, 1.0, 1e6):
        xs, ys = rng.normal(0, scale, 20000).tolist(), rng.normal(0, scale, 20000).tolist()
        assert [hil_kernel._hypot(x, y) for x, y in zip(xs, ys, strict=True)] == \
            [math.hypot(x, y) for x, y in zip(xs, ys, strict=True)]
    for special in ((math.inf, math.nan), (math.nan, 1.0), (0.0, -0.0), (-3.0, 4.0)):
        got, want = hil_kernel._hypot(*special), math.hypot(*special)
        assert got == want or (math.isnan(got) and math.isnan(want))
