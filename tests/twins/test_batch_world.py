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


def _world(n: int, rng):
    vt = load_true_vehicle()
    vs = [dataclasses.replace(vt, mass_kg=vt.mass_kg * f, cz_drag=vt.cz_drag * f,
                              rotor_time_constant_s=0.01 if k % 2 else 0.0)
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


def test_batch_rk4_is_the_scalar_reference_step_bit_for_bit():
    rng = np.random.default_rng(4)
    n = 60
    vs, c, x, u, f_ext, m_ext, wind = _world(n, rng)
    zero3 = np.zeros((3, n))
    for fe, me, w in _cases(f_ext, m_ext, wind):
        b = rk4_step(x, c.kernel, u, fe, me, w, 1e-3, zero3)
        for i in range(n):
            env = model.Environment(*(model.ZERO3 if a is None else tuple(a[:, i].tolist())
                                      for a in (fe, me, w)))
            want = model.reference_step(tuple(x[:, i].tolist()), model.model_constants(vs[i]),
                                         ActuatorCommand(*u[:, i].tolist()), env, 1e-3)
            assert [repr(v) for v in b[:, i].tolist()] == [repr(float(v)) for v in want], i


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
