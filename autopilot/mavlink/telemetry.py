"""Periodic telemetry: the snapshot the server fills, stream rates, and the message encoders.

Streams and PX4-like default rates (Hz; MAV_CMD_SET_MESSAGE_INTERVAL changes them):
HEARTBEAT 1, SYS_STATUS 1, EXTENDED_SYS_STATE 5, ATTITUDE 50, ATTITUDE_QUATERNION 50,
LOCAL_POSITION_NED 50, GLOBAL_POSITION_INT 30, POSITION_TARGET_LOCAL_NED 50 (the reference p_d,
psi_d), ACTUATOR_OUTPUT_STATUS 50 (active = 4: Omega1, Omega2 rad/s, delta_cx, delta_cy rad, as
gcs_tools.logs.review expects), NAMED_VALUE_FLOAT 10 (each time all of: TZ (N), SAT (1.0 when the
allocation saturated), RPX/RPY/RPZ (filtered error r_p), RPSI, PHX/PHY/PHZ (observer Phi_p),
PHPSI, D2X/D2Y/D2Z (observer delta_p2)), NAMED_VALUE_INT 1 (SIG_REJ, BAD_MSG, SP_DROP counters),
MISSION_CURRENT 1, HOME_POSITION 0.2.

Wire units: MAVLink's scaled integers (degE7, mm, cm/s, cdeg) are produced only in the
``wire_*`` helpers here (the GCS layer's one conversion point; glmav.mav has no GCS-side
conversions yet). The boot clock is the simulated time: time_boot_ms = t_s * 1000.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.control.controller import ControllerOutput
from autopilot.runtime import LinkCounters
from glmav.frames import ned_to_geodetic, quat_from_euler
from glmav.mav.units import boot_ms, boot_us, degE7, saturate_finite
from glmav.signals import ActuatorCommand, Measurement, Reference

M = mavlink2
DEFAULT_RATES_HZ = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 50.0,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 50.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 30.0,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 50.0,
    M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: 50.0,
    M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 10.0,
    M.MAVLINK_MSG_ID_NAMED_VALUE_INT: 1.0,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.2,
}
MIN_INTERVAL_US = 1000  # fastest stream: 1 kHz (the control rate)


class Snapshot(NamedTuple):
    """What tick() reports, filled by the server from AutopilotCore (see :meth:`from_core`)."""

    t_s: float  # simulated (boot) time
    meas: Measurement | None
    reference: Reference | None
    output: ControllerOutput | None
    command: ActuatorCommand
    armed: bool
    mode: object  # autopilot.commander.modes.Mode
    landed: int  # MAV_LANDED_STATE
    counters: LinkCounters | None = None

    @classmethod
    def from_core(cls, core, t_s: float | None = None) -> Snapshot:
        """From an autopilot.runtime.AutopilotCore whose flight is a FlightManager."""
        fm = core.flight
        t = t_s if t_s is not None else (core.meas.t_s if core.meas is not None else 0.0)
        return cls(t, core.meas, core.reference, core.output, core.command, fm.armed(),
                   getattr(fm, "mode", None), int(getattr(fm, "landed", 0)), core.counters())


# --- encoders -----------------------------------------------------------------------------------


def attitude(s: Snapshot):
    m = s.meas
    return M.MAVLink_attitude_message(boot_ms(s.t_s), *m.eta_rad, *m.omega_frd_rad_s)


def attitude_quaternion(s: Snapshot):
    m = s.meas
    return M.MAVLink_attitude_quaternion_message(boot_ms(s.t_s), *quat_from_euler(m.eta_rad),
                                                 *m.omega_frd_rad_s)


def local_position(s: Snapshot):
    m = s.meas
    return M.MAVLink_local_position_ned_message(boot_ms(s.t_s), *m.p_ned_m, *m.v_ned_m_s)


def global_position(s: Snapshot, home):
    m = s.meas
    lat, lon, alt = ned_to_geodetic(m.p_ned_m, home)
    v = m.v_ned_m_s
    hdg = saturate_finite(math.degrees(m.eta_rad[2]) % 360.0 * 100.0, 0, 35999)
    return M.MAVLink_global_position_int_message(
        boot_ms(s.t_s), degE7(lat), degE7(lon), saturate_finite(alt * 1e3, -2**31, 2**31 - 1),
        saturate_finite(-m.p_ned_m[2] * 1e3, -2**31, 2**31 - 1),
        *(saturate_finite(c * 100.0, -32768, 32767) for c in v), hdg)


def position_target(s: Snapshot):
    r = s.reference
    p, v, a = r.p[0], r.p[1], r.p[2]
    mask = 0  # nothing ignored: position, velocity, acceleration, yaw and yaw rate are set
    return M.MAVLink_position_target_local_ned_message(
        boot_ms(s.t_s), M.MAV_FRAME_LOCAL_NED, mask, *p, *v, *a, r.psi[0], r.psi[1])


def actuator_outputs(s: Snapshot):
    c = s.command
    values = [c.omega1_rad_s, c.omega2_rad_s, c.delta_cx_rad, c.delta_cy_rad] + [0.0] * 28
    return M.MAVLink_actuator_output_status_message(boot_us(s.t_s), 4, values)


def named_floats(s: Snapshot) -> list:
    o = s.output
    sat = 1.0 if o.saturation.any else 0.0
    vals = [("TZ", o.t_z_N), ("SAT", sat), ("RPX", o.r_p[0]), ("RPY", o.r_p[1]),
            ("RPZ", o.r_p[2]), ("RPSI", o.r_psi), ("PHX", o.phi_p_hat[0]),
            ("PHY", o.phi_p_hat[1]), ("PHZ", o.phi_p_hat[2]), ("PHPSI", o.phi_psi_hat),
            ("D2X", o.delta_p2_hat[0]), ("D2Y", o.delta_p2_hat[1]), ("D2Z", o.delta_p2_hat[2])]
    ms = boot_ms(s.t_s)
    return [M.MAVLink_named_value_float_message(ms, n.encode(), float(v)) for n, v in vals]


def home_position(home, t_s: float, home_ned=(0.0, 0.0, 0.0)):
    """HOME_POSITION: home at ``home_ned`` (NED about the local origin ``home`` = lat, lon rad,
    alt m AMSL; DO_SET_HOME moves it off the origin)."""
    lat, lon, alt = ned_to_geodetic(home_ned, home) if any(home_ned) else home
    x, y, z = (float(c) for c in home_ned)
    return M.MAVLink_home_position_message(degE7(lat), degE7(lon),
                                           int(round(alt * 1e3)), x, y, z,
                                           [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, boot_us(t_s))


class Streams:
    """Message intervals (us; -1 = off) and the next due times of the periodic streams.
    Change ``interval_us`` through :meth:`set_interval` (it reschedules the stream)."""

    def __init__(self) -> None:
        self.interval_us = {k: round(1e6 / v) for k, v in DEFAULT_RATES_HZ.items()}
        self._next: dict[int, float] = {}
        # no stream is due before this time: the minimum of the due tests' thresholds, so that
        # the ticks between two due streams (most of them) return at once; -inf = look
        self._quiet_until = -math.inf

    def set_interval(self, msg_id: int, interval_us: float) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL semantics: -1 off, 0 default, > 0 us. False if invalid."""
        if msg_id not in DEFAULT_RATES_HZ or not math.isfinite(interval_us):
            return False
        if interval_us == 0:
            self.interval_us[msg_id] = round(1e6 / DEFAULT_RATES_HZ[msg_id])
        elif interval_us == -1:
            self.interval_us[msg_id] = -1
        elif MIN_INTERVAL_US <= interval_us <= 1e8 and interval_us == int(interval_us):
            self.interval_us[msg_id] = int(interval_us)
        else:
            return False
        self._next.pop(msg_id, None)
        self._quiet_until = -math.inf
        return True

    def due(self, t_s: float) -> list[int]:
        """The stream ids due at t_s (each scheduled one interval later, no catch-up bursts)."""
        if t_s < self._quiet_until:
            return []
        out = []
        quiet = math.inf
        for mid, iv in self.interval_us.items():
            if iv < 0:
                continue
            nxt = self._next.get(mid)
            if nxt is None or t_s >= nxt - 1e-9:
                out.append(mid)
                step = iv * 1e-6
                nxt = t_s + step if nxt is None or t_s - nxt >= step else nxt + step
                self._next[mid] = nxt
            quiet = min(quiet, nxt - 1e-9)
        self._quiet_until = quiet
        return out
