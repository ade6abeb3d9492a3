"""Recovery attitude controller: from any attitude (upside down, shaft horizontal) to hover.

The paper's law (autopilot.control.controller) is written in Euler ZYX angles: Q_eta and the
decoupling matrix C (Eq. 34-35, det C ~ 1 / cos theta) are singular at theta = +-90 deg, exactly
the attitude of a gun-launched vehicle at the peak of its shot. This law never uses Euler angles.
It is a cascade, in the spirit of tilt-prioritised quaternion control:

1. Velocity loop (braking and arrest of the descent): a_d = k_v (v_ref - v), horizontal part
   limited to ``a_h_max_m_s2``, vertical to [-a_up_max, a_down_max] (NED); the desired force
   F_d = m (a_d - g e3) gives the desired thrust axis b3_d = -F_d / |F_d| (body z points down the
   shaft; the rotors push along -b3).
2. Reduced attitude (the thrust axis first): the rotation taking the body z axis to b3_d,
   expressed in the body frame as axis n and angle a in [0, pi] (the vector part of the
   error quaternion q_e = [cos a/2, sin a/2 n]), well defined at every attitude; exactly upside
   down (a = pi, n undefined) n is the direction of the current roll/pitch rate, or body y if the
   vehicle is not turning. Rate demand along n from a square-root profile: omega_d = k a near
   the target and sqrt(2 alpha_b a) far from it (braking at ``alpha_brake_rad_s2``, below the
   angular acceleration the thrust floor affords, so it stops without overshoot), at most
   ``rate_max_rad_s``. Yaw: r_d = 0 (the shaft spin is damped), or a heading hold faded in as the
   vehicle comes upright when the reference gives one.
3. Rate loop: tau = J k_omega (omega_d - omega) + omega x J omega (feedback linearisation of
   Euler's equation, nominal J).
4. Thrust: T_z = F_d . b3 (only the component along the current shaft; Lee-style), never weaker
   than ``thrust_floor_ratio`` m g (the swashplate moments scale with the lower rotor's Omega2^2:
   without thrust there is no roll/pitch authority), never stronger than the ramp
   T_floor + (T_max - T_floor) min(1, (t - t_start) / ramp_time_s) (rotor-speed ramp from
   the start of the recovery).
5. Moment limit that keeps yaw (:meth:`RecoveryController.feasible_moments`), then
   autopilot.control.allocation.Allocator (exact), so the actuator limits hold: thrust first,
   then roll/pitch, then yaw. Without the limit, a large roll/pitch demand makes the allocation
   give all the thrust to the lower rotor and the unbalanced rotor torque spins the body up
   about its small Jzz without bound.

Pure: :meth:`RecoveryController.update` ``(state, measurement, reference) -> (state, output)``,
plain floats, no numpy, no clock. The measurement carries a quaternion (HIL_STATE_QUATERNION or
the estimator), never Euler angles (:func:`measurement_from_euler` for tests and callers that
only have them, away from theta = +-90 deg). :func:`authority` states the torque and thrust
margins of a vehicle (paper Table 1 + the actuator limits of glmav.params) that bound what any
recovery can do; docs/launch.md lists them for the default vehicle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from autopilot.control.allocation import Allocator, Saturation
from glmav import frames
from glmav.config import require_positive
from glmav.params import VehicleParams
from glmav.signals import ActuatorCommand, Measurement, Vec3

__all__ = [
    "Authority", "RecoveryController", "RecoveryGains", "RecoveryMeasurement", "RecoveryOutput",
    "RecoveryReference", "RecoveryState", "authority", "measurement_from_euler", "rate_profile",
    "stabilised", "tilt_error", "STABLE_TILT_MAX_RAD", "STABLE_SPEED_MAX_M_S",
    "STABLE_RATE_MAX_RAD_S",
]

# "stabilised" (recovered): the shaft within 5 deg of vertical, |v| and |omega| below 0.5
STABLE_TILT_MAX_RAD = math.radians(5.0)
STABLE_SPEED_MAX_M_S = 0.5
STABLE_RATE_MAX_RAD_S = 0.5


class RecoveryMeasurement(NamedTuple):
    """What the recovery law needs, attitude as a quaternion (body FRD -> NED, w first)."""

    t_s: float
    p_ned_m: Vec3
    v_ned_m_s: Vec3
    q_wxyz: tuple[float, float, float, float]
    omega_frd_rad_s: Vec3


class RecoveryReference(NamedTuple):
    """Velocity to reach (NED; zeros: stop) and an optional heading (None: only damp yaw)."""

    v_ned_m_s: Vec3 = (0.0, 0.0, 0.0)
    psi_rad: float | None = None


class RecoveryState(NamedTuple):
    t_start_s: float  # start of the recovery: origin of the rotor-speed ramp


class RecoveryOutput(NamedTuple):
    command: ActuatorCommand
    t_z_N: float  # allocated thrust (< 0 is up)
    tau_Nm: Vec3  # demanded moments (L, M, N)
    tau_achieved_Nm: Vec3  # moments of the allocated command (forward map)
    tilt_error_rad: float  # angle between the shaft and the desired thrust axis
    omega_d_rad_s: Vec3  # rate demand
    saturation: Saturation


@dataclass(frozen=True)
class RecoveryGains:
    """Gains and limits of the recovery law (module doc); defaults tuned on Table 1."""

    k_v_per_s: float = 1.5
    a_h_max_m_s2: float = 8.0
    a_up_max_m_s2: float = 15.0
    a_down_max_m_s2: float = 4.0  # < g: the desired force always points up
    k_att_per_s: float = 10.0
    alpha_brake_rad_s2: float = 10.0
    rate_max_rad_s: float = 8.0
    k_yaw_per_s: float = 2.0
    k_omega_per_s: float = 40.0
    thrust_floor_ratio: float = 0.7
    ramp_time_s: float = 0.3
    yaw_share: float = 0.7  # W2 kept >= this share of its yaw-balanced value (roll authority)
    lateral_margin: float = 0.9  # share of the roll/pitch moment the lower rotor affords

    def validate(self, g: float) -> None:
        require_positive(self, "k_v_per_s", "a_h_max_m_s2", "a_up_max_m_s2", "k_att_per_s",
                         "alpha_brake_rad_s2", "rate_max_rad_s", "k_yaw_per_s",
                         "k_omega_per_s", "thrust_floor_ratio", "ramp_time_s")
        for name in ("yaw_share", "lateral_margin"):
            if not 0.0 < getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must lie in (0, 1], got {getattr(self, name)!r}")
        if not 0.0 <= self.a_down_max_m_s2 < g:
            raise ValueError(f"a_down_max_m_s2 must lie in [0, g = {g}), "
                             f"got {self.a_down_max_m_s2!r}")


class Authority(NamedTuple):
    """Torque and thrust margins of a vehicle (:func:`authority`)."""

    weight_N: float
    thrust_max_N: float  # both rotors at their maximum, swashplate centred
    thrust_to_weight: float
    roll_pitch_torque_at_hover_Nm: float  # d |beta| Omega2_hover^2 sin(delta_max)
    roll_pitch_torque_max_Nm: float  # the same at Omega2_max
    roll_pitch_accel_at_hover_rad_s2: float  # / max(Jxx, Jyy)
    yaw_torque_range_at_hover_Nm: tuple[float, float]  # N along the hover thrust line in the box
    flip_90_deg_at_hover_s: float  # rest to rest, bang-bang at the hover torque


def authority(p: VehicleParams) -> Authority:
    """Table 1 + actuator limits -> what a recovery can do at most (torques from Eq. 10)."""
    s, a, b = p.sigma_efficiency, p.alpha_N_s2_per_rad2, p.beta_N_s2_per_rad2
    g1, g2, d = p.gamma1_Nm_s2_per_rad2, p.gamma2_Nm_s2_per_rad2, p.rotor2_offset_d_m
    w1max, w2max = p.omega1_max_rad_s ** 2, p.omega2_max_rad_s ** 2
    w1min, w2min = p.omega1_min_rad_s ** 2, p.omega2_min_rad_s ** 2
    tmax = -(s * a * w1max + s * b * w2max)
    _, o2 = p.hover_omegas()
    sd = math.sin(p.delta_max_rad)
    lm_hover = d * abs(b) * o2 * o2 * sd
    lm_max = d * abs(b) * w2max * sd
    alpha = lm_hover / max(p.jxx_kg_m2, p.jyy_kg_m2)
    # hover thrust line s a W1 + s b W2 = -m g: W1 = c0 + c1 W2 inside the box, N at its ends
    c0, c1 = -p.weight_N / (s * a), -b / a
    w2a = max(w2min, (w1max - c0) / c1)
    w2b = min(w2max, (w1min - c0) / c1)
    ns = [g1 * (c0 + c1 * w2) + g2 * w2 for w2 in (w2a, w2b)]
    return Authority(p.weight_N, tmax, tmax / p.weight_N, lm_hover, lm_max, alpha,
                     (min(ns), max(ns)), 2.0 * math.sqrt(0.5 * math.pi / alpha))


def measurement_from_euler(m: Measurement) -> RecoveryMeasurement:
    """A :class:`RecoveryMeasurement` of an Euler-angle measurement (lossy near theta = +-90)."""
    return RecoveryMeasurement(m.t_s, m.p_ned_m, m.v_ned_m_s, frames.quat_from_euler(m.eta_rad),
                               m.omega_frd_rad_s)


def tilt_error(rot: tuple[float, ...], b3_d: Vec3, omega: Vec3) -> tuple[float, Vec3]:
    """(angle, unit axis in FRD) of the rotation taking body z to ``b3_d`` (NED unit vector):
    the reduced-attitude error, defined at every attitude (module doc, step 2)."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot
    dx = r00 * b3_d[0] + r10 * b3_d[1] + r20 * b3_d[2]  # R^T b3_d
    dy = r01 * b3_d[0] + r11 * b3_d[1] + r21 * b3_d[2]
    dz = r02 * b3_d[0] + r12 * b3_d[1] + r22 * b3_d[2]
    sn = math.sqrt(dx * dx + dy * dy)  # |e3 x d|, e3 x d = (-dy, dx, 0)
    angle = math.atan2(sn, dz)
    if sn > 1e-9:
        return angle, (-dy / sn, dx / sn, 0.0)
    wn = math.sqrt(omega[0] * omega[0] + omega[1] * omega[1])
    if dz < 0.0 and wn > 1e-3:  # upside down: keep turning the way the vehicle already turns
        return angle, (omega[0] / wn, omega[1] / wn, 0.0)
    return angle, (0.0, 1.0, 0.0)


