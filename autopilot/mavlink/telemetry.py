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


# Each state stream's values are computed once, in its message's field order
# (``*_values``): the message encoders build the pymavlink message of them, the ``*_payloads``
# below pack them with the message class's struct.

def _attitude_values(s: Snapshot) -> tuple:
    m = s.meas
    return (boot_ms(s.t_s), *m.eta_rad, *m.omega_frd_rad_s)


def _attitude_quaternion_values(s: Snapshot) -> tuple:
    m = s.meas
    return (boot_ms(s.t_s), *quat_from_euler(m.eta_rad), *m.omega_frd_rad_s)


def _local_position_values(s: Snapshot) -> tuple:
    m = s.meas
    return (boot_ms(s.t_s), *m.p_ned_m, *m.v_ned_m_s)


def _global_position_values(s: Snapshot, home, home_d_m: float = 0.0) -> tuple:
    """relative_alt above home (``home_d_m`` down of the origin ``home``), as PX4."""
    m = s.meas
    lat, lon, alt = ned_to_geodetic(m.p_ned_m, home)
    v = m.v_ned_m_s
    hdg = saturate_finite(math.degrees(m.eta_rad[2]) % 360.0 * 100.0, 0, 35999)
    return (boot_ms(s.t_s), degE7(lat), degE7(lon), saturate_finite(alt * 1e3, -2**31, 2**31 - 1),
            saturate_finite((home_d_m - m.p_ned_m[2]) * 1e3, -2**31, 2**31 - 1),
            *(saturate_finite(c * 100.0, -32768, 32767) for c in v), hdg)


def _position_target_values(s: Snapshot) -> tuple:
    r = s.reference
    p, v, a = r.p[0], r.p[1], r.p[2]
    mask = 0  # nothing ignored: position, velocity, acceleration, yaw and yaw rate are set
    return (boot_ms(s.t_s), M.MAV_FRAME_LOCAL_NED, mask, *p, *v, *a, r.psi[0], r.psi[1])


def _actuator_values(s: Snapshot) -> tuple:
    c = s.command
    return (boot_us(s.t_s), 4, c.omega1_rad_s, c.omega2_rad_s, c.delta_cx_rad, c.delta_cy_rad,
            *_ZEROS28)


_NAMES = tuple(n.encode() for n in ("TZ", "SAT", "RPX", "RPY", "RPZ", "RPSI", "PHX", "PHY",
                                    "PHZ", "PHPSI", "D2X", "D2Y", "D2Z"))
_ZEROS28 = (0.0,) * 28


def _named_float_values(o: ControllerOutput) -> list[float]:
    """The values of the NAMED_VALUE_FLOATs named by ``_NAMES``, in that order."""
    sat = 1.0 if o.saturation.any else 0.0
    r, ph, d2 = o.r_p, o.phi_p_hat, o.delta_p2_hat
    return [float(v) for v in (o.t_z_N, sat, r[0], r[1], r[2], o.r_psi, ph[0], ph[1], ph[2],
                               o.phi_psi_hat, d2[0], d2[1], d2[2])]


def attitude(s: Snapshot):
    return M.MAVLink_attitude_message(*_attitude_values(s))


def attitude_quaternion(s: Snapshot):
    return M.MAVLink_attitude_quaternion_message(*_attitude_quaternion_values(s))


def local_position(s: Snapshot):
    return M.MAVLink_local_position_ned_message(*_local_position_values(s))


def global_position(s: Snapshot, home, home_d_m: float = 0.0):
    return M.MAVLink_global_position_int_message(*_global_position_values(s, home, home_d_m))


def position_target(s: Snapshot):
    return M.MAVLink_position_target_local_ned_message(*_position_target_values(s))


def actuator_outputs(s: Snapshot):
    t, active, *values = _actuator_values(s)
    return M.MAVLink_actuator_output_status_message(t, active, values)


def named_floats(s: Snapshot) -> list:
    ms = boot_ms(s.t_s)
    return [M.MAVLink_named_value_float_message(ms, n, v)
            for n, v in zip(_NAMES, _named_float_values(s.output), strict=True)]


