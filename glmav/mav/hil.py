"""The four sim-link messages (PX4 simulator_mavlink contract) and their SI conversions, and the
simulator's end-of-scenario notice (:func:`encode_sim_ended`, :func:`is_sim_ended`).

This is the ONLY module that knows the MAVLink units of HIL_SENSOR, HIL_GPS, HIL_STATE_QUATERNION
and HIL_ACTUATOR_CONTROLS. Everything outside speaks SI and the project's frames (NED / FRD /
Euler ZYX, quaternion [w, x, y, z] body -> NED, as MAVLink's ``attitude_quaternion``).

Wire layouts are precompiled little-endian ``struct.Struct`` objects in MAVLink's field order
(base fields sorted by type size, extensions appended in declaration order). The message
NamedTuples hold the raw wire values **in wire order** (so ``HilGps`` starts ``time_usec, lat``
and ``HilActuatorControls`` is ``time_usec, flags, controls, mode``); build them by keyword.
``encode_*(msg, seq, sysid, compid)`` returns a complete MAVLink 2 frame, byte-for-byte what
pymavlink packs; ``decode_*(payload)`` zero-extends a truncated MAVLink 2 payload and raises
:class:`NonFiniteError` (a :class:`HilDecodeError`) for a NaN or infinite float field, so the
caller can count and drop it.

The per-step paths have a fused fast form each, in :mod:`glmav.mav.hil_fast` under the same
name; the functions here of those names (:class:`StateDecoder`, :func:`hil_sensor_time_usec`,
:func:`encode_hil_state_si`, :func:`encode_hil_sensor_si`, :func:`encode_actuator_command`)
compose this module's message-tuple functions and are their references.

Conversions (round to nearest; quantisation = one wire step, error <= half a step):

* time: ``time_usec = round(t_s * 1e6)``.
* lat / lon: degE7. One step is 1e-7 deg = 1.11 cm north (1.11 cm * cos(lat) east), so a
  position survives the round trip within 0.56 cm per horizontal axis (plus < 1e-9 m from the
  projection); alt: mm (0.5 mm).
* velocities: cm/s, int16 (saturates at +-327.67 m/s); 0.5 cm/s.
* HIL_STATE_QUATERNION accelerations: mG of standard gravity ``G0_M_S2`` = 9.80665 m/s^2 (a unit
  definition, not the vehicle's gravity parameter), int16; 0.0049 m/s^2.
* float fields (IMU, quaternion, rates, controls) are float32 on the wire (relative 6e-8).
* HIL_GPS eph / epv: cm, as PX4's simulator_mavlink reads them (``eph * 1e-2`` m), 65535 = unknown;
  cog and yaw in cdeg (yaw 0 = unknown, north is sent as 36000); vel is the ground speed.

Actuator mapping (documented here once; each side scales by its own VehicleParams, true on the
simulator and nominal on the autopilot, as a real ESC / servo chain would):

    controls[0] = Omega1 / omega1_max_rad_s   in [0, 1]   (upper rotor, PX4-style normalised)
    controls[1] = Omega2 / omega2_max_rad_s   in [0, 1]   (lower rotor)
    controls[2] = delta_cx / delta_max_rad    in [-1, 1]  (swashplate about body x)
    controls[3] = delta_cy / delta_max_rad    in [-1, 1]  (swashplate about body y)
    controls[4:16] = 0

Out-of-range values are clipped (NaN becomes 0: motor stopped, servo centred) and reported as a
bitmask (bit i = channel i clipped) by the ``*_checked`` variants. The rotor minimum speeds are
the allocation's business, not the wire's. HIL_ACTUATOR_CONTROLS ``flags`` = 1 (lockstep) and
``mode`` = MAV_MODE_FLAG bits as PX4's simulator_mavlink sends them: CUSTOM_MODE_ENABLED (1),
plus SAFETY_ARMED (128) when armed; a receiver looks at the armed bit only.
"""

from __future__ import annotations

import math
import struct
from typing import NamedTuple

from pymavlink.dialects.v20 import common as _dialect