def rate_profile(angle: float, k: float, alpha: float, rate_max: float) -> float:
    """Square-root rate demand: k a for a <= alpha / k^2, else sqrt(2 alpha (a - alpha / (2 k^2)))
    (continuous with its slope; stops from any angle at deceleration alpha), <= rate_max."""
    a0 = alpha / (k * k)
    w = k * angle if angle <= a0 else math.sqrt(2.0 * alpha * (angle - 0.5 * a0))
    return w if w < rate_max else rate_max


def stabilised(m: RecoveryMeasurement, tilt_max_rad: float = STABLE_TILT_MAX_RAD,
               speed_max_m_s: float = STABLE_SPEED_MAX_M_S,
               rate_max_rad_s: float = STABLE_RATE_MAX_RAD_S) -> bool:
    """Recovered: shaft within ``tilt_max_rad`` of vertical, speed and body rate below bounds."""
    w, x, y, z = m.q_wxyz
    n2 = w * w + x * x + y * y + z * z
    cos_tilt = 1.0 - 2.0 * (x * x + y * y) / n2  # R_22
    v, om = m.v_ned_m_s, m.omega_frd_rad_s
    return (cos_tilt >= math.cos(tilt_max_rad)
            and v[0] * v[0] + v[1] * v[1] + v[2] * v[2] <= speed_max_m_s * speed_max_m_s
            and om[0] * om[0] + om[1] * om[1] + om[2] * om[2] <= rate_max_rad_s * rate_max_rad_s)