def home_position(home, t_s: float, home_ned=(0.0, 0.0, 0.0)):
    """HOME_POSITION: home at ``home_ned`` (NED about the local origin ``home`` = lat, lon rad,
    alt m AMSL; DO_SET_HOME moves it off the origin)."""
    lat, lon, alt = ned_to_geodetic(home_ned, home) if any(home_ned) else home
    x, y, z = (float(c) for c in home_ned)
    return M.MAVLink_home_position_message(degE7(lat), degE7(lon),
                                           int(round(alt * 1e3)), x, y, z,
                                           [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, boot_us(t_s))


# --- payloads of the state streams, without the message objects -------------------------------
# The payload that the message of the encoder above packs to (the message class's own struct,
# the same values in its wire order), for an unsigned link that frames it itself
# (GcsSurface._encode: the ~400 telemetry frames per simulated second). The tests hold each to
# its encoder's message. None when the encoder's stream has nothing to send; named_float_payloads
# yields its 13 payloads one by one (the frames before one that cannot be packed go out first,
# as they do when the messages are packed in turn).

def _wire_order(cls, names: tuple[str, ...]):
    if tuple(cls.ordered_fieldnames) != names:  # the order the payload functions pack in
        raise ImportError(f"{cls.msgname}: wire order {cls.ordered_fieldnames}, not {names}")
    return cls.unpacker.pack


_P_ATT = _wire_order(M.MAVLink_attitude_message, (
    "time_boot_ms", "roll", "pitch", "yaw", "rollspeed", "pitchspeed", "yawspeed"))
_P_ATT_Q = _wire_order(M.MAVLink_attitude_quaternion_message, (
    "time_boot_ms", "q1", "q2", "q3", "q4", "rollspeed", "pitchspeed", "yawspeed",
    "repr_offset_q"))
_P_LPOS = _wire_order(M.MAVLink_local_position_ned_message, (
    "time_boot_ms", "x", "y", "z", "vx", "vy", "vz"))
_P_GPOS = _wire_order(M.MAVLink_global_position_int_message, (
    "time_boot_ms", "lat", "lon", "alt", "relative_alt", "vx", "vy", "vz", "hdg"))
_P_TARGET = _wire_order(M.MAVLink_position_target_local_ned_message, (
    "time_boot_ms", "x", "y", "z", "vx", "vy", "vz", "afx", "afy", "afz", "yaw", "yaw_rate",
    "type_mask", "coordinate_frame"))
_P_ACT = _wire_order(M.MAVLink_actuator_output_status_message, ("time_usec", "active",
                                                                "actuator"))
_P_NVF = _wire_order(M.MAVLink_named_value_float_message, ("time_boot_ms", "value", "name"))
_REPR_OFFSET_Q = (0, 0, 0, 0)  # the default of MAVLink_attitude_quaternion_message


def attitude_payloads(s: Snapshot) -> list[bytes] | None:
    return None if s.meas is None else [_P_ATT(*_attitude_values(s))]


def attitude_quaternion_payloads(s: Snapshot) -> list[bytes] | None:
    if s.meas is None:
        return None
    return [_P_ATT_Q(*_attitude_quaternion_values(s), *_REPR_OFFSET_Q)]


def local_position_payloads(s: Snapshot) -> list[bytes] | None:
    return None if s.meas is None else [_P_LPOS(*_local_position_values(s))]


def global_position_payloads(s: Snapshot, home, home_d_m: float = 0.0) -> list[bytes] | None:
    return None if s.meas is None else [_P_GPOS(*_global_position_values(s, home, home_d_m))]


def position_target_payloads(s: Snapshot) -> list[bytes] | None:
    if s.reference is None:
        return None
    t, frame, mask, *rest = _position_target_values(s)  # the wire puts the small fields last
    return [_P_TARGET(t, *rest, mask, frame)]


def actuator_output_payloads(s: Snapshot) -> list[bytes]:
    return [_P_ACT(*_actuator_values(s))]


def named_float_payloads(s: Snapshot):
    o = s.output
    if o is None:
        return None
    ms = boot_ms(s.t_s)
    return (_P_NVF(ms, v, n) for n, v in zip(_NAMES, _named_float_values(o), strict=True))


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