from glmav.frames import (
    euler_from_quat,
    geodetic_to_ned_xyz,
    ned_to_geodetic,
    wrap_pi,
)
from glmav.mav.codec import FrameEncoder, msgid_of
from glmav.mav.units import degE7, rad_from_degE7, saturate, usec_from_s
from glmav.signals import ActuatorCommand, Measurement, Vec3

MSG_ID_HIL_SENSOR = msgid_of("HIL_SENSOR")
MSG_ID_HIL_GPS = msgid_of("HIL_GPS")
MSG_ID_HIL_STATE_QUATERNION = msgid_of("HIL_STATE_QUATERNION")
MSG_ID_HIL_ACTUATOR_CONTROLS = msgid_of("HIL_ACTUATOR_CONTROLS")
MSG_ID_HEARTBEAT = msgid_of("HEARTBEAT")  # the simulator's end notice (encode_sim_ended)

G0_M_S2 = 9.80665  # standard gravity: the definition of MAVLink's mG unit
UINT16_UNKNOWN = 65535

MODE_FLAG_SAFETY_ARMED = _dialect.MAV_MODE_FLAG_SAFETY_ARMED
MODE_FLAG_CUSTOM_MODE_ENABLED = _dialect.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
FLAG_LOCKSTEP = _dialect.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP


def _bits(*names: str) -> int:
    return sum(getattr(_dialect, "HIL_SENSOR_UPDATED_" + n) for n in names)


#: HIL_SENSOR fields_updated groups (bits from the dialect's HIL_SENSOR_UPDATED_FLAGS)
FIELDS_ACCEL = _bits("XACC", "YACC", "ZACC")
FIELDS_GYRO = _bits("XGYRO", "YGYRO", "ZGYRO")
FIELDS_MAG = _bits("XMAG", "YMAG", "ZMAG")
FIELDS_BARO = _bits("ABS_PRESSURE", "PRESSURE_ALT", "TEMPERATURE")
FIELDS_DIFF_PRESSURE = _bits("DIFF_PRESSURE")
FIELDS_RESET = _bits("RESET")

_S_SENSOR = struct.Struct("<QfffffffffffffIB")
_S_GPS = struct.Struct("<QiiiHHHhhhHBBBH")
_S_STATE = struct.Struct("<Q4ffffiiihhhHHhhh")
_S_ACT = struct.Struct("<QQ16fB")
_S_HEARTBEAT = struct.Struct("<IBBBBB")  # custom_mode, type, autopilot, base_mode, status, ver
_ZEROS = tuple(bytes(k) for k in range(_S_ACT.size + 1))  # the zero-extension of a payload

_ENC_SENSOR, _ENC_GPS, _ENC_STATE, _ENC_ACT = (FrameEncoder(i) for i in (
    MSG_ID_HIL_SENSOR, MSG_ID_HIL_GPS, MSG_ID_HIL_STATE_QUATERNION, MSG_ID_HIL_ACTUATOR_CONTROLS))
_ENC_HEARTBEAT = FrameEncoder(MSG_ID_HEARTBEAT)


class HilDecodeError(ValueError):
    """A HIL payload cannot be decoded (too long for its message)."""


class NonFiniteError(HilDecodeError):
    """A float field of a decoded HIL message is NaN or infinite; ``field`` names it."""

    def __init__(self, message: str, field: str):
        super().__init__(f"{message}: field {field!r} is not finite")
        self.field = field


# --- wire messages (raw MAVLink values, wire order) ---------------------------------------------


class HilSensor(NamedTuple):
    time_usec: int
    xacc: float  # m/s^2
    yacc: float
    zacc: float
    xgyro: float  # rad/s
    ygyro: float
    zgyro: float
    xmag: float  # gauss
    ymag: float
    zmag: float
    abs_pressure: float  # hPa
    diff_pressure: float  # hPa
    pressure_alt: float  # m
    temperature: float  # degC
    fields_updated: int
    id: int = 0  # MAVLink 2 extension


