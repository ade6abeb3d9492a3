"""The batched world's two RK4 forms (numba kernel, numpy arrays) give the same numbers.

States, commands, loads and wind are random (rotor lag on half of the vehicles); one step of
each form from the same prepared inputs must agree to the last bit but for the order-free
operations, here to 1e-15 relative (measured: identical). The engine as a whole is held to the
scalar simulator by tests/test_batch_equality.py.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from glmav.params import load_vehicle
from sitl import batch_kernels
from sitl.batch import BatchConstants, BatchRK4, prepare

pytestmark = pytest.mark.skipif(not batch_kernels.available(), reason="numba not installed")


def test_numba_and_numpy_rk4_agree():
    rng = np.random.default_rng(4)
    n = 300
    vt = load_vehicle()
    vs = [dataclasses.replace(vt, mass_kg=vt.mass_kg * f, cz_drag=vt.cz_drag * f,
                              rotor_time_constant_s=0.01 if k % 2 else 0.0)
          for k, f in enumerate(rng.uniform(0.8, 1.2, n))]
    c = BatchConstants(vs)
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
    for fe, me, w in ((f_ext, m_ext, wind), (None, None, None)):
        pre = prepare(c, u, fe, me, w)
        a = BatchRK4(n).step(x, c, pre, 1e-3)
        b = batch_kernels.rk4_step(x, c, pre, 1e-3, np.zeros((3, n)))
        np.testing.assert_allclose(b, a, rtol=1e-15, atol=0.0)