class RecoveryController:
    """The recovery law with the vehicle's allocation (module doc). ``params`` is the NOMINAL
    vehicle; the controller runs at the caller's rate (it integrates nothing)."""

    def __init__(self, params: VehicleParams, gains: RecoveryGains | None = None) -> None:
        g = RecoveryGains() if gains is None else gains
        g.validate(params.gravity_m_s2)
        self.params, self.gains = params, g
        self.allocator = Allocator(params, "exact")
        self._m, self._g = params.mass_kg, params.gravity_m_s2
        self._j = (params.jxx_kg_m2, params.jyy_kg_m2, params.jzz_kg_m2)
        self._t_max = -self.allocator.thrust_range()[0]
        self._t_floor = g.thrust_floor_ratio * params.weight_N
        self._sab = (params.sigma_efficiency, params.alpha_N_s2_per_rad2,
                     params.beta_N_s2_per_rad2)
        self._g12 = (params.gamma1_Nm_s2_per_rad2, params.gamma2_Nm_s2_per_rad2)
        self._w1lo, self._w1hi = params.omega1_min_rad_s ** 2, params.omega1_max_rad_s ** 2
        self._w2lo, self._w2hi = params.omega2_min_rad_s ** 2, params.omega2_max_rad_s ** 2
        self._lm_per_w2 = (params.rotor2_offset_d_m * abs(params.beta_N_s2_per_rad2)
                           * math.sin(params.delta_max_rad))
        if self._t_floor >= self._t_max:
            raise ValueError("thrust_floor_ratio leaves no thrust range below the maximum")

    def feasible_moments(self, tz: float, tau: Vec3) -> Vec3:
        """``tau`` made feasible at thrust ``tz`` without giving up yaw (module doc, step 5).

        On the thrust line the lower rotor's W2 = Omega2^2 is linear in N (ERRATA Eq. 14), and
        the roll/pitch moment it affords is d |beta| W2 sin(delta_max). N is clipped to the
        range that keeps both rotors in their box and W2 at least ``yaw_share`` of its
        yaw-balanced value; then (L, M) is scaled, direction kept, to ``lateral_margin`` of
        what that W2 affords. Without this the allocation (roll/pitch before yaw) would run
        the upper rotor down to give the lower one all the thrust, and the unbalanced rotor
        torque spins the body up about its small Jzz."""
        g = self.gains
        s, a, b = self._sab
        g1, g2 = self._g12
        det = s * (a * g2 - b * g1)
        # W2 = c2 + k2 N, W1 = c1 + k1 N (small-angle inverse, k = 1)
        c2, k2 = -g1 * tz / det, s * a / det
        c1, k1 = g2 * tz / det, -s * b / det
        lo, hi = -math.inf, math.inf
        for c, kk, wlo, whi in ((c1, k1, self._w1lo, self._w1hi),
                                (c2, k2, max(self._w2lo, g.yaw_share * c2), self._w2hi)):
            n_a, n_b = (wlo - c) / kk, (whi - c) / kk
            if n_a > n_b:
                n_a, n_b = n_b, n_a
            lo, hi = max(lo, n_a), min(hi, n_b)
        en = tau[2]
        if lo <= hi:
            en = lo if en < lo else (hi if en > hi else en)
        w2 = c2 + k2 * en
        cap = g.lateral_margin * self._lm_per_w2 * (w2 if w2 > 0.0 else 0.0)
        el, em = tau[0], tau[1]
        lm = math.sqrt(el * el + em * em)
        if lm > cap:
            f = cap / lm
            el, em = el * f, em * f
        return el, em, en

    def initial_state(self, measurement: RecoveryMeasurement) -> RecoveryState:
        """The recovery starts now: the rotor-speed ramp begins at the measurement's time."""
        return RecoveryState(measurement.t_s)

    def update(self, state: RecoveryState, measurement: RecoveryMeasurement,
               reference: RecoveryReference) -> tuple[RecoveryState, RecoveryOutput]:
        g = self.gains
        m, grav = self._m, self._g
        jx, jy, jz = self._j
        rot = frames.quat_rotation_rows(*measurement.q_wxyz)
        v, om = measurement.v_ned_m_s, measurement.omega_frd_rad_s
        vr = reference.v_ned_m_s
        # 1. velocity loop -> desired force and thrust axis
        ax, ay, az = (g.k_v_per_s * (vr[0] - v[0]), g.k_v_per_s * (vr[1] - v[1]),
                      g.k_v_per_s * (vr[2] - v[2]))
        ah = math.sqrt(ax * ax + ay * ay)
        if ah > g.a_h_max_m_s2:
            ax, ay = ax * g.a_h_max_m_s2 / ah, ay * g.a_h_max_m_s2 / ah
        az = -g.a_up_max_m_s2 if az < -g.a_up_max_m_s2 else min(az, g.a_down_max_m_s2)
        fx, fy, fz = m * ax, m * ay, m * (az - grav)
        fn = math.sqrt(fx * fx + fy * fy + fz * fz)
        b3d = (-fx / fn, -fy / fn, -fz / fn)
        # 2. reduced attitude -> rate demand
        angle, n = tilt_error(rot, b3d, om)
        wd = rate_profile(angle, g.k_att_per_s, g.alpha_brake_rad_s2, g.rate_max_rad_s)
        rd = 0.0
        if reference.psi_rad is not None:
            upright = rot[8]  # cos of the tilt: fade the heading hold in near upright
            if upright > 0.5:
                psi = math.atan2(rot[3], rot[0])
                rd = g.k_yaw_per_s * frames.wrap_pi(reference.psi_rad - psi) * (2.0 * upright - 1.0)
                rd = max(-g.rate_max_rad_s, min(g.rate_max_rad_s, rd))
        omd = (wd * n[0], wd * n[1], rd)
        # 3. rate loop with the gyroscopic term
        k = g.k_omega_per_s
        p, q, r = om
        tau = (jx * k * (omd[0] - p) + (jz - jy) * q * r,
               jy * k * (omd[1] - q) + (jx - jz) * r * p,
               jz * k * (omd[2] - r) + (jy - jx) * p * q)
        # 4. thrust along the current shaft, floor and ramp
        tz = fx * rot[2] + fy * rot[5] + fz * rot[8]
        ramp = (measurement.t_s - state.t_start_s) / g.ramp_time_s
        ramp = 0.0 if ramp < 0.0 else (1.0 if ramp > 1.0 else ramp)
        t_lim = self._t_floor + (self._t_max - self._t_floor) * ramp
        tz = -self._t_floor if tz > -self._t_floor else (-t_lim if tz < -t_lim else tz)
        # 5. keep the request feasible with yaw held, then allocate with the limits
        tau = self.feasible_moments(tz, tau)
        alloc = self.allocator.allocate(tz, tau[0], tau[1], tau[2])
        ach = alloc.achieved
        out = RecoveryOutput(alloc.command, ach[0], tau, (ach[1], ach[2], ach[3]), angle, omd,
                             alloc.saturation)
        return state, out
