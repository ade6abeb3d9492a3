"""The angle wrap's remainders for the compiled kernels: ``math.fmod(a, 2 pi)`` and
``np.mod(a, 2 pi)``, the same bits, without the C library's call on the angles a flight meets.

C's ``fmod`` is exact, and for ``|a| < 2 pi`` it returns ``a`` itself (the quotient truncates
to zero: the remainder is ``a``, sign and zero sign included). So the call is only needed for
angles of a full turn or more, and NaN (which fails the comparison and goes to ``fmod``, as
before). ``glmav.frames.wrap_pi`` (Eq. 22's wrap, ERRATA item 8) takes ``fmod(psi - psi_d + pi,
2 pi)`` of angles within a turn or two of each other at every step of every law: the call was
~4 % of a campaign's compiled flight (numba's ``np.fmod`` goes through a helper into libm's
integer loop). ``np.mod`` (numpy's remainder, floored: the campaign metrics' yaw error,
``gcs_tools.logs.metrics.wrap_pi``) is that ``fmod`` with the divisor added where the remainder
is below zero, and zero made +0: :func:`mod_two_pi`. tests/glmav/test_angle_kernel.py holds
each equal to its reference, bit for bit, over the ranges on both sides of the bound, the bound
itself, signed zeros, infinities and NaN.
"""

from __future__ import annotations

import math

import numpy as np

from glmav import jit

TWO_PI = 2.0 * math.pi


def fmod_two_pi(a):
    """``math.fmod(a, 2 pi)`` (``np.fmod``: the same bits), its call only where it can differ
    from ``a`` (module doc). An infinite ``a`` gives NaN, as ``np.fmod`` does (``math.fmod``
    raises there: the kernels' callers check for it first)."""
    if -TWO_PI < a < TWO_PI:
        return a
    return np.fmod(a, TWO_PI)


fmod_two_pi = jit.njit(fmod_two_pi)


def mod_two_pi(a):
    """``np.mod(a, 2 pi)`` (numpy's remainder, and numba's: the same bits) from
    :func:`fmod_two_pi`: the remainder plus 2 pi where it is below zero, plus +0 elsewhere (so
    a zero remainder is +0, and NaN stays NaN), as numpy's and numba's ``remainder`` fix up
    C's ``fmod`` for a positive divisor."""
    r = fmod_two_pi(a)
    return r + (TWO_PI if r < 0.0 else 0.0)


mod_two_pi = jit.njit(mod_two_pi)
