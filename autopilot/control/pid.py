"""Cascaded PID, the practitioners' baseline: PX4's mc_pos_control / mc_att_control structure.

A reconstruction of the structure (not PX4's code): position P -> velocity PID -> acceleration
and thrust vector -> attitude P -> body-rate PID, with feed-forward of the reference velocity,
acceleration and yaw rate, and the integrators as the only disturbance rejection. Frames: NED /
FRD / Euler ZYX; plain floats in the update. See docs/baselines.md.

- position P:  v_sp = p_d' + K_p (p_d - p), |v_sp - p_d'| <= v_max per axis;
- velocity PID: a_sp = p_d'' + K_vp e_v + K_vi int(e_v) - K_vd a_f, e_v = v_sp - v, with a_f
  the measured acceleration (finite difference of v through a first-order low-pass at f_d), the
  integrator clamped to |int| <= ``velint_max_m_s2`` / K_vi and frozen while the thrust is limited
  (PX4's anti-windup), and held at zero from the start until the vehicle first comes within
  ``velint_engage_m`` of the reference, for at most ``velint_hold_s`` (PX4 keeps its integrators
  reset until the take-off is done: the initial convergence does not wind them);
- drag feed-forward (``drag_feedforward``): a_sp also cancels the nominal still-air body drag at
  the reference velocity (:func:`autopilot.control.se3.still_air_drag_ned`, Eq. 6-7);
- thrust vector and attitude setpoint as the hierarchical loops
  (:func:`autopilot.control.hierarchical.thrust_vector`, ``attitude_from_axis``);
- attitude P:  w_sp = W(eta) (K_att (eta_d - eta) + (0, 0, psi_d')), clamped to w_max;
- rate PID:    tau = J (K_rp e_w + K_ri int(e_w) - K_rd w'_f), e_w = w_sp - w, the same
  low-passed derivative of the measured rate, integrator clamped to ``rint_max_rad_s2``.

The rate loop's output is scaled by the nominal inertia J (PX4 normalises it instead); no
gyroscopic or disturbance compensation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Literal, NamedTuple

import numpy as np

from autopilot.control.allocation import Allocator, Saturation
from autopilot.control.controller import ControllerOutput
from autopilot.control.flatness import flat_state
from autopilot.control.hierarchical import (
    attitude_from_axis,
    body_rates_from_euler_rates,
    thrust_vector,
)
from autopilot.control.se3 import still_air_drag_ned
from glmav import jit
from glmav.config import load_dataclass, require_nonnegative, require_positive
from glmav.frames import rotation_rows, wrap_pi
from glmav.params import VehicleParams
from glmav.signals import ActuatorCommand, Measurement, Reference, Vec3

__all__ = ["PidGains", "PidLaw", "PidState", "load_pid_gains"]

_ZERO3 = (0.0, 0.0, 0.0)
_tuple_new = tuple.__new__


@dataclass(frozen=True)
class PidGains:
    """Cascaded PID gains (PX4 parameter in the comment); units in the names."""

    pos_p_per_s: float  # MPC_XY_P / MPC_Z_P
    vel_max_m_s: float  # MPC_XY_VEL_MAX (relative to the reference velocity)
    vel_p_per_s: float  # MPC_XY_VEL_P_ACC
    vel_i_per_s2: float  # MPC_XY_VEL_I_ACC
    vel_d: float  # MPC_XY_VEL_D_ACC (dimensionless: s^-1 x s)
    velint_max_m_s2: float  # limit of K_vi int(e_v)
    velint_engage_m: float  # the velocity integrator engages once |p_d - p| <= this ...
    velint_hold_s: float  # ... or after this long (0: integrate from the start, PX4's plain form)
    att_p_per_s: float  # MC_ROLL_P / MC_PITCH_P
    yaw_p_per_s: float  # MC_YAW_P
    rate_max_rad_s: float  # MC_ROLLRATE_MAX (roll/pitch)
    yrate_max_rad_s: float  # MC_YAWRATE_MAX
    rate_p_per_s: float  # MC_ROLLRATE_P (physical: per s)
    rate_i_per_s2: float  # MC_ROLLRATE_I
    rate_d: float  # MC_ROLLRATE_D
    yawrate_p_per_s: float  # MC_YAWRATE_P
    yawrate_i_per_s2: float  # MC_YAWRATE_I
    rint_max_rad_s2: float  # limit of K_ri int(e_w)
    dterm_cutoff_hz: float  # low-pass of the D terms' measured derivative
    tiltmax_rad: float  # MPC_TILTMAX_AIR
    thrust_min_ratio: float  # -f_z >= this m g
    allocation: Literal["exact", "small_angle"]
    rate_hz: float
    # "flatness": reference-derived attitude rate and angular acceleration feed-forward
    # (autopilot.control.flatness), D terms on the error's derivative; "none": PX4's plain form
    feedforward: Literal["flatness", "none"]
    # the nominal still-air drag at the reference velocity, cancelled in a_sp (Eq. 6-7)
    drag_feedforward: bool

    def validate(self) -> None:
        require_positive(self, "pos_p_per_s", "vel_max_m_s", "vel_p_per_s", "att_p_per_s",
                         "yaw_p_per_s", "rate_max_rad_s", "yrate_max_rad_s", "rate_p_per_s",
                         "yawrate_p_per_s", "dterm_cutoff_hz", "tiltmax_rad", "thrust_min_ratio",
                         "rate_hz")
        require_nonnegative(self, "vel_i_per_s2", "vel_d", "velint_max_m_s2", "velint_engage_m",
                            "velint_hold_s", "rate_i_per_s2", "rate_d", "yawrate_i_per_s2",
                            "rint_max_rad_s2")
        if not self.tiltmax_rad < 1.5707963267948966:
            raise ValueError("key 'tiltmax_rad': must be < pi/2")
        if not self.thrust_min_ratio < 1.0:
            raise ValueError("key 'thrust_min_ratio': must be < 1")
        if not self.dterm_cutoff_hz < 0.5 * self.rate_hz:
            raise ValueError("key 'dterm_cutoff_hz': must be below half the control rate")


class PidState(NamedTuple):
    """Integrators (already multiplied by their gains) and the D-term filters."""

    vel_int: Vec3  # K_vi int(e_v), m/s^2
    rate_int: Vec3  # K_ri int(e_w), rad/s^2
    v_prev: Vec3  # last measured velocity (with feed-forward: v - p_d')
    acc_f: Vec3  # low-passed d v_prev / dt
    w_prev: Vec3  # last measured body rate (with feed-forward: w - w_d)
    dw_f: Vec3  # low-passed d w_prev / dt
    hold_s: float = 0.0  # how much longer the velocity integrator is held (0: engaged for good)


def _clamp(x: float, lim: float) -> float:
    return lim if x > lim else (-lim if x < -lim else x)


def _engages(p: Vec3, pd: Vec3, g: PidGains) -> bool:
    """|p_d - p| <= velint_engage_m: the vehicle has reached its reference."""
    e0, e1, e2 = pd[0] - p[0], pd[1] - p[1], pd[2] - p[2]
    return e0 * e0 + e1 * e1 + e2 * e2 <= g.velint_engage_m * g.velint_engage_m


class PidLaw:
    """The cascaded PID as a :class:`autopilot.control.contract.ControlLaw`."""

    def __init__(self, name: str, vehicle: VehicleParams, gains: PidGains,
                 rate_hz: float | None = None, kernel: str = "auto") -> None:
        self.name = name
        self.rate_hz = gains.rate_hz if rate_hz is None else float(rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.params, self.gains = vehicle, gains
        self._m, self._g = vehicle.mass_kg, vehicle.gravity_m_s2
        self._j = (vehicle.jxx_kg_m2, vehicle.jyy_kg_m2, vehicle.jzz_kg_m2)
        self._fz_min = gains.thrust_min_ratio * vehicle.weight_N
        # first-order low-pass, exact for a held input: y+ = y + a (x - y)
        self._lp = 1.0 - math.exp(-2.0 * math.pi * gains.dterm_cutoff_hz * self.dt)
        self.allocator = Allocator(vehicle, gains.allocation)
        why_not = None if gains.allocation == "exact" else \
            "the compiled PID has the exact allocation only"
        #: the form :meth:`update` runs, 'compiled' or 'reference' (glmav.jit.choose)
        self.kernel_form = jit.choose(kernel, why_not=why_not)
        self._rows: tuple[np.ndarray, np.ndarray] | None = None
        self._step = None
        if self.kernel_form == "compiled":
            self._step = self.kernel.update
            self._rows = self.kernel_rows()

    @property
    def kernel(self) -> ModuleType:
        """The compiled form's module (autopilot.control.batch_law.CompiledLaw); raises
        NoBatchForm for a preset it does not cover (the small-angle allocation)."""
        if self.gains.allocation != "exact":
            from autopilot.control.batch_law import NoBatchForm
            raise NoBatchForm(f"{self.name}: the compiled PID has the exact allocation only")
        from autopilot.control import pid_kernel  # numba: imported only when wanted
        return pid_kernel

    def kernel_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """(vehicle row, gains row) of :mod:`autopilot.control.pid_kernel`: the floats this
        law's update uses (the drag constants as ``se3.still_air_drag_ned`` computes them)."""
        from autopilot.control import controller_kernel
        k, g, vp = self.kernel, self.gains, self.params
        hr = 0.5 * vp.air_density_kg_m3
        vr = 0.0
        if vp.downwash_model == "momentum":
            vr = (abs(vp.weight_N) / (2.0 * vp.air_density_kg_m3 * vp.rotor_disc_area_sprop_m2)
                  ) ** 0.5
        extra = [self._fz_min, hr * vp.cylinder_area_sc_m2 * vp.cx_drag,
                 hr * vp.cylinder_area_sc_m2 * vp.cy_drag,
                 hr * vp.half_sphere_area_ss_m2 * vp.cz_drag, vr]
        veh = np.concatenate([controller_kernel.vehicle_row(self.allocator, self._m, self._g,
                                                            self._j, 0.0),
                              np.array(extra, dtype=np.float64)])
        gk = np.array([g.pos_p_per_s, g.vel_p_per_s, g.vel_d, g.vel_max_m_s, g.velint_max_m_s2,
                       g.vel_i_per_s2, g.velint_engage_m, g.att_p_per_s, g.yaw_p_per_s,
                       g.rate_max_rad_s, g.yrate_max_rad_s, g.rate_p_per_s, g.rate_d,
                       g.yawrate_p_per_s, g.rint_max_rad_s2, g.rate_i_per_s2,
                       g.yawrate_i_per_s2, self._lp, self.dt, g.tiltmax_rad,
                       float(g.feedforward == "flatness"), float(g.drag_feedforward)],
                      dtype=np.float64)
        assert veh.shape == (k.NV,) and gk.shape == (len(k.GAIN_FIELDS),)
        return veh, gk

    def state_vector(self, state: PidState) -> tuple[float, ...]:
        """``state`` flattened (pid_kernel.STATE_FIELDS)."""
        return (*state.vel_int, *state.rate_int, *state.v_prev, *state.acc_f, *state.w_prev,
                *state.dw_f, state.hold_s)

    def initial_state(self, measurement: Measurement, reference: Reference) -> PidState:
        """Integrators empty, derivative filters at rest at the measured v (relative to p_d'
        with feed-forward) and w; the velocity integrator held unless the vehicle starts within
        ``velint_engage_m`` of the reference."""
        v = measurement.v_ned_m_s
        if self.gains.feedforward == "flatness":
            pd1 = reference.p[1]
            v = (v[0] - pd1[0], v[1] - pd1[1], v[2] - pd1[2])
        hold = self.gains.velint_hold_s
        if hold > 0.0 and _engages(measurement.p_ned_m, reference.p[0], self.gains):
            hold = 0.0
        return PidState(_ZERO3, _ZERO3, v, _ZERO3, measurement.omega_frd_rad_s, _ZERO3, hold)

    def update(self, state: PidState, measurement: Measurement, reference: Reference
               ) -> tuple[PidState, ControllerOutput]:
        """One control period: :meth:`update_reference`'s result, computed by the compiled kernel
        when :attr:`kernel_form` is ``'compiled'`` (the same floats; where the Python code
        raises, it is run and raises)."""
        step = self._step
        if step is None:
            return self.update_reference(state, measurement, reference)
        m = measurement
        veh, gk = self._rows
        try:
            res = step(m.p_ned_m, m.v_ned_m_s, m.eta_rad, m.omega_frd_rad_s,
                       self.state_vector(state), reference.p, reference.psi, veh, gk)
        except ZeroDivisionError:
            res = None
        if res is None or not res[0]:
            return self.update_reference(state, measurement, reference)
        _, cmd, ach, sat, tau, ev, ewz, vi, ri, vr, af, wr, dwf, hold = res
        return (_tuple_new(PidState, (vi, ri, vr, af, wr, dwf, hold)),
                _tuple_new(ControllerOutput, (
                    _tuple_new(ActuatorCommand, cmd), ach[0], 0.0, tau, ach[1:], ev, ewz,
                    _ZERO3, _ZERO3, vi, ri[2], _tuple_new(Saturation, sat), False)))

    def update_reference(self, state: PidState, measurement: Measurement, reference: Reference
                         ) -> tuple[PidState, ControllerOutput]:
        """The update in Python (the reference of the compiled kernel)."""
        g, dt, lp = self.gains, self.dt, self._lp
        p, v = measurement.p_ned_m, measurement.v_ned_m_s
        eta, w = measurement.eta_rad, measurement.omega_frd_rad_s
        pd0, pd1, pd2 = reference.p[0], reference.p[1], reference.p[2]
        inv_dt = 1.0 / dt
        flat = g.feedforward == "flatness"
        # measured acceleration, low-passed (D term on the measurement, not on the error); with
        # feed-forward that of v - p_d' (the reference is smooth: the same noise, no filter lag
        # on the reference's own acceleration)
        vp, af = state.v_prev, state.acc_f
        vr = (v[0] - pd1[0], v[1] - pd1[1], v[2] - pd1[2]) if flat else v
        acc_f = tuple(af[i] + lp * ((vr[i] - vp[i]) * inv_dt - af[i]) for i in range(3))
        kp, kvp, kvd, vmax = g.pos_p_per_s, g.vel_p_per_s, g.vel_d, g.vel_max_m_s
        ev = tuple(pd1[i] + _clamp(kp * (pd0[i] - p[i]), vmax) - v[i] for i in range(3))
        vi = state.vel_int
        if g.drag_feedforward:
            dr = still_air_drag_ned(rotation_rows(eta[0], eta[1], eta[2]), pd1,
                                    self.params.weight_N, self.params)
            m = self._m
            a_sp = tuple(pd2[i] + kvp * ev[i] + vi[i] - kvd * acc_f[i] - dr[i] / m
                         for i in range(3))
        else:
            a_sp = tuple(pd2[i] + kvp * ev[i] + vi[i] - kvd * acc_f[i] for i in range(3))
        tz, b3, limited = thrust_vector(a_sp, self._m, self._g, g.tiltmax_rad, self._fz_min)
        psi_ref = reference.psi
        phi_d, theta_d = attitude_from_axis(b3, psi_ref[0])
        deta_d, dw_d = (0.0, 0.0, psi_ref[1]), _ZERO3
        if flat and not limited:  # the limited thrust vector has no known derivatives
            fs = flat_state(a_sp, reference.p[3], reference.p[4], psi_ref, self._m, self._g)
            deta_d, dw_d = fs.eta_dot_rad_s, fs.omega_dot_frd_rad_s2
        ka, ky = g.att_p_per_s, g.yaw_p_per_s
        w_sp = body_rates_from_euler_rates(
            eta, (ka * (phi_d - eta[0]) + deta_d[0], ka * (theta_d - eta[1]) + deta_d[1],
                  ky * wrap_pi(psi_ref[0] - eta[2]) + deta_d[2]))
        rmax, ymax = g.rate_max_rad_s, g.yrate_max_rad_s
        w_sp = (_clamp(w_sp[0], rmax), _clamp(w_sp[1], rmax), _clamp(w_sp[2], ymax))
        wp, dwf = state.w_prev, state.dw_f
        w_d = fs.omega_frd_rad_s if flat and not limited else _ZERO3
        wr = (w[0] - w_d[0], w[1] - w_d[1], w[2] - w_d[2])
        dw_f = tuple(dwf[i] + lp * ((wr[i] - wp[i]) * inv_dt - dwf[i]) for i in range(3))
        ew = (w_sp[0] - w[0], w_sp[1] - w[1], w_sp[2] - w[2])
        ri = state.rate_int
        jx, jy, jz = self._j
        rp, rd, yp = g.rate_p_per_s, g.rate_d, g.yawrate_p_per_s
        # w'_d: the angular acceleration fed forward (0 without feed-forward)
        tau = (jx * (rp * ew[0] + ri[0] - rd * dw_f[0] + dw_d[0]),
               jy * (rp * ew[1] + ri[1] - rd * dw_f[1] + dw_d[1]),
               jz * (yp * ew[2] + ri[2] + dw_d[2]))
        alloc = self.allocator.allocate(tz, tau[0], tau[1], tau[2])
        sat = alloc.saturation
        # integrators (anti-windup: clamp, and freeze while the limits are active; the velocity
        # integrator also while held at the start)
        hold = state.hold_s
        if hold > 0.0:
            hold = 0.0 if _engages(p, pd0, g) else hold - dt
        if limited or sat.thrust or hold > 0.0:
            vel_int = vi
        else:
            vlim, kvi = g.velint_max_m_s2, g.vel_i_per_s2
            vel_int = tuple(_clamp(vi[i] + kvi * ev[i] * dt, vlim) for i in range(3))
        if sat.delta or sat.yaw:
            rate_int = ri
        else:
            rlim, kri, kyi = g.rint_max_rad_s2, g.rate_i_per_s2, g.yawrate_i_per_s2
            rate_int = (_clamp(ri[0] + kri * ew[0] * dt, rlim),
                        _clamp(ri[1] + kri * ew[1] * dt, rlim),
                        _clamp(ri[2] + kyi * ew[2] * dt, rlim))
        new = PidState(vel_int, rate_int, vr, acc_f, wr, dw_f, hold)
        tz_a, el, em, en = alloc.achieved
        out = ControllerOutput(alloc.command, tz_a, 0.0, tau, (el, em, en), ev, ew[2], _ZERO3,
                               _ZERO3, vel_int, rate_int[2], sat, False)
        return new, out


def load_pid_gains(path: str | Path) -> PidGains:
    """A PID preset, loaded strictly."""
    return load_dataclass(PidGains, path)