class HilGps(NamedTuple):
    time_usec: int
    lat: int  # degE7
    lon: int  # degE7
    alt: int  # mm AMSL
    eph: int  # cm (PX4), 65535 unknown
    epv: int
    vel: int  # ground speed cm/s, 65535 unknown
    vn: int  # cm/s
    ve: int
    vd: int
    cog: int  # cdeg [0, 35999], 65535 unknown
    fix_type: int
    satellites_visible: int  # 255 unknown
    id: int = 0  # extension
    yaw: int = 0  # extension: cdeg, 0 unknown, 36000 north


class HilStateQuaternion(NamedTuple):
    time_usec: int
    attitude_quaternion: tuple[float, float, float, float]  # w, x, y, z body -> NED
    rollspeed: float  # rad/s
    pitchspeed: float
    yawspeed: float
    lat: int  # degE7
    lon: int
    alt: int  # mm
    vx: int  # cm/s, north
    vy: int
    vz: int
    ind_airspeed: int  # cm/s
    true_airspeed: int
    xacc: int  # mG
    yacc: int
    zacc: int


class HilActuatorControls(NamedTuple):
    time_usec: int
    flags: int
    controls: tuple[float, ...]  # 16
    mode: int


# --- encode -------------------------------------------------------------------------------------


def encode_hil_sensor(msg: HilSensor, seq: int = 0, sysid: int = 1, compid: int = 1) -> bytes:
    """HIL_SENSOR as a complete MAVLink 2 frame."""
    return _ENC_SENSOR(_S_SENSOR.pack(*msg), seq, sysid, compid)


def encode_hil_gps(msg: HilGps, seq: int = 0, sysid: int = 1, compid: int = 1) -> bytes:
    """HIL_GPS as a complete MAVLink 2 frame."""
    return _ENC_GPS(_S_GPS.pack(*msg), seq, sysid, compid)


def encode_hil_state_quaternion(msg: HilStateQuaternion, seq: int = 0, sysid: int = 1,
                                compid: int = 1) -> bytes:
    """HIL_STATE_QUATERNION as a complete MAVLink 2 frame."""
    q = msg[1]
    payload = _S_STATE.pack(msg[0], q[0], q[1], q[2], q[3], *msg[2:])
    return _ENC_STATE(payload, seq, sysid, compid)


def encode_hil_actuator_controls(msg: HilActuatorControls, seq: int = 0, sysid: int = 1,
                                 compid: int = 1) -> bytes:
    """HIL_ACTUATOR_CONTROLS as a complete MAVLink 2 frame."""
    payload = _S_ACT.pack(msg[0], msg[1], *msg[2], msg[3])
    return _ENC_ACT(payload, seq, sysid, compid)


# --- decode -------------------------------------------------------------------------------------


def _fit(payload: bytes, size: int, name: str) -> bytes:
    n = len(payload)
    if n < size:
        return bytes(payload) + _ZEROS[size - n]
    raise HilDecodeError(f"{name}: payload of {n} bytes, at most {size}")


def _non_finite(vals: tuple, lo: int, names: tuple[str, ...], name: str) -> NonFiniteError:
    for i, field in enumerate(names, start=lo):
        if not math.isfinite(vals[i]):
            return NonFiniteError(name, field)
    raise AssertionError("unreachable: a non-finite sum needs a non-finite term")


_SENSOR_FLOATS = HilSensor._fields[1:14]
_STATE_FLOATS = ("attitude_quaternion[0]", "attitude_quaternion[1]", "attitude_quaternion[2]",
                 "attitude_quaternion[3]", "rollspeed", "pitchspeed", "yawspeed")
_ACT_FLOATS = tuple(f"controls[{i}]" for i in range(16))
_SIZE_SENSOR, _SIZE_GPS, _SIZE_STATE, _SIZE_ACT = (
    _S_SENSOR.size, _S_GPS.size, _S_STATE.size, _S_ACT.size)
_isfinite = math.isfinite
_radians = math.radians
_sin, _cos, _acos, _asin, _atan2, _sqrt = (math.sin, math.cos, math.acos, math.asin, math.atan2,
                                          math.sqrt)
