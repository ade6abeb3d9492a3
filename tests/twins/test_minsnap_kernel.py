"""The compiled Horner loop of PiecewisePolynomial.evaluate against the Python loop, exactly."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.navigation import horner_kernel
from autopilot.navigation.minsnap import PiecewisePolynomial, min_snap_trajectory
from autopilot.navigation.reference import Hover, paper_trajectory


def _same(a, b) -> bool:
    return repr(a) == repr(b)  # every float bit for bit, NaN included


def test_the_kernel_is_loaded_by_a_trajectory_with_a_move():
    traj = paper_trajectory()
    assert traj.kernel == "compiled" and traj._compiled is horner_kernel.load()
    ref = PiecewisePolynomial(traj.knots_s, traj.coeffs, kernel="reference")
    assert ref.kernel == "reference" and ref._compiled is None
    for t in np.linspace(traj.start_s, traj.start_s + traj.duration_s, 97):
        assert _same(ref.sample(float(t)), traj.sample(float(t)))
    with pytest.raises(ValueError, match="kernel: 'auto', 'compiled' or 'reference'"):
        PiecewisePolynomial(traj.knots_s, traj.coeffs, kernel="python")


def test_paper_trajectory_dense_sweep():
    traj = paper_trajectory((3.0, -1.0, -80.0), 1.1)
    for i in range(traj.segment_count):
        a, b = traj.knots_s[i], traj.knots_s[i + 1]
        for t in np.linspace(a, b, 401):
            assert _same(traj.evaluate(i, float(t)), traj.evaluate_reference(i, float(t)))


COORD = st.floats(-200.0, 200.0)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(COORD, COORD, COORD, st.floats(-3.0, 3.0)), min_size=2, max_size=5),
       st.lists(st.floats(0.5, 20.0), min_size=4, max_size=4), st.integers(7, 11),
       st.lists(st.floats(-0.2, 1.2), min_size=20, max_size=20))
def test_random_min_snap_trajectories(points, durations, degree, taus):
    times = np.concatenate([[0.0], np.cumsum(durations[:len(points) - 1])])
    wps = [(float(t), (n, e, d), psi) for t, (n, e, d, psi) in zip(times, points, strict=False)]
    traj = min_snap_trajectory(wps, degree)
    for i in range(traj.segment_count):
        a, b = traj.knots_s[i], traj.knots_s[i + 1]
        for tau in taus:  # inside and outside the segment (one-sided evaluation)
            t = a + tau * (b - a)
            assert _same(traj.evaluate(i, t), traj.evaluate_reference(i, t))


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 12), st.data())
def test_mixed_degrees_and_extreme_coefficients(n_coeff, data):
    # segments of different degrees side by side (short rows padded in the tables)
    floats = st.floats(-1e12, 1e12) | st.sampled_from([0.0, -0.0, 1e-300, -1e-300])
    c1 = np.array(data.draw(st.lists(floats, min_size=4 * n_coeff, max_size=4 * n_coeff)))
    c2 = np.array(data.draw(st.lists(floats, min_size=8, max_size=8)))
    traj = PiecewisePolynomial([0.0, 1.5, 4.0], [c1.reshape(4, n_coeff), c2.reshape(4, 2)])
    for t in data.draw(st.lists(st.floats(-10.0, 10.0) | st.sampled_from(
            [math.nan, math.inf, -math.inf, 0.0, 1.5, 4.0]), min_size=1, max_size=10)):
        for i in (0, 1):
            assert _same(traj.evaluate(i, t), traj.evaluate_reference(i, t))


def test_an_infinite_yaw_raises_as_the_python_loop():
    """The compiled wrap declines where math.fmod raises (an infinite psi): evaluate runs the
    Python loop, so both raise; a finite yaw of the same segment stays the compiled one's."""
    c = np.array([[0.0, 1.0], [0.0, 2.0], [-5.0, 1.0], [1e308, 1e308]])  # psi(1) = 2e308 = inf
    end = np.array([[1.0, 0.5], [2.0, 0.5], [-4.0, 0.5], [0.0, 0.5]])  # a finite last hold
    traj = PiecewisePolynomial([0.0, 2.0, 3.0], [c, end])
    assert traj.kernel == "compiled"
    for t in (2.0, 1.9):  # x = 1, 0.95: psi overflows
        with pytest.raises(ValueError, match="math domain error"):
            traj.evaluate_reference(0, t)
        with pytest.raises(ValueError, match="math domain error"):
            traj.evaluate(0, t)
    for t in (0.0, 0.1, 1.5, math.nan):  # psi(0.75) = 1.75e308
        assert _same(traj.evaluate(0, t), traj.evaluate_reference(0, t))


def _loop_sample(tables, t: float):
    """``autopilot.lockstep_loop.sample`` at ``t``: the Reference it stands for (the row's
    object, or the floats it wrote) and its answer."""
    from autopilot import lockstep_loop as ll

    refp, refpsi = np.zeros((5, 3)), np.zeros(3)
    src = ll.sample(t, tables.knots_s, tables.inv_s, tables.kind, tables.rows, tables.pos,
                    tables.yaw, refp, refpsi)
    if src >= 0:
        return tables.refs[src], src
    p = tuple(tuple(float(x) for x in r) for r in refp)
    return (p, tuple(float(x) for x in refpsi)), src


def _mixed_trajectory() -> PiecewisePolynomial:
    """Held segments (degree 0) between moves of different degrees."""
    rng = np.random.default_rng(5)
    coeffs = [rng.normal(size=(4, 10)), rng.normal(size=(4, 1)), rng.normal(size=(4, 6)),
              rng.normal(size=(4, 1)), rng.normal(size=(4, 8))]
    return PiecewisePolynomial([0.0, 1.5, 2.0, 4.25, 4.5, 7.0], coeffs)


@pytest.mark.parametrize("make", [paper_trajectory, _mixed_trajectory,
                                  lambda: Hover((1.0, -2.0, -10.0), 0.3, start_s=2.0)])
def test_the_compiled_loops_sample_is_sample(make):
    """The autopilot's compiled lockstep loop samples a trajectory from its ``sample_tables``
    (the segments padded to one width): the same floats as ``sample`` everywhere, the same
    objects where ``sample`` returns a held one (before, after, in a held segment), at the
    knots and between them."""
    from autopilot import lockstep_loop as ll

    if not ll.AVAILABLE:
        pytest.skip("the compiled socket loop needs Linux's C library")
    traj = make()
    tables = traj.sample_tables()
    knots = tables.knots_s
    finite = knots[np.isfinite(knots)] if np.isfinite(knots).any() else np.zeros(1)
    ts = np.concatenate([np.linspace(finite[0] - 1.0, finite[-1] + 1.0, 2001), knots,
                         np.nextafter(knots, np.inf), np.nextafter(knots, -np.inf)])
    held = evaluated = 0
    for t in ts.tolist():
        want = traj.sample(t)
        got, src = _loop_sample(tables, t)
        if src >= 0:
            held += 1
            assert got is want
        else:
            evaluated += 1
            assert src == -1 and _same(tuple(want), got)
    assert held > 0 and (evaluated > 1000 or isinstance(traj, Hover))
    assert _loop_sample(tables, math.nan)[1] == -2  # sample raises there: the loop declines
