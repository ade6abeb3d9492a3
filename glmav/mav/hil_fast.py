"""The sim link's per-step forms, fused: the same floats and bytes as their references in
:mod:`glmav.mav.hil`, fewer Python calls.

Each name here is the fast form of the function or class of the same name in
:mod:`glmav.mav.hil`, which composes that module's message-tuple functions and stays the
reference (docs/architecture.md, "Twins"): the conversions written out, no message tuple built,
one ``struct`` pack or unpack. The autopilot decodes HIL_STATE_QUATERNION with
:class:`StateDecoder`, reads HIL_SENSOR's time with :func:`hil_sensor_time_usec` and answers
with :func:`encode_actuator_command` at every lockstep step; the simulator encodes its state and
sensors with :func:`encode_hil_state_si` and :func:`encode_hil_sensor_si`.
``tests/twins/test_mav_fast_paths.py`` and ``tests/twins/test_hil_fast.py`` hold each to its
reference (bytes, floats and errors). The per-step paths run compiled one level further
(:mod:`glmav.mav.hil_kernel`: the frame writers and the two receives), held to these.
"""

from __future__ import annotations

import math
import struct

from glmav.frames import EARTH_RADIUS_M, ned_to_geodetic
from glmav.mav import hil
from glmav.mav.codec import HEADER_LEN_V2, MAGIC_V2, REGISTRY
from glmav.mav.crc import BYTE
from glmav.mav.crc import crc16 as _crc16
from glmav.mav.hil import (
    _ENC_SENSOR,
    _ENC_STATE,
    _S_ACT,
    _S_SENSOR,
    _S_STATE,
    _SENSOR_FLOATS,
    _SIZE_SENSOR,
    _SIZE_STATE,
    _STATE_FLOATS,
    FLAG_LOCKSTEP,
    G0_M_S2,
    MODE_FLAG_CUSTOM_MODE_ENABLED,
    MODE_FLAG_SAFETY_ARMED,
    MSG_ID_HIL_ACTUATOR_CONTROLS,
    _fit,
    _non_finite,
    _zero_quaternion,
)
from glmav.signals import ActuatorCommand, Measurement

_isfinite = math.isfinite
_radians = math.radians
_sin, _cos, _acos, _asin, _atan2, _sqrt = (math.sin, math.cos, math.acos, math.asin, math.atan2,
                                          math.sqrt)
_new = tuple.__new__


# time_usec and the 13 floats of HIL_SENSOR: the fields before fields_updated and id
_S_SENSOR_HEAD = struct.Struct(_S_SENSOR.format[:-2])
_SIZE_SENSOR_HEAD = _S_SENSOR_HEAD.size
assert _S_SENSOR_HEAD.format == "<Qfffffffffffff" and _SIZE_SENSOR_HEAD == 60


def hil_sensor_time_usec(payload: bytes) -> int:
    """``decode_hil_sensor(payload).time_usec`` (the same checks and errors) without the
    message tuple: what the autopilot reads of HIL_SENSOR at every lockstep step."""
    n = len(payload)
    if n < _SIZE_SENSOR_HEAD or n > _SIZE_SENSOR:  # (a truncation only takes the tail's zeros)
        payload = _fit(payload, _SIZE_SENSOR, "HIL_SENSOR")
    v = _S_SENSOR_HEAD.unpack_from(payload)
    if not _isfinite(sum(v[1:])):
        raise _non_finite(v, 1, _SENSOR_FLOATS, "HIL_SENSOR")
    return v[0]