_new = tuple.__new__

# The finiteness test is one sum per message: the sum of finite float32 values (< 3.4e38 each)
# cannot overflow a double, and any NaN or inf term makes the sum NaN or inf.


def decode_hil_sensor(payload: bytes) -> HilSensor:
    """HIL_SENSOR from a (possibly truncated) payload; NonFiniteError on NaN / inf."""
    if len(payload) != _SIZE_SENSOR:
        payload = _fit(payload, _SIZE_SENSOR, "HIL_SENSOR")
    v = _S_SENSOR.unpack(payload)
    if not _isfinite(sum(v[1:14])):
        raise _non_finite(v, 1, _SENSOR_FLOATS, "HIL_SENSOR")
    return _new(HilSensor, v)


def decode_hil_gps(payload: bytes) -> HilGps:
    """HIL_GPS from a (possibly truncated) payload (no float fields)."""
    if len(payload) != _SIZE_GPS:
        payload = _fit(payload, _SIZE_GPS, "HIL_GPS")
    return _new(HilGps, _S_GPS.unpack(payload))


def decode_hil_state_quaternion(payload: bytes) -> HilStateQuaternion:
    """HIL_STATE_QUATERNION from a (possibly truncated) payload; NonFiniteError on NaN / inf."""
    if len(payload) != _SIZE_STATE:
        payload = _fit(payload, _SIZE_STATE, "HIL_STATE_QUATERNION")
    v = _S_STATE.unpack(payload)
    if not _isfinite(sum(v[1:8])):
        raise _non_finite(v, 1, _STATE_FLOATS, "HIL_STATE_QUATERNION")
    w, x, y, z = v[1:5]
    if not w * w + x * x + y * y + z * z:
        raise _zero_quaternion()
    return _new(HilStateQuaternion, (v[0], v[1:5]) + v[5:])


def _zero_quaternion() -> HilDecodeError:
    """An attitude quaternion of zero norm (or one whose square underflows): no attitude."""
    return HilDecodeError("HIL_STATE_QUATERNION: attitude_quaternion has zero norm")


def decode_hil_actuator_controls(payload: bytes) -> HilActuatorControls:
    """HIL_ACTUATOR_CONTROLS from a (possibly truncated) payload; NonFiniteError on NaN / inf."""
    if len(payload) != _SIZE_ACT:
        payload = _fit(payload, _SIZE_ACT, "HIL_ACTUATOR_CONTROLS")
    v = _S_ACT.unpack(payload)
    controls = v[2:18]
    if not _isfinite(sum(controls)):
        raise _non_finite(v, 2, _ACT_FLOATS, "HIL_ACTUATOR_CONTROLS")
    return _new(HilActuatorControls, (v[0], v[1], controls, v[18]))


def hil_state_from_wire(v: tuple) -> HilStateQuaternion:
    """The HilStateQuaternion of the flat wire values that :class:`StateDecoder` returns (the
    message decode_hil_state_quaternion gives for that payload)."""
    return _new(HilStateQuaternion, (v[0], v[1:5]) + v[5:])


#: msgid -> decoder of the payload, for dispatching StreamParser frames.
DECODERS = {
    MSG_ID_HIL_SENSOR: decode_hil_sensor,
    MSG_ID_HIL_GPS: decode_hil_gps,
    MSG_ID_HIL_STATE_QUATERNION: decode_hil_state_quaternion,
    MSG_ID_HIL_ACTUATOR_CONTROLS: decode_hil_actuator_controls,
}


# --- scalar conversions -------------------------------------------------------------------------


_i16 = lambda v: saturate(v, -32768, 32767)


# --- HIL_STATE_QUATERNION <-> truth / Measurement -----------------------------------------------


