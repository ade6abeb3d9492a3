"""The batched world's two RK4 forms: the numba kernel steps each vehicle with the scalar
simulator's compiled step (so ``sitl.model``'s reference bits), the numpy arrays agree to
round-off.

States, commands, loads and wind are random (rotor lag on half of the vehicles, zero loads and
wind on some). The engine as a whole is held to the scalar simulator by
tests/test_batch_equality.py.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from glmav.signals import ActuatorCommand
from sitl import batch_kernels, model
from sitl.batch import BatchConstants, BatchRK4, prepare
from sitl.vehicle import load_true_vehicle

pytestmark = pytest.mark.skipif(not batch_kernels.available(), reason="numba not installed")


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


def test_numba_batch_is_the_scalar_step_bit_for_bit():
    rng = np.random.default_rng(4)
    n = 60
    vs, c, x, u, f_ext, m_ext, wind = _world(n, rng)
    zero3 = np.zeros((3, n))
    for fe, me, w in _cases(f_ext, m_ext, wind):
        b = batch_kernels.rk4_step(x, c.kernel, u, fe, me, w, 1e-3, zero3)
        for i in range(n):
            env = model.Environment(*(model.ZERO3 if a is None else tuple(a[:, i].tolist())
                                      for a in (fe, me, w)))
            want = model._reference_step(tuple(x[:, i].tolist()), model.model_constants(vs[i]),
                                         ActuatorCommand(*u[:, i].tolist()), env, 1e-3)
            assert [repr(v) for v in b[:, i].tolist()] == [repr(float(v)) for v in want], i


def test_numba_and_numpy_rk4_agree():
    rng = np.random.default_rng(5)
    n = 300
    _, c, x, u, f_ext, m_ext, wind = _world(n, rng)
    zero3 = np.zeros((3, n))
    for fe, me, w in _cases(f_ext, m_ext, wind):
        a = BatchRK4(n).step(x, c, prepare(c, u, fe, me, w), 1e-3)
        b = batch_kernels.rk4_step(x, c.kernel, u, fe, me, w, 1e-3, zero3)
        np.testing.assert_allclose(b, a, rtol=1e-13, atol=1e-15)
