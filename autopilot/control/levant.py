"""Levant's second-order robust exact differentiator, in observer form, discretised.

For a signal y with |y'''| <= L (Levant 2003, "Higher-order sliding modes, differentiation and
output-feedback control", recursive form with lambda = (lambda2, lambda1, lambda0)):

    z0' = nu0 + u,  nu0 = -lambda2 L^(1/3) |z0 - y|^(2/3) sgn(z0 - y) + z1
    z1' = nu1,      nu1 = -lambda1 L^(1/2) |z1 - nu0|^(1/2) sgn(z1 - nu0) + z2
    z2' = -lambda0 L sgn(z2 - nu1)

With u = 0, z0, z1, z2 converge in finite time to y, y', y'' EXACTLY (continuous time). With a
known input u it is a finite-time observer: for y' = u + d (|d''| <= L) it converges to
z0 = y, z1 = d, z2 = d'. (lambda2, lambda1, lambda0) = (3, 1.5, 1.1) are Levant's values for
this order.

Discretisation at the sampling period tau (Livne and Levant's homogeneous form): Euler steps plus
the Taylor term tau^2/2 z2 in z0's update. Plain Euler makes z1 the forward difference, a bias of
tau y''/2 that grows with y''; with the term the accuracy is the homogeneous one,
|z0 - y| <= mu0 L tau^3, |z1 - y'| <= mu1 L tau^2, |z2 - y''| <= mu2 L tau (measured
mu ~ (1.0, 1.7, 2.0) on a cubic, tests/autopilot/control/test_levant.py): the discrete sign
function's chattering.

Plain floats; one channel per call.
"""

from __future__ import annotations

import math

__all__ = ["LEVANT_LAMBDAS", "LevantChannel", "levant_step"]

#: Levant's (lambda2, lambda1, lambda0) for the second-order differentiator.
LEVANT_LAMBDAS = (3.0, 1.5, 1.1)


def levant_step(z0: float, z1: float, z2: float, y: float, u: float, k2: float, k1: float,
                k0: float, dt: float) -> tuple[float, float, float]:
    """One step of the discretised differentiator (module doc); k2 = lambda2 L^(1/3),
    k1 = lambda1 L^(1/2), k0 = lambda0 L precomputed."""
    e0 = z0 - y
    nu0 = z1 - k2 * math.copysign(abs(e0) ** (2.0 / 3.0), e0)
    e1 = z1 - nu0
    nu1 = z2 - k1 * math.copysign(math.sqrt(abs(e1)), e1)
    e2 = z2 - nu1
    return (z0 + dt * (nu0 + u) + 0.5 * dt * dt * z2, z1 + dt * nu1,
            z2 - dt * k0 * ((e2 > 0.0) - (e2 < 0.0)))


class LevantChannel:
    """The gains of one differentiator: bound ``lipschitz`` L on y''' (or on d''), ``lambdas``."""

    def __init__(self, lipschitz: float, dt: float,
                 lambdas: tuple[float, float, float] = LEVANT_LAMBDAS) -> None:
        if not lipschitz > 0.0:
            raise ValueError(f"Levant differentiator: L must be > 0, got {lipschitz!r}")
        if not dt > 0.0:
            raise ValueError(f"Levant differentiator: dt must be > 0, got {dt!r}")
        l2, l1, l0 = lambdas
        self.lipschitz, self.dt, self.lambdas = float(lipschitz), float(dt), tuple(lambdas)
        self.k2 = l2 * lipschitz ** (1.0 / 3.0)
        self.k1 = l1 * math.sqrt(lipschitz)
        self.k0 = l0 * lipschitz

    def step(self, z: tuple[float, float, float], y: float, u: float = 0.0
             ) -> tuple[float, float, float]:
        """(z0, z1, z2) one period later for the sample ``y`` and the known input ``u``."""
        return levant_step(z[0], z[1], z[2], y, u, self.k2, self.k1, self.k0, self.dt)
