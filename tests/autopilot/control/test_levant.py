"""Levant's second-order differentiator (autopilot.control.levant): finite-time exactness.

Known answer: on a cubic y(t) (|y'''| = 1.8 <= L = 3.6) started from zero estimates, the
differentiator converges in finite time, after which its errors are those of the homogeneous
discretisation, |z0 - y| <= mu0 L tau^3, |z1 - y'| <= mu1 L tau^2, |z2 - y''| <= mu2 L tau, with
the constants measured once (mu ~ 1.0, 1.7, 2.0) and asserted with margin; the errors vanish at
those orders as tau -> 0 (exact in continuous time).
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from autopilot.control.levant import LEVANT_LAMBDAS, LevantChannel, levant_step

A = (1.0, -0.5, 0.8, 0.3)  # y = 1 - 0.5 t + 0.8 t^2 + 0.3 t^3
L = 2.0 * 6.0 * A[3]  # twice |y'''|
T_FINITE = 3.0  # s: convergence from zero estimates takes ~2.3 s with these values


def _run(dt: float, t_end: float = 8.0):
    ch = LevantChannel(L, dt)
    n = int(round(t_end / dt))
    t = np.arange(n + 1) * dt
    y = A[0] + A[1] * t + A[2] * t**2 + A[3] * t**3
    dy = A[1] + 2 * A[2] * t + 3 * A[3] * t**2
    ddy = 2 * A[2] + 6 * A[3] * t
    z = (0.0, 0.0, 0.0)
    zs = np.empty((n + 1, 3))
    for k in range(n + 1):
        zs[k] = z
        z = ch.step(z, float(y[k]))
    err = np.abs(zs - np.column_stack([y, dy, ddy]))
    return t, err


@pytest.mark.parametrize("dt", [1e-3, 2.5e-4])
def test_exact_on_a_cubic_after_its_finite_time(dt):
    t, err = _run(dt)
    after = err[t >= T_FINITE].max(axis=0)
    bound = np.array([2.0 * L * dt**3, 3.0 * L * dt**2, 3.0 * L * dt])
    assert np.all(after <= bound), (after, bound)
    # and it was not there from the start: the finite time is real
    assert err[0, 0] == pytest.approx(1.0)


def test_errors_shrink_at_the_homogeneous_orders():
    """Halving tau twice (1 ms -> 0.25 ms): z0, z1, z2 errors fall by ~64, ~16, ~4."""
    _, e1 = _run(1e-3)
    t4, e4 = _run(2.5e-4)
    t1 = np.arange(e1.shape[0]) * 1e-3
    m1 = e1[t1 >= T_FINITE].max(axis=0)
    m4 = e4[t4 >= T_FINITE].max(axis=0)
    ratio = m1 / m4
    assert_allclose(np.log(ratio) / np.log(4.0), [3.0, 2.0, 1.0], atol=0.4)


def test_observer_form_recovers_the_unknown_part():
    """y' = u + d with u known: z1 -> d (= 0.7 + 0.2 t, |d''| = 0 <= L), z2 -> d' = 0.2.

    u = cos t is sampled and held over each period: the estimate then carries the hold error of
    u, at most dt/2 max|u'| = 5e-4."""
    dt = 1e-3
    ch = LevantChannel(1.0, dt)
    z, y = (0.0, 0.0, 0.0), 0.0
    for k in range(6000):
        t = k * dt
        u = np.cos(t)
        z = ch.step(z, y, u)
        # exact plant: y' = cos t + 0.7 + 0.2 t
        y = np.sin(t + dt) + 0.7 * (t + dt) + 0.1 * (t + dt) ** 2
    t = 6000 * dt
    # z is the estimate at t after the last step
    assert_allclose(z[1], 0.7 + 0.2 * t, atol=5e-4)
    assert_allclose(z[2], 0.2, atol=0.01)


def test_gains_and_bad_input():
    ch = LevantChannel(8.0, 1e-3)
    assert LEVANT_LAMBDAS == (3.0, 1.5, 1.1)
    assert_allclose((ch.k2, ch.k1, ch.k0), (3.0 * 2.0, 1.5 * 8.0**0.5, 1.1 * 8.0))
    assert levant_step(0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1e-3) == (0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="L must be > 0"):
        LevantChannel(0.0, 1e-3)
    with pytest.raises(ValueError, match="dt must be > 0"):
        LevantChannel(1.0, 0.0)
