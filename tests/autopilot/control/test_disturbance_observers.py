"""LESO and FTDO disturbance estimates on the channel model, against analytic answers.

Channel model: x'' = d(t) (position channel; the LESO measures x, the FTDO measures v = x'), and
w' = d(t) (rate channel), with no known input; the plant is evaluated in closed form, so the
only errors are the observers'. Disturbances: a constant d = 2.44 m/s^2 (1 N on 0.41 kg, Eq. 47's
mean force) and sines of amplitude 0.49 m/s^2 (Eq. 47's 0.2 N) at 0.5 and 2 rad/s.

Analytic answers: the LESO's transfer from d to its estimate is w_o^3 / (s + w_o)^3 (position)
and w_o^2 / (s + w_o)^2 (rate): step response d (1 - e^{-w t}(1 + w t + (w t)^2 / 2)), and for a
sine the gain and phase of that transfer. The FTDO (Levant) converges in finite time to d itself
and then stays within its discretisation accuracy ~ L dt^2.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from autopilot.control.ftdo import FtdoEstimator
from autopilot.control.leso import LesoEstimator, leso_gains_position, leso_gains_rate
from glmav.signals import Measurement

DT = 1e-3
WO, WA = 7.0711, 40.0  # the leso preset's bandwidths
LP, LW = 5.0, 50.0  # the ftdo preset's bounds


def _fly(d0: float, amp: float, w: float, t_end: float = 10.0):
    """(t, d, LESO position estimate, LESO rate estimate, FTDO v estimate, FTDO w estimate)."""
    le, fe = LesoEstimator(WO, WA, DT), FtdoEstimator(LP, LW, DT)
    zero = (0.0, 0.0, 0.0)
    m0 = Measurement(0.0, zero, zero, zero, zero)
    sl, sf = le.initial(m0), fe.initial(m0)
    n = int(round(t_end / DT))
    out = np.empty((n + 1, 6))
    for k in range(n + 1):
        t = k * DT
        lp, lw = le.estimates(sl)
        fp, fw = fe.estimates(sf)
        out[k] = (t, d0 + amp * math.sin(w * t), lp[0], lw[0], fp[0], fw[0])
        x = d0 * t * t / 2 + (amp / w) * (t - math.sin(w * t) / w)
        v = d0 * t + (amp / w) * (1.0 - math.cos(w * t))
        m = Measurement(t, (x, x, x), (v, v, v), zero, (v, v, v))
        sl = le.step(sl, m, zero, zero)
        sf = fe.step(sf, m, zero, zero)
    return out


def test_leso_gains_put_every_pole_at_minus_omega():
    for gains, n in ((leso_gains_position(WO), 3), (leso_gains_rate(WA), 2)):
        roots = np.roots((1.0, *gains))
        assert_allclose(roots, -np.full(n, WO if n == 3 else WA), rtol=1e-4)


def test_constant_disturbance_leso_rate_and_ftdo_finite_time():
    d = 2.44
    r = _fly(d, 0.0, 1.0)
    t = r[:, 0]
    an_p = d * (1.0 - np.exp(-WO * t) * (1.0 + WO * t + (WO * t) ** 2 / 2.0))
    an_w = d * (1.0 - np.exp(-WA * t) * (1.0 + WA * t))
    # LESO: the analytic exponential convergence at rate w_o all along, to 0.2 % of d
    # (position, w_o dt = 0.007) and 1 % (rate, w_o dt = 0.04): the discrete observer holds
    # each sample over the period, an O(w_o dt) difference in the transient
    assert_allclose(r[:, 2], an_p, atol=0.002 * d)
    assert_allclose(r[:, 3], an_w, atol=0.01 * d)
    assert abs(r[-1, 2] - d) < 2e-3 and abs(r[-1, 3] - d) < 2e-3
    # FTDO: finite time (from a zero estimate: ~1.4 s for d = 2.44, L = 5), then ~L dt^2
    late = t >= 2.0
    assert np.max(np.abs(r[late, 4] - d)) <= 3.0 * LP * DT * DT
    assert np.max(np.abs(r[late, 5] - d)) <= 3.0 * LW * DT * DT
    assert abs(r[int(0.5 / DT), 4] - d) > 0.01  # not there at once: a finite, nonzero time


@pytest.mark.parametrize("w", [0.5, 2.0])
def test_sine_disturbance_leso_lag_and_ftdo_exact(w):
    amp = 0.49
    r = _fly(0.0, amp, w)
    t = r[:, 0]
    late = t >= 5.0
    h_p = WO**3 / (1j * w + WO) ** 3
    h_w = WA**2 / (1j * w + WA) ** 2
    assert_allclose(r[late, 2], amp * abs(h_p) * np.sin(w * t[late] + np.angle(h_p)),
                    atol=1e-3)
    assert_allclose(r[late, 3], amp * abs(h_w) * np.sin(w * t[late] + np.angle(h_w)),
                    atol=1e-3)
    # the LESO lags (its final error is the analytic |1 - H| amp), the FTDO does not
    assert_allclose(np.max(np.abs(r[late, 2] - r[late, 1])), amp * abs(1.0 - h_p), rtol=0.02)
    assert np.max(np.abs(r[late, 4] - r[late, 1])) <= 3.0 * LP * DT * DT
    assert np.max(np.abs(r[late, 5] - r[late, 1])) <= 3.0 * LW * DT * DT