def hil_state_from_truth(t_s: float, p_ned, v_ned, q_wxyz, omega_frd, accel_frd, home,
                         airspeed_m_s: float = 0.0) -> HilStateQuaternion:
    """HIL_STATE_QUATERNION of the simulator's truth. ``home = (lat rad, lon rad, alt m AMSL)``;
    p via glmav.frames.ned_to_geodetic; accel_frd (m/s^2) as the caller defines it (PX4 sends
    the specific force); ``airspeed_m_s`` fills ind/true airspeed."""
    lat, lon, alt = ned_to_geodetic(p_ned, home)
    k = 1000.0 / G0_M_S2
    air = saturate(airspeed_m_s * 100.0, 0, 65535)
    return HilStateQuaternion(
        usec_from_s(t_s),
        (float(q_wxyz[0]), float(q_wxyz[1]), float(q_wxyz[2]), float(q_wxyz[3])),
        float(omega_frd[0]), float(omega_frd[1]), float(omega_frd[2]),
        degE7(lat), degE7(lon), round(alt * 1000.0),
        _i16(v_ned[0] * 100.0), _i16(v_ned[1] * 100.0), _i16(v_ned[2] * 100.0),
        air, air,
        _i16(accel_frd[0] * k), _i16(accel_frd[1] * k), _i16(accel_frd[2] * k),
    )


def measurement_from_hil_state(msg: HilStateQuaternion, home) -> Measurement:
    """glmav.signals.Measurement of a HIL_STATE_QUATERNION: p via geodetic_to_ned around
    ``home``, eta via frames.euler_from_quat; within the quantisation of the module doc."""
    # rad_from_degE7 written out (the autopilot converts one of these at every step)
    t, q, wx, wy, wz, lat, lon, alt, vx, vy, vz = msg[:11]
    return _new(Measurement, (
        t * 1e-6,
        geodetic_to_ned_xyz(_radians(lat * 1e-7), _radians(lon * 1e-7), alt * 1e-3, home),
        (vx * 0.01, vy * 0.01, vz * 0.01),
        euler_from_quat(q),
        (wx, wy, wz),
    ))


# --- the simulator's end notice -----------------------------------------------------------------
# A simulator that ends its scenario says so before it closes the link: one HEARTBEAT of the
# simulator (type MAV_TYPE_GENERIC, autopilot MAV_AUTOPILOT_INVALID) with system_status
# MAV_STATE_POWEROFF ("initialized its power-down sequence, will shut down now"). PX4's
# simulator_mavlink ignores a HEARTBEAT from the simulator, so the contract is unchanged for it;
# this autopilot reports "simulation ended" instead of the sim-link-lost failsafe. A link that
# closes without it is still a lost link.


def encode_sim_ended(seq: int = 0, sysid: int = 1, compid: int = 1) -> bytes:
    """The end-of-simulation notice as a complete MAVLink 2 frame (see above)."""
    payload = _S_HEARTBEAT.pack(0, _dialect.MAV_TYPE_GENERIC, _dialect.MAV_AUTOPILOT_INVALID, 0,
                                _dialect.MAV_STATE_POWEROFF, 3)
    return _ENC_HEARTBEAT(payload, seq, sysid, compid)


def is_sim_ended(payload: bytes) -> bool:
    """A HEARTBEAT payload (possibly truncated) that is the simulator's end notice."""
    if len(payload) > _S_HEARTBEAT.size:
        return False
    v = _S_HEARTBEAT.unpack(bytes(payload) + bytes(_S_HEARTBEAT.size - len(payload)))
    return v[4] == _dialect.MAV_STATE_POWEROFF and v[2] == _dialect.MAV_AUTOPILOT_INVALID


def accel_from_hil_state(msg: HilStateQuaternion) -> Vec3:
    """The HIL_STATE_QUATERNION accelerations in m/s^2 (FRD)."""
    k = G0_M_S2 * 1e-3
    return (msg.xacc * k, msg.yacc * k, msg.zacc * k)


# --- HIL_SENSOR <-> SI --------------------------------------------------------------------------


class SensorReading(NamedTuple):
    """HIL_SENSOR contents in SI (sensor-native units where the name says so)."""

    t_s: float
    accel_frd_m_s2: Vec3  # specific force
    gyro_frd_rad_s: Vec3
    mag_frd_gauss: Vec3
    abs_pressure_hPa: float
    diff_pressure_hPa: float
    pressure_alt_m: float
    temperature_degC: float
    fields_updated: int
    sensor_id: int = 0