class StateDecoder:
    """``decoder(payload) -> (measurement, wire)``: :func:`decode_hil_state_quaternion` then
    :func:`measurement_from_hil_state` around ``home`` in one call, with the same arithmetic
    (euler_from_quat and geodetic_to_ned_xyz written out, sin / cos of the home latitude
    computed once), so the same floats, and the same errors; ``wire`` is the payload's flat
    tuple of wire values (:func:`hil_state_from_wire` makes it the message). A home that is not
    plain floats takes the reference functions (their results keep the home's number types)."""

    __slots__ = ("home", "_k")

    def __init__(self, home):
        self.home = home
        lat0, lon0, alt0 = home
        plain = type(lat0) is float and type(lon0) is float and type(alt0) in (float, int)
        self._k = (math.sin(lat0), math.cos(lat0), lon0, float(alt0)) if plain else None

    def __call__(self, payload: bytes) -> tuple[Measurement, tuple]:
        if len(payload) != _SIZE_STATE:
            payload = _fit(payload, _SIZE_STATE, "HIL_STATE_QUATERNION")
        v = _S_STATE.unpack(payload)
        t, w, x, y, z, wx, wy, wz, lat, lon, alt, vx, vy, vz, _, _, _, _, _ = v
        # sum(v[1:8]) of decode_hil_state_quaternion, the same additions in the same order
        if not _isfinite(w + x + y + z + wx + wy + wz):
            raise _non_finite(v, 1, _STATE_FLOATS, "HIL_STATE_QUATERNION")
        if not w * w + x * x + y * y + z * z:
            raise _zero_quaternion()
        k = self._k
        if k is None:
            return hil.measurement_from_hil_state(hil.hil_state_from_wire(v), self.home), v
        sl0, cl0, lon0, alt0 = k
        # glmav.frames.geodetic_to_ned_xyz
        lat_rad = _radians(lat * 1e-7)
        dlon = _radians(lon * 1e-7) - lon0
        sl, cl = _sin(lat_rad), _cos(lat_rad)
        cdl = _cos(dlon)
        a = sl0 * sl + cl0 * cl * cdl
        a = (a if a > -1.0 else -1.0) if a < 1.0 else 1.0  # max(-1.0, min(1.0, a))
        c = _acos(a)
        g = c / _sin(c) if c > 1e-12 else 1.0
        # glmav.frames.euler_from_quat
        n = _sqrt(w * w + x * x + y * y + z * z)
        w, x, y, z = w / n, x / n, y / n, z / n
        sth = 2.0 * (w * y - z * x)
        sth = 1.0 if sth > 1.0 else (-1.0 if sth < -1.0 else sth)
        return _new(Measurement, (
            t * 1e-6,
            (g * (cl0 * sl - sl0 * cl * cdl) * EARTH_RADIUS_M,
             g * cl * _sin(dlon) * EARTH_RADIUS_M, alt0 - alt * 1e-3),
            (vx * 0.01, vy * 0.01, vz * 0.01),
            (_atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)), _asin(sth),
             _atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))),
            (wx, wy, wz),
        )), v


# Each encoder returns the same bytes as the message-tuple route it names (the tests compare
# them), with the conversions written out and no tuple built.
# Each returns the same bytes as the message-tuple route it names (the tests compare them), with
# the conversions above written out and no tuple built: the simulator encodes two of these and
# the autopilot one at every lockstep step.

_MG_PER_M_S2 = 1000.0 / G0_M_S2  # the k of hil_state_from_truth
_ACT_MODE = (MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_FLAG_CUSTOM_MODE_ENABLED | MODE_FLAG_SAFETY_ARMED)
# The HIL_ACTUATOR_CONTROLS frame: MAVLink 2 header (magic 0xFD, length 81, no flags, seq,
# sysid, compid, msgid 93 as 16 + 8 bits), time_usec, flags 1 = lockstep, controls[0:5], 44 zero
# bytes for controls[5:16] (0.0 as float32), mode. The constants are checked here:
_S_ACT_FRAME = struct.Struct("<BBBBBBBHBQQ5f44xB")
assert (MAGIC_V2, _S_ACT.size, MSG_ID_HIL_ACTUATOR_CONTROLS, FLAG_LOCKSTEP) == (0xFD, 81, 93, 1)
assert _S_ACT_FRAME.size == HEADER_LEN_V2 + _S_ACT.size
_ACT_EXTRA = BYTE[REGISTRY[MSG_ID_HIL_ACTUATOR_CONTROLS].crc_extra]
_CRC_PACK = struct.Struct("<H").pack


def _sat_i16(v: float) -> int:
    """saturate(v, -32768, 32767), inline."""
    r = round(v)
    return -32768 if r < -32768 else (32767 if r > 32767 else r)


