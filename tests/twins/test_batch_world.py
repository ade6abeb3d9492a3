"""The batched world's RK4 (sitl.batch.rk4_step, one compiled loop over the vehicles) steps
each vehicle with the scalar simulator's compiled step: ``sitl.model``'s reference bits.

States, commands, loads and wind are random (rotor lag on half of the vehicles, zero loads and
wind on some). The engine as a whole is held to the scalar simulator by
tests/twins/test_batch_equality.py.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from glmav.signals import ActuatorCommand
from sitl import model
from sitl.batch import BatchConstants, BatchWorld, rk4_step
from sitl.vehicle import load_true_vehicle


def _world(n: int, rng, tau_s: float | None = None):
    """n drawn vehicles (rotor lag on every other one, or the time constant ``tau_s`` on all),
    states, commands, loads and winds."""
    vt = load_true_vehicle()
    vs = [dataclasses.replace(vt, mass_kg=vt.mass_kg * f, cz_drag=vt.cz_drag * f,
                              rotor_time_constant_s=(0.01 if k % 2 else 0.0) if tau_s is None
                              else tau_s)
          for k, f in enumerate(rng.uniform(0.8, 1.2, n))]
    x = np.empty((15, n))
    x[0:3] = rng.normal(0, 5, (3, n))
    x[3:6] = rng.normal(0, 3, (3, n))
    q = rng.normal(0, 1, (4, n))
    x[6:10] = q / np.linalg.norm(q, axis=0)
    x[10:13] = rng.normal(0, 1, (3, n))
    x[13:15] = rng.uniform(150, 300, (2, n))
    u = np.array([rng.uniform(100, 400, n), rng.uniform(100, 400, n),
                  rng.uniform(-0.3, 0.3, n), rng.uniform(-0.3, 0.3, n)])
    f_ext, m_ext = rng.normal(0, 1, (3, n)), rng.normal(0, 1e-3, (3, n))
    wind = rng.normal(0, 5, (3, n))
    f_ext[:, ::3] = 0.0  # no load on every third vehicle, no wind on every fourth
    wind[:, ::4] = 0.0
    return vs, BatchConstants(vs), x, u, f_ext, m_ext, wind


def _cases(f_ext, m_ext, wind):
    return ((f_ext, m_ext, wind), (None, None, None), (None, m_ext, wind), (f_ext, None, None))


@pytest.mark.parametrize("lag", [None, True, False])
@pytest.mark.parametrize("parallel", [False, True])
def test_batch_rk4_is_the_scalar_reference_step_bit_for_bit(lag, parallel, monkeypatch):
    """Every vehicle of the batched step against the scalar reference step: the loop of a
    batch with and without rotor lag mixed (lag None) and the vectorised loop of a batch
    whose vehicles all have it or all have not (states, commands, loads, winds drawn; a span
    boundary inside the batch), serial and over the threads."""
    from glmav import jit
    from sitl import batch

    if parallel:
        monkeypatch.setattr(jit, "PARALLEL_MIN_RUNS", 2)
    rng = np.random.default_rng(4)
    n = batch.RK4_SPAN + 37 if lag is not None else 60
    vs, c, x, u, f_ext, m_ext, wind = _world(n, rng, None if lag is None else
                                             (0.01 if lag else 0.0))
    assert c.lag is lag
    zero3 = np.zeros((3, n))
    for fe, me, w in _cases(f_ext, m_ext, wind):
        b = rk4_step(x, c.kernel, u, fe, me, w, 1e-3, zero3, c.lag)
        for i in range(n):
            env = model.Environment(*(model.ZERO3 if a is None else tuple(a[:, i].tolist())
                                      for a in (fe, me, w)))
            want = model.reference_step(tuple(x[:, i].tolist()), model.model_constants(vs[i]),
                                         ActuatorCommand(*u[:, i].tolist()), env, 1e-3)
            assert [repr(v) for v in b[:, i].tolist()] == [repr(float(v)) for v in want], i


def test_vectorised_step_takes_a_division_by_zero_as_ieee_numbers():
    """A zero quaternion: the scalar step raises ZeroDivisionError (as the Python reference);
    the vectorised loop (numba's numpy error model) gives non-finite numbers for that vehicle
    only, which the campaign's divergence check then takes; its neighbours are untouched."""
    rng = np.random.default_rng(9)
    n = 8
    vs, c, x, u, f_ext, m_ext, wind = _world(n, rng, 0.01)
    x[6:10, 3] = 0.0
    zero3 = np.zeros((3, n))
    b = rk4_step(x, c.kernel, u, f_ext, m_ext, wind, 1e-3, zero3, True)
    assert not np.isfinite(b[:, 3]).all()
    keep = [i for i in range(n) if i != 3]
    want = rk4_step(x[:, keep], c.kernel[:, keep], u[:, keep], f_ext[:, keep], m_ext[:, keep],
                    wind[:, keep], 1e-3, zero3[:, keep], None)
    np.testing.assert_array_equal(b[:, keep], want)
    with pytest.raises(ZeroDivisionError):
        rk4_step(x, c.kernel, u, f_ext, m_ext, wind, 1e-3, zero3, None)


@pytest.mark.parametrize("parallel", [False, True])
def test_sense_is_truth_euler_then_measurement_bit_for_bit(parallel, monkeypatch):
    """BatchWorld.sense (one compiled pass) against truth_euler + measurement (numpy), runs
    with and without noise (scenario3: 3 %), on drawn states and unnormalised quaternions, on
    the serial and the parallel form; both worlds draw the same normals."""
    import numba

    from glmav import jit
    from sitl.scenario import load_scenario

    if parallel:
        monkeypatch.setattr(jit, "PARALLEL_MIN_RUNS", 2)
    n = numba.get_num_threads()
    v = load_true_vehicle()
    scs = [dataclasses.replace(load_scenario("scenario3" if i % 2 else "scenario2"), seed=i)
           for i in range(24)]
    a, b = BatchWorld(scs, [v] * 24), BatchWorld(scs, [v] * 24)
    assert a.noise.active and not a.noise.on.all()
    rng = np.random.default_rng(5)
    try:
        if parallel:
            jit.set_threads(None)
        for k in range(70):  # past one noise block (64 steps)
            x = a.x.copy()
            x[0:6] += rng.normal(size=(6, 24))
            x[6:10] = rng.normal(size=(4, 24))
            x[10:13] += rng.normal(size=(3, 24))
            a.x, b.x = x, x.copy()
            e1 = a.truth_euler()
            m1 = a.measurement(e1)
            e2, m2 = b.sense()
            assert e1.tobytes() == e2.tobytes(), k
            assert m1.t_s == m2.t_s
            for f1, f2 in zip(m1[1:], m2[1:], strict=True):
                assert np.array(f1).tobytes() == np.array(f2).tobytes(), k
    finally:
        numba.set_num_threads(n)