def hil_sensor_from_si(t_s: float, accel_frd_m_s2, gyro_frd_rad_s, mag_frd_gauss,
                       abs_pressure_hPa: float, diff_pressure_hPa: float, pressure_alt_m: float,
                       temperature_degC: float, fields_updated: int,
                       sensor_id: int = 0) -> HilSensor:
    """HIL_SENSOR from SI values; the units already are MAVLink's, only time is scaled."""
    a, g, m = accel_frd_m_s2, gyro_frd_rad_s, mag_frd_gauss
    return HilSensor(
        usec_from_s(t_s), float(a[0]), float(a[1]), float(a[2]), float(g[0]), float(g[1]),
        float(g[2]), float(m[0]), float(m[1]), float(m[2]), float(abs_pressure_hPa),
        float(diff_pressure_hPa), float(pressure_alt_m), float(temperature_degC),
        int(fields_updated), int(sensor_id),
    )


def sensor_reading_from_hil_sensor(msg: HilSensor) -> SensorReading:
    """The reverse of :func:`hil_sensor_from_si` (float32 precision)."""
    return SensorReading(
        msg.time_usec * 1e-6, (msg.xacc, msg.yacc, msg.zacc), (msg.xgyro, msg.ygyro, msg.zgyro),
        (msg.xmag, msg.ymag, msg.zmag), msg.abs_pressure, msg.diff_pressure, msg.pressure_alt,
        msg.temperature, msg.fields_updated, msg.id,
    )


# --- HIL_GPS <-> SI -----------------------------------------------------------------------------


class GpsReading(NamedTuple):
    """HIL_GPS contents in SI; None where the wire says "unknown"."""

    t_s: float
    lat_rad: float
    lon_rad: float
    alt_m: float  # AMSL
    vel_ned_m_s: Vec3
    eph_m: float | None
    epv_m: float | None
    fix_type: int
    satellites_visible: int
    yaw_rad: float | None = None
    gps_id: int = 0


def _cm_u16(v_m: float | None) -> int:
    if v_m is None or not math.isfinite(v_m):
        return UINT16_UNKNOWN
    return saturate(v_m * 100.0, 0, UINT16_UNKNOWN - 1)


def hil_gps_from_fix(t_s: float, lat_rad: float, lon_rad: float, alt_m: float, vel_ned_m_s,
                     eph_m: float | None, epv_m: float | None, fix_type: int,
                     satellites_visible: int, *, yaw_rad: float | None = None,
                     gps_id: int = 0) -> HilGps:
    """HIL_GPS of a GPS fix (the field order of sitl.sensors.GpsFix: ``hil_gps_from_fix(t, *fix)``).
    cog is the course of the NED velocity (65535 when the ground speed rounds to 0)."""
    vn, ve, vd = (float(x) for x in vel_ned_m_s)
    vel = saturate(math.hypot(vn, ve) * 100.0, 0, UINT16_UNKNOWN - 1)
    cog = UINT16_UNKNOWN if vel == 0 else round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100.0)
    if cog == 36000:
        cog = 0
    # 0 means "unknown" on the wire, so north is 36000 (as is anything rounding up to 360 deg)
    yaw = 0 if yaw_rad is None else round(math.degrees(yaw_rad) % 360.0 * 100.0) or 36000
    return HilGps(
        usec_from_s(t_s), degE7(lat_rad), degE7(lon_rad), round(alt_m * 1000.0),
        _cm_u16(eph_m), _cm_u16(epv_m), vel, _i16(vn * 100.0), _i16(ve * 100.0), _i16(vd * 100.0),
        cog, int(fix_type), saturate(satellites_visible, 0, 255), int(gps_id), yaw,
    )


