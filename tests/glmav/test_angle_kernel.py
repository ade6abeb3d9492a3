"""glmav.angle_kernel's remainders against their references, the same bits: fmod_two_pi against
C's fmod (np.fmod, math.fmod), mod_two_pi against numpy's remainder (np.mod) and numba's."""

from __future__ import annotations

import math

import numpy as np
import pytest

from glmav import jit
from glmav.angle_kernel import TWO_PI, fmod_two_pi, mod_two_pi


def _bits(x: float) -> int:
    return int(np.float64(x).view(np.int64))


def _cases() -> np.ndarray:
    rng = np.random.default_rng(20261224)
    edge = [TWO_PI, -TWO_PI, np.nextafter(TWO_PI, 0.0), np.nextafter(-TWO_PI, 0.0),
            np.nextafter(TWO_PI, 10.0), np.nextafter(-TWO_PI, -10.0), 0.0, -0.0, math.pi,
            -math.pi, 5e-324, -5e-324, 2.0 * TWO_PI, -3.0 * TWO_PI, 1e300, -1e300]
    return np.concatenate([edge, rng.uniform(-TWO_PI, TWO_PI, 4000),
                           rng.uniform(-40.0, 40.0, 4000), rng.normal(0.0, 1e6, 500)])


def test_equals_c_fmod_bit_for_bit():
    xs = _cases()
    for x in xs.tolist():
        want = math.fmod(x, TWO_PI)
        assert _bits(fmod_two_pi(x)) == _bits(want), x
        assert _bits(np.fmod(x, TWO_PI)) == _bits(want), x


def test_inside_a_turn_the_angle_itself_and_its_zero_sign():
    assert _bits(fmod_two_pi(-0.0)) == _bits(-0.0)
    assert fmod_two_pi(np.nextafter(TWO_PI, 0.0)) == np.nextafter(TWO_PI, 0.0)
    assert fmod_two_pi(TWO_PI) == 0.0  # the bound itself goes to fmod: a whole turn


@pytest.mark.parametrize("x", [math.nan, math.inf, -math.inf])
def test_nan_and_infinities_are_nan_as_np_fmod(x):
    with np.errstate(invalid="ignore"):
        assert math.isnan(fmod_two_pi(x)) and math.isnan(np.fmod(x, TWO_PI))


@jit.njit
def _numba_mod(x):
    return np.mod(x, TWO_PI)


def test_mod_equals_numpy_and_numba_remainder_bit_for_bit():
    xs = np.concatenate([_cases(), [math.nan, math.inf, -math.inf]])
    with np.errstate(invalid="ignore"):
        want = np.mod(xs, TWO_PI)
    for x, w in zip(xs.tolist(), want.tolist(), strict=True):
        assert _bits(mod_two_pi(x)) == _bits(w), x
        assert _bits(_numba_mod(x)) == _bits(w), x


def test_mod_is_floored_and_its_zero_is_positive():
    # below zero the divisor is added (a floored remainder); zeros of either sign give +0
    assert mod_two_pi(-1.0) == -1.0 + TWO_PI
    assert mod_two_pi(np.nextafter(-TWO_PI, 0.0)) == np.nextafter(-TWO_PI, 0.0) + TWO_PI
    assert mod_two_pi(-5e-324) == TWO_PI  # rounds to the divisor, as np.mod does
    assert _bits(mod_two_pi(-0.0)) == _bits(0.0) and _bits(mod_two_pi(-TWO_PI)) == _bits(0.0)
    assert mod_two_pi(3.0) == 3.0
