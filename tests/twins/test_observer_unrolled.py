"""ZohObserver's written-out steps (n = 2, 3, 4) give the floats of its generic loop."""

from __future__ import annotations

import numpy as np
import pytest

from autopilot.control.observer import ZohObserver


def _generic(obs: ZohObserver, xhat, y, chi) -> tuple[float, ...]:
    """The generic row loop of ZohObserver.step (the written-out steps switched off)."""
    saved = obs._unrolled
    obs._unrolled = None
    try:
        return obs.step(xhat, y, chi)
    finally:
        obs._unrolled = saved


@pytest.mark.parametrize(("gains", "axes", "chi_row"), [
    ((40.0, 600.0), 1, 0), ((30.0, 300.0, 1000.0), 3, 2),
    ((60.0, 1350.0, 13500.0, 50625.0), 3, 2), ((10.0, 20.0, 30.0, 40.0, 50.0), 2, 2),
])
def test_unrolled_step_is_the_generic_loop_bit_for_bit(gains, axes, chi_row):
    obs = ZohObserver(gains, 1e-3, chi_row=chi_row, axes=axes)
    assert (obs._unrolled is None) == (len(gains) not in (2, 3, 4))
    rng = np.random.default_rng(len(gains))
    n = len(gains)
    xhat = tuple(float(v) for v in rng.normal(0, 3, n * axes))
    for _ in range(300):
        y = tuple(float(v) for v in rng.normal(0, 2, axes))
        chi = tuple(float(v) for v in rng.normal(0, 50, axes))
        got = obs.step(xhat, y, chi)
        assert got == _generic(obs, xhat, y, chi)
        assert all(type(v) is float for v in got) and len(got) == n * axes
        xhat = got
    np.testing.assert_allclose(  # and the loop itself is Ad x + Bd (y, chi)
        np.array(_generic(obs, xhat, y, chi)).reshape(axes, n),
        (obs.ad @ np.array(xhat).reshape(axes, n).T + obs.bd @ np.array([y, chi])).T,
        rtol=1e-12, atol=1e-9)