def gps_reading_from_hil_gps(msg: HilGps) -> GpsReading:
    """The reverse of :func:`hil_gps_from_fix` (within the quantisation of the module doc)."""
    return GpsReading(
        msg.time_usec * 1e-6, rad_from_degE7(msg.lat), rad_from_degE7(msg.lon), msg.alt * 1e-3,
        (msg.vn * 0.01, msg.ve * 0.01, msg.vd * 0.01),
        None if msg.eph == UINT16_UNKNOWN else msg.eph * 0.01,
        None if msg.epv == UINT16_UNKNOWN else msg.epv * 0.01,
        msg.fix_type, msg.satellites_visible,
        None if msg.yaw == 0 else wrap_pi(math.radians(msg.yaw * 0.01)), msg.id,
    )


# --- HIL_ACTUATOR_CONTROLS <-> ActuatorCommand --------------------------------------------------

_ZEROS12 = (0.0,) * 12


def _clip(x: float, lo: float, hi: float) -> tuple[float, bool]:
    if x != x:  # NaN: motor stopped / servo centred
        return 0.0, True
    if x < lo:
        return lo, True
    if x > hi:
        return hi, True
    return x, False


def controls_from_actuators_checked(cmd: ActuatorCommand, params) -> tuple[tuple[float, ...], int]:
    """controls[16] of an actuator command (mapping in the module doc) and the bitmask of the
    channels that had to be clipped."""
    c0, k0 = _clip(cmd[0] / params.omega1_max_rad_s, 0.0, 1.0)
    c1, k1 = _clip(cmd[1] / params.omega2_max_rad_s, 0.0, 1.0)
    c2, k2 = _clip(cmd[2] / params.delta_max_rad, -1.0, 1.0)
    c3, k3 = _clip(cmd[3] / params.delta_max_rad, -1.0, 1.0)
    return (c0, c1, c2, c3) + _ZEROS12, k0 | (k1 << 1) | (k2 << 2) | (k3 << 3)


DEPLOY_CHANNEL = 4  # controls[4] > 0.5: the gun-launched vehicle's rotor deployment (launch.md)


def with_deploy(controls: tuple[float, ...]) -> tuple[float, ...]:
    """``controls`` with the deployment channel raised (controls[4] = 1)."""
    return controls[:DEPLOY_CHANNEL] + (1.0,) + controls[DEPLOY_CHANNEL + 1:]


def controls_from_actuators(cmd: ActuatorCommand, params) -> tuple[float, ...]:
    """controls[16] of an actuator command, clipped to range (see the module doc)."""
    return controls_from_actuators_checked(cmd, params)[0]


def actuators_from_controls_checked(controls, params) -> tuple[ActuatorCommand, int]:
    """ActuatorCommand of controls[0:4] scaled by ``params`` and the bitmask of clipped
    channels; controls[4:] are ignored."""
    c0, c1, c2, c3 = controls[0], controls[1], controls[2], controls[3]
    if 0.0 <= c0 <= 1.0 and 0.0 <= c1 <= 1.0 and -1.0 <= c2 <= 1.0 and -1.0 <= c3 <= 1.0:
        # every channel in range (a NaN fails these comparisons): _clip would change nothing
        return _new(ActuatorCommand, (c0 * params.omega1_max_rad_s, c1 * params.omega2_max_rad_s,
                                      c2 * params.delta_max_rad, c3 * params.delta_max_rad)), 0
    c0, k0 = _clip(c0, 0.0, 1.0)
    c1, k1 = _clip(c1, 0.0, 1.0)
    c2, k2 = _clip(c2, -1.0, 1.0)
    c3, k3 = _clip(c3, -1.0, 1.0)
    cmd = ActuatorCommand(c0 * params.omega1_max_rad_s, c1 * params.omega2_max_rad_s,
                          c2 * params.delta_max_rad, c3 * params.delta_max_rad)
    return cmd, k0 | (k1 << 1) | (k2 << 2) | (k3 << 3)


def actuators_from_controls(controls, params) -> ActuatorCommand:
    """ActuatorCommand of controls[0:4] scaled by ``params``, clipped (see the module doc)."""
    return actuators_from_controls_checked(controls, params)[0]