def encode_hil_state_si(t_s: float, p_ned, v_ned, q_wxyz, omega_frd, accel_frd, home,
                        seq: int = 0, sysid: int = 1, compid: int = 1) -> bytes:
    """``encode_hil_state_quaternion(hil_state_from_truth(t_s, p_ned, v_ned, q_wxyz, omega_frd,
    accel_frd, home), seq, sysid, compid)`` (airspeed 0) in one call."""
    lat, lon, alt = ned_to_geodetic(p_ned, home)
    k = _MG_PER_M_S2
    return _ENC_STATE(_S_STATE.pack(
        round(t_s * 1e6), q_wxyz[0], q_wxyz[1], q_wxyz[2], q_wxyz[3],
        omega_frd[0], omega_frd[1], omega_frd[2],
        round(math.degrees(lat) * 1e7), round(math.degrees(lon) * 1e7), round(alt * 1000.0),
        _sat_i16(v_ned[0] * 100.0), _sat_i16(v_ned[1] * 100.0), _sat_i16(v_ned[2] * 100.0), 0, 0,
        _sat_i16(accel_frd[0] * k), _sat_i16(accel_frd[1] * k), _sat_i16(accel_frd[2] * k),
    ), seq, sysid, compid)


def encode_hil_sensor_si(t_s: float, accel_frd_m_s2, gyro_frd_rad_s, mag_frd_gauss,
                         abs_pressure_hPa: float, diff_pressure_hPa: float, pressure_alt_m: float,
                         temperature_degC: float, fields_updated: int, seq: int = 0,
                         sysid: int = 1, compid: int = 1) -> bytes:
    """``encode_hil_sensor(hil_sensor_from_si(t_s, ...), seq, sysid, compid)`` (sensor id 0) in
    one call."""
    a, g, m = accel_frd_m_s2, gyro_frd_rad_s, mag_frd_gauss
    return _ENC_SENSOR(_S_SENSOR.pack(
        round(t_s * 1e6), a[0], a[1], a[2], g[0], g[1], g[2], m[0], m[1], m[2], abs_pressure_hPa,
        diff_pressure_hPa, pressure_alt_m, temperature_degC, fields_updated, 0,
    ), seq, sysid, compid)


def encode_actuator_command(time_usec: int, cmd: ActuatorCommand, params, armed: bool,
                            deploy: bool = False, seq: int = 0, sysid: int = 1,
                            compid: int = 1) -> bytes:
    """The lockstep answer in one call: ``encode_hil_actuator_controls(hil_actuator_controls(
    time_usec, controls_from_actuators(cmd, params), armed), seq, sysid, compid)``, with
    :func:`with_deploy` applied to the controls when ``deploy``."""
    # _clip written out: NaN -> 0, then the range (x != x only for NaN)
    c0 = cmd[0] / params.omega1_max_rad_s
    c0 = 0.0 if c0 != c0 else (0.0 if c0 < 0.0 else (1.0 if c0 > 1.0 else c0))
    c1 = cmd[1] / params.omega2_max_rad_s
    c1 = 0.0 if c1 != c1 else (0.0 if c1 < 0.0 else (1.0 if c1 > 1.0 else c1))
    d = params.delta_max_rad
    c2 = cmd[2] / d
    c2 = 0.0 if c2 != c2 else (-1.0 if c2 < -1.0 else (1.0 if c2 > 1.0 else c2))
    c3 = cmd[3] / d
    c3 = 0.0 if c3 != c3 else (-1.0 if c3 < -1.0 else (1.0 if c3 > 1.0 else c3))
    # the whole frame in one pack: the header of FrameEncoder, the payload with controls[5:16]
    # as zero pad bytes (0.0 as float32), never truncated (its last byte, mode, is not 0)
    body = _S_ACT_FRAME.pack(0xFD, 81, 0, 0, seq & 0xFF, sysid, compid, 93, 0, time_usec, 1,
                             c0, c1, c2, c3, 1.0 if deploy else 0.0, _ACT_MODE[bool(armed)])
    return body + _CRC_PACK(_crc16(_ACT_EXTRA, _crc16(body[1:])))
