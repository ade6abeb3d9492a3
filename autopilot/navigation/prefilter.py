"""Reference prefilter: raw or step setpoints -> a smooth reference with four derivatives.

Offboard setpoints (SET_POSITION_TARGET streams) jump; the controller needs p_d .. p_d^(4) and
psi_d, psi_d', psi_d''. Per channel (N, E, D, psi) the filter is a cascade

    position law    v_t = e/|e| * min(v_max, k_p |e|, sqrt(2 a_b |e|)) + v_ff + (4/lambda) a_ff
    rate limiter    u' = r,   r = sat_{a_max}((v_t - u)/dt),   |u| <= v_max      (u = v command)
    smoother        v = H4(s) u,   H4 = lambda^4 / (s + lambda)^4,   p' = v

(position channels share one vector norm for v_max and a_max, and the down component of v_t and
u is clipped to [-v_up, v_dn] when climb / descent limits are given - PX4's MPC_Z_VEL_MAX_UP /
MPC_Z_VEL_MAX_DN next to the overall MPC_XY_VEL_MAX-like v_max; yaw uses its own limits and the
wrapped error e = wrap(psi_sp - psi) in (-pi, pi]). The smoother's states are v, a, j, s, so
p, v, a, j, s = p_d .. p_d^(4) are one chain of integrators: each is exactly the integral of the
next (the step is the exact discretisation with r held over dt, i.e. u piecewise linear).

Limits hold by construction: H4's impulse response h is >= 0 with unit integral, so
|v| = |h * u| <= max |u| <= v_max and |a| = |h * r| <= max |r| <= a_max, in continuous time,
from rest (per component too, so -v_up <= v_D <= v_dn). The higher derivatives are bounded too:
|jerk| <= a_max int |h'| = 0.448 lambda a_max
and |snap| <= a_max int |h''| = 0.375 lambda^2 a_max (int |h'| = 2 max h = 9 e^-3 lambda).

Gains from one bandwidth omega (rad/s): k_p = omega / 2.4 and lambda = 12 k_p = 5 omega put the
linear closed loop s (s + lambda)^4 + k_p lambda^4 at a well damped dominant pair (zeta 0.99)
near -omega; the braking law uses a_b = a_max / 2 to leave room for the smoother's lag (mean
delay 4 / lambda), which keeps the overshoot of a large step small.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import scipy.linalg

from glmav.frames import wrap_pi
from glmav.signals import Reference, Vec3

KP_PER_BANDWIDTH = 1.0 / 2.4
LAMBDA_PER_KP = 12.0
BRAKE_FRACTION = 0.5


class PrefilterState(NamedTuple):
    """Rows p, v, a, j, s, u (v command); columns N, E, D (m ...) and psi (rad ...)."""

    z: tuple[tuple[float, float, float, float], ...]


@functools.lru_cache(maxsize=32)
def _discretise(lam: float, dt: float) -> tuple[tuple[float, ...], ...]:
    """Exact ZOH discretisation of [p, v, a, j, s, u]' with input r = u': rows (Phi_i, Gamma_i)."""
    a = np.zeros((6, 6))
    a[0, 1] = a[1, 2] = a[2, 3] = a[3, 4] = 1.0
    a[4, :] = [0.0, -lam**4, -4.0 * lam**3, -6.0 * lam**2, -4.0 * lam, lam**4]
    aug = np.zeros((7, 7))
    aug[:6, :6] = a * dt
    aug[5, 6] = dt  # B = e_u
    e = scipy.linalg.expm(aug)
    return tuple(tuple(float(v) for v in row) for row in e[:6, :])


def _target_rate(err: list[float], k_p: float, v_max: float, a_brake: float) -> list[float]:
    """Position law: speed min(v_max, k_p |e|, sqrt(2 a_b |e|)) along e."""
    n = math.sqrt(sum(x * x for x in err))
    if n == 0.0:
        return [0.0] * len(err)
    g = min(v_max, k_p * n, math.sqrt(2.0 * a_brake * n)) / n
    return [g * x for x in err]


def _saturate(vec: list[float], limit: float) -> list[float]:
    n = math.sqrt(sum(x * x for x in vec))
    return [x * (limit / n) for x in vec] if n > limit else vec


def _clip_down(vec: list[float], up: float, down: float) -> list[float]:
    """The down (third) component clipped to [-up, down] (projection onto a slab)."""
    if len(vec) < 3:
        return vec
    return [vec[0], vec[1], min(max(vec[2], -up), down)]


def _rate_limited(u: list[float], target: list[float], dt: float, a_max: float,
                  v_max: float, up: float = math.inf, down: float = math.inf) -> list[float]:
    """Next command: step toward target at most a_max dt, then projected into |u| <= v_max and
    the vertical slab (projections onto convex sets holding u are non-expansive, so the step
    stays <= a_max dt)."""
    step = _saturate([(t - x) / dt for t, x in zip(target, u, strict=True)], a_max)
    return _clip_down(_saturate([x + dt * r for x, r in zip(u, step, strict=True)], v_max),
                      up, down)


@dataclass(frozen=True)
class Prefilter:
    """Saturated 5th-order reference model (see module doc); parameters in SI units."""

    max_speed_m_s: float
    max_accel_m_s2: float
    bandwidth_rad_s: float = 1.0
    max_yaw_rate_rad_s: float = 1.0
    max_yaw_accel_rad_s2: float = 2.0
    max_climb_m_s: float = math.inf  # upward speed limit (inf: only max_speed_m_s)
    max_descent_m_s: float = math.inf  # downward speed limit

    def __post_init__(self) -> None:
        for name in ("max_climb_m_s", "max_descent_m_s"):
            val = getattr(self, name)
            if not (val > 0.0):  # inf allowed
                raise ValueError(f"{name} must be > 0, got {val!r}")
        for name in ("max_speed_m_s", "max_accel_m_s2", "bandwidth_rad_s",
                     "max_yaw_rate_rad_s", "max_yaw_accel_rad_s2"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {val!r}")

    @property
    def k_p(self) -> float:
        return KP_PER_BANDWIDTH * self.bandwidth_rad_s

    @property
    def smoother_pole_rad_s(self) -> float:
        return LAMBDA_PER_KP * self.k_p

    def initial_state(self, p: Vec3, psi: float) -> PrefilterState:
        """At rest at p (NED, m) with yaw psi (rad)."""
        rows = [[float(p[0]), float(p[1]), float(p[2]), float(psi)]] + [[0.0] * 4] * 5
        return PrefilterState(tuple(tuple(r) for r in rows))

    def reference(self, state: PrefilterState) -> Reference:
        """The reference a state stands for (psi wrapped to (-pi, pi])."""
        z = state.z
        p = tuple((z[k][0], z[k][1], z[k][2]) for k in range(5))
        return Reference(p, (wrap_pi(z[0][3]), z[1][3], z[2][3]))

    def update(
        self,
        state: PrefilterState,
        setpoint_p: Vec3,
        setpoint_psi: float,
        dt: float,
        feedforward_v: Vec3 | None = None,
        feedforward_a: Vec3 | None = None,
    ) -> tuple[PrefilterState, Reference]:
        """Advance by dt (s, rounded to whole ns) toward the setpoint; returns the new state and
        its reference. Setpoint and feedforward are those received at the start of the step."""
        # whole nanoseconds: differences of float times jitter in their last bits, and the
        # exact discretisation is cached per dt
        dt = round(float(dt) * 1e9) * 1e-9
        if not dt > 0.0:
            raise ValueError(f"dt must be >= 1 ns, got {dt!r}")
        lam = self.smoother_pole_rad_s
        z = state.z
        # position channels: vector limits
        err = [float(setpoint_p[i]) - z[0][i] for i in range(3)]
        v_t = _target_rate(err, self.k_p, self.max_speed_m_s,
                           BRAKE_FRACTION * self.max_accel_m_s2)
        if feedforward_v is not None:
            v_t = [a + float(b) for a, b in zip(v_t, feedforward_v, strict=True)]
        if feedforward_a is not None:
            v_t = [a + 4.0 / lam * float(b) for a, b in zip(v_t, feedforward_a, strict=True)]
        up, down = self.max_climb_m_s, self.max_descent_m_s
        v_t = _clip_down(_saturate(v_t, self.max_speed_m_s), up, down)
        u = [z[5][0], z[5][1], z[5][2]]
        u_new = _rate_limited(u, v_t, dt, self.max_accel_m_s2, self.max_speed_m_s, up, down)
        # yaw channel: scalar limits on the wrapped error
        w_t = _target_rate([wrap_pi(float(setpoint_psi) - z[0][3])], self.k_p,
                           self.max_yaw_rate_rad_s, BRAKE_FRACTION * self.max_yaw_accel_rad_s2)
        w_new = _rate_limited([z[5][3]], w_t, dt, self.max_yaw_accel_rad_s2,
                              self.max_yaw_rate_rad_s)
        rate = [(a - b) / dt for a, b in zip(u_new + w_new, u + [z[5][3]], strict=True)]
        rows = _discretise(lam, dt)
        cols = []
        for (x0, x1, x2, x3, x4, x5), r in zip(zip(*z, strict=True), rate, strict=True):
            cols.append([f0 * x0 + f1 * x1 + f2 * x2 + f3 * x3 + f4 * x4 + f5 * x5 + g * r
                         for f0, f1, f2, f3, f4, f5, g in rows])
        z_new = tuple(zip(*cols, strict=True))
        new = PrefilterState(z_new)
        return new, self.reference(new)
