"""autopilot.control.bounds: Theta_p (after Eq. 29, ERRATA 2) against the matrix form
(1/m)(|T_z| |R e3~ J^-1| 1 M_bar + F2_bar 1) computed with numpy, its scalar bound, and Theta_psi
(after Eq. 32, ERRATA 3) at known attitudes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from autopilot.control.bounds import HOVER_ROTATION, theta_p_errata2, theta_psi_errata3
from glmav import frames

M, JXX, JYY, JZZ = 0.4, 2.0e-3, 3.0e-3, 1.5e-3
MBAR, F2BAR = 0.05, 0.2


def _matrix_form(tz, rot):
    r = np.asarray(rot).reshape(3, 3)
    a = np.abs(r @ frames.skew((0.0, 0.0, 1.0)) @ np.diag([1 / JXX, 1 / JYY, 1 / JZZ]))
    return (abs(tz) * a @ np.ones(3) * MBAR + F2BAR * np.ones(3)) / M


@pytest.mark.parametrize("eta", [(0.0, 0.0, 0.0), (0.3, -0.2, 1.0), (-0.6, 0.4, -2.5),
                                 (1.2, 0.1, 0.0)])
def test_theta_p_is_the_matrix_form(eta):
    rot = frames.rotation_rows(*eta)
    tz = -3.9
    assert_allclose(theta_p_errata2(tz, rot, MBAR, F2BAR, M, JXX, JYY, False),
                    _matrix_form(tz, rot), rtol=1e-13)


def test_theta_p_at_hover_by_hand():
    tz = -M * 9.81
    got = theta_p_errata2(tz, HOVER_ROTATION, MBAR, F2BAR, M, JXX, JYY, False)
    a = abs(tz) * MBAR
    # R = I: e3~ J^-1 has |.| rows (0, 1/Jyy, 0), (1/Jxx, 0, 0), (0, 0, 0)
    assert_allclose(got, ((a / JYY + F2BAR) / M, (a / JXX + F2BAR) / M, F2BAR / M), rtol=1e-15)


def test_the_scalar_bound_covers_every_axis_at_hover():
    tz = -M * 9.81
    s = theta_p_errata2(tz, HOVER_ROTATION, MBAR, F2BAR, M, JXX, JYY, True)
    assert s[0] == s[1] == s[2] == pytest.approx((abs(tz) * MBAR / JXX + F2BAR) / M, rel=1e-15)
    full = theta_p_errata2(tz, HOVER_ROTATION, MBAR, F2BAR, M, JXX, JYY, False)
    assert all(si >= fi for si, fi in zip(s, full, strict=True))


@pytest.mark.parametrize("phi, theta, want", [
    (0.0, 0.0, MBAR / JZZ),
    (math.pi / 2, 0.0, MBAR / JYY),
    (0.0, math.pi / 3, 2.0 * MBAR / JZZ),  # 1 / cos(60 deg) = 2
    (-math.pi / 6, 0.0, MBAR * (0.5 / JYY + math.sqrt(3) / 2 / JZZ)),  # |sin| of a negative roll
])
def test_theta_psi_at_known_attitudes(phi, theta, want):
    assert theta_psi_errata3(phi, theta, MBAR, JYY, JZZ) == pytest.approx(want, rel=1e-14)
