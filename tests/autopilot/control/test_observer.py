"""High-gain observer Eq. 38 and its extended form: eigenvalues, decay rate, bias, accuracy."""

import math

import numpy as np
import pytest
import scipy.linalg
from numpy.testing import assert_allclose

from autopilot.control.observer import (
    ZohObserver,
    observer_derivative_eq38,
    observer_eigenvalues,
    observer_matrix_eq41,
)

PAPER = (50.0, 500.0, 5000.0)
EXTENDED = (80.0, 2400.0, 32000.0, 160000.0)  # (s + 20)^4, the robust preset


def test_paper_eigenvalues_are_the_errata_values():
    ev = observer_eigenvalues(PAPER)
    assert_allclose(ev.real, [-40.7, -4.63, -4.63], atol=0.05)
    assert_allclose(np.sort(np.abs(ev.imag)), [0.0, 10.1, 10.1], atol=0.05)
    big = np.linalg.eigvals(observer_matrix_eq41(PAPER))  # the 9 x 9 A of Eq. 41
    assert_allclose(np.sort(big.real), np.sort(np.repeat(ev.real, 3)), atol=1e-9)


def test_extended_eigenvalues_are_a_quadruple_pole():
    assert_allclose(observer_eigenvalues(EXTENDED), [-20.0] * 4, atol=0.05)


def _signal(t, a=1.0, w=2.0):
    """delta_p1 = a sin(w t) and its derivatives delta_p2, delta_p3, delta_p4."""
    s, c = math.sin(w * t), math.cos(w * t)
    return a * s, a * w * c, -a * w * w * s, -a * w ** 3 * c


def _run(obs, x0, dt, t_end):
    """Run one axis on the known signal with chi = delta_p4 (Phi_p = 0 in Eq. 36)."""
    x, out = tuple(x0), []
    for k in range(int(round(t_end / dt))):
        d1, _, _, d4 = _signal(k * dt)
        out.append(x)
        x = obs.step(x, (d1,), (d4,))
    return np.asarray(out)


@pytest.mark.parametrize("gains", [PAPER, EXTENDED])
def test_error_decays_at_the_predicted_rate(gains):
    # Observer is linear: the difference of two runs (one with a perturbed start) evolves as
    # e(t) = expm(A t) e(0) (Eq. 40 with Phi = 0); its slowest modal coordinate decays exactly as
    # exp(lambda_slow t), lambda_slow from Eq. 41's A.
    dt = 1e-3
    obs = ZohObserver(gains, dt, axes=1)
    n = len(gains)
    x0 = _signal(0.0)[:3] + ((0.0,) if n == 4 else ())
    de = np.array([0.3, -2.0, 5.0, 1.0][:n])
    a = _run(obs, x0, dt, 1.0)
    b = _run(obs, tuple(np.array(x0) + de), dt, 1.0)
    diff = b - a
    amat = observer_matrix_eq41(gains, axes=1)
    for k in (10, 100, 500, 999):
        assert_allclose(diff[k], scipy.linalg.expm(amat * k * dt) @ de, atol=1e-10)
    lam, vl = scipy.linalg.eig(amat, left=True, right=False)
    i = int(np.argmax(lam.real))
    c = diff @ vl[:, i].conj()
    t = np.arange(len(c)) * dt
    assert_allclose(c[1:], c[0] * np.exp(lam[i] * t[1:]), rtol=1e-8, atol=1e-12)


def test_tracks_known_signal_with_first_order_hold_error():
    # From the exact start, the only error is the zero-order hold of delta_p1 and chi, which
    # delays them by dt/2: e_i ~ (dt/2) |delta_(i+1)|, amplitudes (a w, a w^2, a w^3) = (2, 4, 8).
    errs = []
    for dt in (1e-3, 5e-4):
        obs = ZohObserver(PAPER, dt, axes=1)
        x = _run(obs, _signal(0.0)[:3], dt, 2.0)
        t = np.arange(len(x)) * dt
        truth = np.array([_signal(tt)[:3] for tt in t])
        errs.append(np.abs(x - truth)[t > 1.0].max(axis=0))
    assert np.all(errs[0] <= 0.6e-3 * np.array([2.0, 4.0, 8.0]))
    assert_allclose((errs[0] / errs[1])[:2], 2.0, rtol=0.05)  # first order in dt


def test_paper_observer_bias_and_extended_removes_it():
    # A constant Phi_p (Eq. 36) leaves the steady bias e = (1, h1, h2) Phi/h3 (Eq. 39 at rest,
    # ERRATA: e_p3 = (h2/h3) Phi); the extended observer estimates Phi and has no bias.
    phi, dt = 14.0, 1e-3
    for gains in (PAPER, EXTENDED):
        obs = ZohObserver(gains, dt, axes=1)
        x = (0.0,) * len(gains)
        # Truth at rest (delta_p1..3 = 0) while the known part is chi = -Phi, so that the true
        # snap chi + Phi is 0 (Eq. 36): the estimation error is e = -dhat.
        for _ in range(8000):
            x = obs.step(x, (0.0,), (-phi,))
        e = -np.array(x)
        if len(gains) == 3:
            h1, h2, h3 = gains
            assert_allclose(e, np.array([1.0, h1, h2]) * phi / h3, rtol=1e-9)
        else:
            assert_allclose(e[:3], 0.0, atol=1e-9)
            assert_allclose(x[3], phi, rtol=1e-9)  # Phi_hat = Phi


def test_derivative_matches_discrete_step_for_small_dt():
    x = (0.1, -0.2, 0.3, 0.4)
    f = observer_derivative_eq38(x, 0.5, -1.0, EXTENDED)
    dt = 1e-7
    obs = ZohObserver(EXTENDED, dt, axes=1)
    assert_allclose((np.array(obs.step(x, (0.5,), (-1.0,))) - x) / dt, f, rtol=1e-4)


def test_three_axes_are_independent_copies():
    obs3 = ZohObserver(PAPER, 1e-3)
    obs1 = ZohObserver(PAPER, 1e-3, axes=1)
    x = (0.1, 0.2, 0.3, -1.0, 0.5, 2.0, 0.0, 0.0, 1.0)
    y, chi = (1.0, -2.0, 0.5), (3.0, 0.0, -1.0)
    out = obs3.step(x, y, chi)
    for i in range(3):
        assert_allclose(out[3 * i:3 * i + 3], obs1.step(x[3 * i:3 * i + 3], (y[i],), (chi[i],)),
                        rtol=1e-15)