def hil_actuator_controls(time_usec: int, controls, armed: bool,
                          extra_mode_flags: int = 0) -> HilActuatorControls:
    """The lockstep answer: ``time_usec`` echoed from the HIL_SENSOR being answered, flags =
    lockstep, mode = CUSTOM_MODE_ENABLED | SAFETY_ARMED if armed | ``extra_mode_flags`` (as
    PX4 sends it); fewer than 16
    controls are zero-padded."""
    c = tuple(float(x) for x in controls)
    if len(c) > 16:
        raise ValueError(f"HIL_ACTUATOR_CONTROLS carries 16 controls, got {len(c)}")
    mode = MODE_FLAG_CUSTOM_MODE_ENABLED | extra_mode_flags
    if armed:
        mode |= MODE_FLAG_SAFETY_ARMED
    return HilActuatorControls(int(time_usec), FLAG_LOCKSTEP, c + (0.0,) * (16 - len(c)), mode)


# --- the hot path's compositions (the references of glmav.mav.hil_fast) -------------------------


class StateDecoder:
    """``decoder(payload) -> (measurement, wire)``: :func:`decode_hil_state_quaternion` then
    :func:`measurement_from_hil_state` around ``home``; ``wire`` is the payload's flat tuple of
    wire values (:func:`hil_state_from_wire` makes it the message). The reference of
    ``glmav.mav.hil_fast.StateDecoder``."""

    __slots__ = ("home",)

    def __init__(self, home):
        self.home = home

    def __call__(self, payload: bytes) -> tuple[Measurement, tuple]:
        msg = decode_hil_state_quaternion(payload)
        return measurement_from_hil_state(msg, self.home), (msg[0], *msg[1], *msg[2:])


def hil_sensor_time_usec(payload: bytes) -> int:
    """``decode_hil_sensor(payload).time_usec``: the reference of
    ``glmav.mav.hil_fast.hil_sensor_time_usec``."""
    return decode_hil_sensor(payload).time_usec


def encode_hil_state_si(t_s: float, p_ned, v_ned, q_wxyz, omega_frd, accel_frd, home,
                        seq: int = 0, sysid: int = 1, compid: int = 1) -> bytes:
    """``encode_hil_state_quaternion(hil_state_from_truth(...))`` (airspeed 0): the reference of
    ``glmav.mav.hil_fast.encode_hil_state_si``."""
    return encode_hil_state_quaternion(hil_state_from_truth(t_s, p_ned, v_ned, q_wxyz, omega_frd,
                                                            accel_frd, home), seq, sysid, compid)


def encode_hil_sensor_si(t_s: float, accel_frd_m_s2, gyro_frd_rad_s, mag_frd_gauss,
                         abs_pressure_hPa: float, diff_pressure_hPa: float, pressure_alt_m: float,
                         temperature_degC: float, fields_updated: int, seq: int = 0,
                         sysid: int = 1, compid: int = 1) -> bytes:
    """``encode_hil_sensor(hil_sensor_from_si(...))`` (sensor id 0): the reference of
    ``glmav.mav.hil_fast.encode_hil_sensor_si``."""
    return encode_hil_sensor(hil_sensor_from_si(
        t_s, accel_frd_m_s2, gyro_frd_rad_s, mag_frd_gauss, abs_pressure_hPa, diff_pressure_hPa,
        pressure_alt_m, temperature_degC, fields_updated), seq, sysid, compid)


def encode_actuator_command(time_usec: int, cmd: ActuatorCommand, params, armed: bool,
                            deploy: bool = False, seq: int = 0, sysid: int = 1,
                            compid: int = 1) -> bytes:
    """The lockstep answer: ``encode_hil_actuator_controls(hil_actuator_controls(time_usec,
    controls_from_actuators(cmd, params), armed))``, with :func:`with_deploy` applied to the
    controls when ``deploy``: the reference of ``glmav.mav.hil_fast.encode_actuator_command``."""
    controls = controls_from_actuators(cmd, params)
    if deploy:
        controls = with_deploy(controls)
    return encode_hil_actuator_controls(hil_actuator_controls(time_usec, controls, armed), seq,
                                        sysid, compid)
