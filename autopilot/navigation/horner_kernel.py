"""One minimum-snap segment's Horner evaluation, compiled with numba: the compiled form of
:meth:`autopilot.navigation.minsnap.PiecewisePolynomial.evaluate_reference`.

:func:`load` returns ``evaluate(x, pos, yaw) -> (ok, p, psi)``: a segment at normalised time
``x``, from the segment's :func:`tables`, as the two fields of a Reference: ``p`` the five
(N, E, D) triples (p, p', p'', p''', p''''), ``psi`` (psi wrapped as ``glmav.frames.wrap_pi``
wraps it, psi', psi''), nested tuples that the caller puts into a Reference as they are (one
conversion to Python objects, in compiled code). They are the same bits as the Python loop of
:meth:`autopilot.navigation.minsnap.PiecewisePolynomial.evaluate_reference`: the same
operations in the same order (``acc = acc * x + c``, highest power first, from ``acc = 0.0``),
without fastmath (no fused multiply-add). The tables pad the shorter rows (the higher
derivatives) with leading zeros, which is exact: ``0.0 * x + 0.0`` is ``0.0`` for every finite
``x``, so the first real step is the loop's own ``0.0 * x + c``; a NaN or infinite ``x`` gives
NaN in both. The wrap is ``wrap_pi``'s arithmetic (fmod is exact: ``np.fmod`` gives
``math.fmod``'s bits); ``ok`` is False where ``math.fmod`` raises (an infinite psi), and the
caller runs the Python loop, which raises.
``tests/twins/test_minsnap_kernel.py`` holds the two to exact equality.

numba is imported and the kernel compiled by :func:`glmav.jit.njit` (or loaded from numba's
on-disk cache) at the first :func:`load`, which PiecewisePolynomial calls when it is built with a
segment to evaluate (``kernel="auto"`` or ``"compiled"``) and MissionExecutor when it is built
(so that no control step stalls on a compilation).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable

import numpy as np


def tables(pos_rows: tuple, yaw_rows: tuple) -> tuple[np.ndarray, np.ndarray]:
    """The Horner tables of one segment (minsnap._horner_rows: per derivative a row of
    (N, E, D) triples, resp. of yaw values, highest power first) as C-contiguous arrays
    (5, width, 3) and (3, width), each row right-aligned behind leading zeros."""
    width = max(len(r) for r in (*pos_rows, *yaw_rows))
    pos = np.zeros((len(pos_rows), width, 3))
    for k, row in enumerate(pos_rows):
        pos[k, width - len(row):, :] = row
    yaw = np.zeros((len(yaw_rows), width))
    for k, row in enumerate(yaw_rows):
        yaw[k, width - len(row):] = row
    return pos, yaw


def _evaluate(x, pos, yaw):
    n_pos, width = pos.shape[0], pos.shape[1]
    out = np.empty(18)
    for k in range(n_pos):
        pn = pe = pd = 0.0
        for j in range(width):
            pn = pn * x + pos[k, j, 0]
            pe = pe * x + pos[k, j, 1]
            pd = pd * x + pos[k, j, 2]
        out[3 * k] = pn
        out[3 * k + 1] = pe
        out[3 * k + 2] = pd
    for k in range(yaw.shape[0]):
        acc = 0.0
        for j in range(width):
            acc = acc * x + yaw[k, j]
        out[15 + k] = acc
    a = out[15] + math.pi  # wrap_pi
    if math.isinf(a):  # math.fmod raises ValueError
        z3 = (0.0, 0.0, 0.0)
        return False, (z3, z3, z3, z3, z3), z3
    a = np.fmod(a, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return True, ((out[0], out[1], out[2]), (out[3], out[4], out[5]), (out[6], out[7], out[8]),
                  (out[9], out[10], out[11]), (out[12], out[13], out[14])), \
        (a - math.pi, out[16], out[17])


@functools.cache
def load() -> Callable:
    """The compiled ``evaluate(x, pos, yaw) -> (ok, p, psi)`` (module doc), compiled (or loaded
    from the cache) at the first call."""
    from numba import types

    from glmav import jit

    f8 = types.float64
    v3 = types.UniTuple(f8, 3)
    result = types.Tuple((types.boolean, types.UniTuple(v3, 5), v3))
    return jit.njit(_evaluate, result(f8, f8[:, :, ::1], f8[:, ::1]))
