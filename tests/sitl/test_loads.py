"""Load sources: the LoadSource contract for every implementation, and Eq. 47 at chosen times."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from sitl.loads import ConstantLoads, LoadSource, NoLoads, SineLoads, sine_loads_eq47

# Eq. 47 as printed: F = 1 + 0.2 sin(0.5 t) N, M = 1.5 + 0.3 sin(0.5 t) mN m, every axis.
EQ47 = dict(force_bias_N=(1.0, 1.0, 1.0), force_amplitude_N=(0.2, 0.2, 0.2),
            moment_bias_Nm=(1.5e-3,) * 3, moment_amplitude_Nm=(0.3e-3,) * 3, omega_rad_s=0.5)


def _implementations():
    return [
        NoLoads(),
        ConstantLoads((0.5, -1.0, 2.0), (1e-3, 0.0, -2e-3)),
        SineLoads(**EQ47),
        SineLoads((0.1, 0.2, 0.3), (1.0, -1.0, 0.5), (0.0, 1e-3, 0.0), (2e-3, 0.0, 1e-3), 3.0,
                  phase_rad=0.7),
    ]


@pytest.mark.parametrize("source", _implementations(), ids=lambda s: type(s).__name__)
@pytest.mark.parametrize("t", [0.0, 1e-3, 2.5, 39.999, 1e4])
def test_every_source_meets_the_contract(source, t):
    assert isinstance(source, LoadSource)
    out = source.force_moment(t)
    assert isinstance(out, tuple) and len(out) == 2
    for vec in out:
        assert isinstance(vec, tuple) and len(vec) == 3
        assert all(type(c) is float and math.isfinite(c) for c in vec)
    # pure function of t: same time, same answer, regardless of other calls in between
    source.force_moment(t + 1.234)
    assert source.force_moment(t) == out
    assert isinstance(source.steady, bool)
    if source.steady:  # the simulator evaluates it once: any time gives the same loads
        assert source.force_moment(t + 1.234) == out


# t such that 0.5 t = pi/2, pi, 3 pi/2, 0: sin = 1, 0, -1, 0
@pytest.mark.parametrize("t,sin_value", [(math.pi, 1.0), (2 * math.pi, 0.0),
                                         (3 * math.pi, -1.0), (0.0, 0.0)])
def test_eq47_values_at_chosen_times(t, sin_value):
    f, m = SineLoads(**EQ47).force_moment(t)
    assert_allclose(f, [1.0 + 0.2 * sin_value] * 3, rtol=0, atol=1e-12)
    assert_allclose(m, [1.5e-3 + 0.3e-3 * sin_value] * 3, rtol=0, atol=1e-15)


def test_eq47_extremes_over_a_period():
    src = SineLoads(**EQ47)
    ts = np.linspace(0.0, 4 * math.pi, 2001)  # one period of sin(0.5 t)
    f = np.array([src.force_moment(t)[0] for t in ts])
    m = np.array([src.force_moment(t)[1] for t in ts])
    assert_allclose(f.max(axis=0), 1.2, rtol=1e-9)
    assert_allclose(f.min(axis=0), 0.8, rtol=1e-9)
    assert_allclose(m.max(axis=0), 1.8e-3, rtol=1e-9)
    assert_allclose(m.min(axis=0), 1.2e-3, rtol=1e-9)
    assert_allclose(f.mean(axis=0), 1.0, atol=1e-3)  # mean over a whole period is the bias


@pytest.mark.parametrize("t", [0.3, 1.7, 12.0])
def test_phase_and_per_axis_values(t):
    src = SineLoads((0.1, 0.2, 0.3), (1.0, -1.0, 0.5), (0.0, 1e-3, 0.0), (2e-3, 0.0, 1e-3), 3.0,
                    phase_rad=0.7)
    s = math.sin(3.0 * t + 0.7)
    f, m = src.force_moment(t)
    assert_allclose(f, [0.1 + s, 0.2 - s, 0.3 + 0.5 * s], atol=1e-14)
    assert_allclose(m, [2e-3 * s, 1e-3, 1e-3 * s], atol=1e-17)
    assert sine_loads_eq47(t, src.force_bias_N, src.force_amplitude_N, src.moment_bias_Nm,
                           src.moment_amplitude_Nm, 3.0, 0.7) == (f, m)


@pytest.mark.parametrize("bad", [(1.0, 2.0), (1.0, float("nan"), 0.0)])
def test_bad_vectors_are_rejected(bad):
    with pytest.raises(ValueError, match="force_ned_N"):
        ConstantLoads(bad, (0.0, 0.0, 0.0))
