"""The batched world's RK4 step compiled with numba: one loop over the vehicles, each vehicle
stepped by the single vehicle's compiled step (``sitl.model_kernel``: the command's preparation,
the four stages, the quaternion renormalised), so a campaign run integrates exactly what
``sitl.runtime.SimCore`` integrates, bit for bit (``tests/test_batch_world.py``); the numpy form
(:class:`sitl.batch.BatchRK4`) agrees with it to round-off. ``available()`` is False when numba
cannot be imported; :mod:`sitl.batch` then uses its numpy form.
"""

from __future__ import annotations

import numpy as np

from glmav import jit
from sitl import model_kernel


def available() -> bool:
    return jit.available()


def _rk4(x0, k, u, mext, fext, has_f, wind, has_w, dt, xn):
    """Every vehicle's ``model_kernel._step`` into xn (15, N); ``k`` (N, K) the vehicles'
    ``model_kernel.constants``; a load or wind counts per vehicle when non-zero, as
    ``sitl.model._prepare`` counts it."""
    for i in range(x0.shape[1]):
        x = (x0[0, i], x0[1, i], x0[2, i], x0[3, i], x0[4, i], x0[5, i], x0[6, i], x0[7, i],
             x0[8, i], x0[9, i], x0[10, i], x0[11, i], x0[12, i], x0[13, i], x0[14, i])
        f = (fext[0, i], fext[1, i], fext[2, i])
        w = (wind[0, i], wind[1, i], wind[2, i])
        hf = has_f and (f[0] != 0.0 or f[1] != 0.0 or f[2] != 0.0)
        hw = has_w and (w[0] != 0.0 or w[1] != 0.0 or w[2] != 0.0)
        r = model_kernel._step(x, k[i], u[0, i], u[1, i], u[2, i], u[3, i],
                               (mext[0, i], mext[1, i], mext[2, i]),
                               f if hf else (0.0, 0.0, 0.0), hf,
                               w if hw else (0.0, 0.0, 0.0), hw, dt)
        for j in range(15):
            xn[j, i] = r[j]


_rk4 = jit.njit(_rk4)


def rk4_step(x: np.ndarray, k: np.ndarray, u: np.ndarray, f_ext: np.ndarray | None,
             m_ext: np.ndarray | None, wind: np.ndarray | None, dt: float,
             zero3: np.ndarray) -> np.ndarray:
    """The next state (15, N) of every vehicle: ``k`` the (N, K) kernel constants
    (:attr:`sitl.batch.BatchConstants.kernel`), ``u`` the (4, N) commands, loads and wind
    (3, N) or None for none, ``zero3`` a (3, N) array of zeros standing for an absent one."""
    xn = np.empty_like(x)
    _rk4(x, k, np.ascontiguousarray(u, dtype=float), zero3 if m_ext is None else m_ext,
         zero3 if f_ext is None else f_ext, f_ext is not None,
         zero3 if wind is None else wind, wind is not None, dt, xn)
    return xn
