"""The telemetry's state streams framed by one compiled call, byte for byte the payload route of
:mod:`autopilot.mavlink.telemetry` (``*_payloads``) framed by ``glmav.mav.codec.FrameEncoder``.

The ground-station telemetry of an unsigned link is ~440 frames a simulated second, most of them
the seven streams made of the snapshot alone: ATTITUDE, ATTITUDE_QUATERNION, LOCAL_POSITION_NED,
GLOBAL_POSITION_INT, POSITION_TARGET_LOCAL_NED, ACTUATOR_OUTPUT_STATUS and the 13
NAMED_VALUE_FLOATs. :func:`state_frames` writes the frames of a run of them (the streams due at
one tick, in the order the tick sends them) into a preallocated ``uint8`` array, each with the
next sequence number, and returns how many it wrote (their end positions in ``ends``), or -1
where the payload route raises (a float beyond float32, a NaN or inf where the wire wants an
integer, a time beyond the integer fields, an infinite angle or distance whose sine CPython
refuses, a NaN attitude (the quaternion's NaN sign bit is CPython's arithmetic's), a point whose
``math.hypot`` takes CPython's subnormal route): the caller then takes the payload route, which
raises the same error at the same frame.

The snapshot's values come in one ``float64`` array (:data:`LAYOUT`), filled by one
``struct.pack_into`` (:func:`fill`); the conversions are ``glmav.mav.units``' written out
(``boot_ms``, ``boot_us``, ``degE7``, ``saturate_finite``), ``glmav.frames.quat_from_euler`` and
``ned_to_geodetic`` with the operations in their order (``glmav.mav.hil_kernel``'s writers and its
``math.hypot``), numba's float ``%`` being CPython's. numba without fastmath (``glmav.jit``).
tests/twins/test_telemetry_kernel.py holds every frame to the payload route.
"""

from __future__ import annotations

import math
import struct

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.mavlink import telemetry as tm
from glmav import jit
from glmav.frames import EARTH_RADIUS_M
from glmav.mav.codec import REGISTRY
from glmav.mav.hil_kernel import _finish, _hypot, _put_f32, _put_int, _round_in

M = mavlink2
ATT, ATT_Q = M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
LPOS, GPOS = M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
TARGET = M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED
ACT, NVF = M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT
#: the streams this kernel frames, in the order it frames a run of them (bit i of a run's mask:
#: ``STREAMS[i]``): the order of ``telemetry.DEFAULT_RATES_HZ``, which ``Streams.due`` keeps
STREAMS = (ATT, ATT_Q, LPOS, GPOS, TARGET, ACT, NVF)
BIT = {mid: 1 << i for i, mid in enumerate(STREAMS)}
_X = {mid: REGISTRY[mid].crc_extra for mid in STREAMS}
X_ATT, X_ATT_Q, X_LPOS, X_GPOS = _X[ATT], _X[ATT_Q], _X[LPOS], _X[GPOS]
X_TARGET, X_ACT, X_NVF = _X[TARGET], _X[ACT], _X[NVF]
FRAME_LOCAL_NED = M.MAV_FRAME_LOCAL_NED
_RAD_TO_DEG = 180.0 / math.pi  # math.degrees: x * (180 / pi), as CPython's radToDeg
_R = EARTH_RADIUS_M
#: the names of the NAMED_VALUE_FLOATs (telemetry._NAMES), NUL-padded to the 10-byte field
NAMES = np.zeros((len(tm._NAMES), 10), np.uint8)
for _i, _n in enumerate(tm._NAMES):
    NAMES[_i, :len(_n)] = np.frombuffer(_n, np.uint8)

#: The value array: t_s; the measurement's p, v, eta, omega; the reference's p, v, a, psi,
#: psi rate; the command; the 13 named values; home (lat, lon, alt), sin and cos of its
#: latitude; home's down (m, about the origin). Offsets:
LAYOUT = ("t", "p", "v", "eta", "w", "rp0", "rp1", "rp2", "psi0", "psi1", "cmd", "named", "home",
          "sl0", "cl0", "home_d")
_T, _P, _V, _E, _W, _RP0, _RP1, _RP2, _PSI0, _PSI1 = 0, 1, 4, 7, 10, 13, 16, 19, 22, 23
_CMD, _NAMED, _HOME, _SL0, _CL0, _HOME_D = 24, 28, 41, 44, 45, 46
N_VALUES = 47
_PACK = struct.Struct(f"<{N_VALUES}d").pack_into
MAX_BYTES = 1024  # all seven streams: 40 + 60 + 40 + 40 + 63 + 152 (before truncation) + 13 * 30
MAX_FRAMES = 19


def _boot_ms(t):
    """``units.boot_ms``: (value, ok); not ok where ``int`` raises (NaN, inf)."""
    if not math.isfinite(t):
        return 0, False
    x = t * 1e3
    if x >= 4294967295.0:
        return 4294967295, True
    if x < 1.0:
        return 0, True
    return int(x), True


def _boot_us(t):
    """``units.boot_us`` for the uint64 field: (value, ok); not ok where ``int`` raises or the
    value is past int64 (the payload route decides those)."""
    if not math.isfinite(t):
        return 0, False
    x = t * 1e6
    if x >= 9.2e18:
        return 0, False
    if x < 1.0:
        return 0, True
    return int(x), True


def _sat(v, lo, hi):
    """``units.saturate_finite``: NaN / inf -> 0, else round (half to even) and clamp."""
    if not math.isfinite(v):
        return 0
    if v >= hi:
        return hi
    if v <= lo:
        return lo
    return round(v)


def _floats(out, i, v, a, n, s32, u32):
    """``n`` float32 fields of ``v[a:a + n]`` at ``out[i]``; False where struct raises."""
    ok = True
    for j in range(n):
        ok &= _put_f32(out, i + 4 * j, v[a + j], s32, u32)
    return ok


def _att(out, pos, v, ms, seq, sysid, compid, s32, u32):
    b = pos + 10
    _put_int(out, b, ms, 4)
    if not (_floats(out, b + 4, v, _E, 3, s32, u32) and _floats(out, b + 16, v, _W, 3, s32, u32)):
        return -1
    return _finish(out, pos, 28, ATT, X_ATT, seq, sysid, compid)


def _att_q(out, pos, v, ms, seq, sysid, compid, s32, u32):
    # glmav.frames.quat_from_euler
    ph, th, ps = 0.5 * v[_E], 0.5 * v[_E + 1], 0.5 * v[_E + 2]
    if not (math.isfinite(ph) and math.isfinite(th) and math.isfinite(ps)):
        # inf: CPython's sin / cos raise ValueError (numba's return NaN); NaN: the NaN that
        # comes out of the arithmetic may carry another sign bit than CPython's: its route
        return -1
    cf, sf = math.cos(ph), math.sin(ph)
    ct, st = math.cos(th), math.sin(th)
    cp, sp = math.cos(ps), math.sin(ps)
    b = pos + 10
    _put_int(out, b, ms, 4)
    ok = _put_f32(out, b + 4, cf * ct * cp + sf * st * sp, s32, u32)
    ok &= _put_f32(out, b + 8, sf * ct * cp - cf * st * sp, s32, u32)
    ok &= _put_f32(out, b + 12, cf * st * cp + sf * ct * sp, s32, u32)
    ok &= _put_f32(out, b + 16, cf * ct * sp - sf * st * cp, s32, u32)
    ok &= _floats(out, b + 20, v, _W, 3, s32, u32)
    if not ok:
        return -1
    for j in range(16):  # repr_offset_q: 0.0, 0.0, 0.0, 0.0
        out[b + 32 + j] = 0
    return _finish(out, pos, 48, ATT_Q, X_ATT_Q, seq, sysid, compid)


def _lpos(out, pos, v, ms, seq, sysid, compid, s32, u32):
    b = pos + 10
    _put_int(out, b, ms, 4)
    if not (_floats(out, b + 4, v, _P, 3, s32, u32) and _floats(out, b + 16, v, _V, 3, s32, u32)):
        return -1
    return _finish(out, pos, 28, LPOS, X_LPOS, seq, sysid, compid)


def _gpos(out, pos, v, ms, seq, sysid, compid):
    # glmav.frames.ned_to_geodetic (the home's sin and cos as it computes them, in v)
    lat0, lon0, alt0 = v[_HOME], v[_HOME + 1], v[_HOME + 2]
    sl0, cl0 = v[_SL0], v[_CL0]
    p0, p1, p2 = v[_P], v[_P + 1], v[_P + 2]
    xr, yr = p0 / _R, p1 / _R
    c = _hypot(xr, yr)
    if c < 0.0:
        return -1
    if math.isinf(c):
        return -1  # CPython's sin raises ValueError
    if c > 1e-12:
        sc, cc = math.sin(c), math.cos(c)
        s = cc * sl0 + xr * sc * cl0 / c
        if s > 1.0 or s < -1.0:
            return -1  # CPython's asin raises ValueError
        lat = math.asin(s)
        lon = lon0 + math.atan2(yr * sc, c * cl0 * cc - xr * sl0 * sc)
    else:
        lat, lon = lat0, lon0
    alt = alt0 - p2
    b = pos + 10
    _put_int(out, b, ms, 4)
    r, ok = _round_in(lat * _RAD_TO_DEG * 1e7, -2147483648, 2147483647)
    _put_int(out, b + 4, r, 4)
    r, good = _round_in(lon * _RAD_TO_DEG * 1e7, -2147483648, 2147483647)
    ok &= good
    _put_int(out, b + 8, r, 4)
    if not ok:
        return -1
    _put_int(out, b + 12, _sat(alt * 1e3, -2147483648, 2147483647), 4)
    _put_int(out, b + 16, _sat((v[_HOME_D] - p2) * 1e3, -2147483648, 2147483647), 4)
    for j in range(3):
        _put_int(out, b + 20 + 2 * j, _sat(v[_V + j] * 100.0, -32768, 32767), 2)
    # Python's float %: numba's is CPython's float_rem (fmod, then the divisor's sign)
    _put_int(out, b + 26, _sat((v[_E + 2] * _RAD_TO_DEG) % 360.0 * 100.0, 0, 35999), 2)
    return _finish(out, pos, 28, GPOS, X_GPOS, seq, sysid, compid)


def _target(out, pos, v, ms, seq, sysid, compid, s32, u32):
    b = pos + 10
    _put_int(out, b, ms, 4)
    if not _floats(out, b + 4, v, _RP0, 11, s32, u32):  # p, v, a, yaw, yaw rate
        return -1
    _put_int(out, b + 48, 0, 2)  # type_mask: nothing ignored
    out[b + 50] = FRAME_LOCAL_NED
    return _finish(out, pos, 51, TARGET, X_TARGET, seq, sysid, compid)


def _act(out, pos, v, seq, sysid, compid, s32, u32):
    us, ok = _boot_us(v[_T])
    if not ok:
        return -1
    b = pos + 10
    _put_int(out, b, us, 8)
    _put_int(out, b + 8, 4, 4)  # active
    if not _floats(out, b + 12, v, _CMD, 4, s32, u32):
        return -1
    for j in range(112):  # actuator[4:32]: 0.0
        out[b + 28 + j] = 0
    return _finish(out, pos, 140, ACT, X_ACT, seq, sysid, compid)


def _nvf(out, pos, v, k, ms, seq, sysid, compid, s32, u32):
    b = pos + 10
    _put_int(out, b, ms, 4)
    if not _put_f32(out, b + 4, v[_NAMED + k], s32, u32):
        return -1
    for j in range(10):
        out[b + 8 + j] = NAMES[k, j]
    return _finish(out, pos, 18, NVF, X_NVF, seq, sysid, compid)


def state_frames(out, mask, v, has_meas, has_ref, has_out, seq, sysid, compid, ends):
    """The frames of the state streams of ``mask`` (bit i: ``STREAMS[i]``), in that order, at
    ``out[0:]`` with the sequence numbers ``seq``, ``seq + 1``, ... (mod 256): how many (their
    ends in ``ends``), or -1 where the payload route raises. A stream without what it is made of
    (no measurement, reference or controller output) sends nothing, as its payload function's
    None."""
    s32 = np.empty(1, np.float32)
    u32 = s32.view(np.uint32)
    ms, ms_ok = _boot_ms(v[_T])
    pos = 0
    k = 0
    for i in range(7):
        if not (mask >> i) & 1:
            continue
        if i <= 3 and not has_meas or i == 4 and not has_ref:
            continue
        if i == 6:
            if not has_out:
                continue
            if not ms_ok:
                return -1
            for j in range(13):
                pos = _nvf(out, pos, v, j, ms, seq + k, sysid, compid, s32, u32)
                if pos < 0:
                    return -1
                ends[k] = pos
                k += 1
            continue
        if i == 5:
            pos = _act(out, pos, v, seq + k, sysid, compid, s32, u32)
        elif not ms_ok:
            return -1
        elif i == 0:
            pos = _att(out, pos, v, ms, seq + k, sysid, compid, s32, u32)
        elif i == 1:
            pos = _att_q(out, pos, v, ms, seq + k, sysid, compid, s32, u32)
        elif i == 2:
            pos = _lpos(out, pos, v, ms, seq + k, sysid, compid, s32, u32)
        elif i == 3:
            pos = _gpos(out, pos, v, ms, seq + k, sysid, compid)
        else:
            pos = _target(out, pos, v, ms, seq + k, sysid, compid, s32, u32)
        if pos < 0:
            return -1
        ends[k] = pos
        k += 1
    return k


_boot_ms = jit.njit(_boot_ms, inline="always")
_boot_us = jit.njit(_boot_us, inline="always")
_sat = jit.njit(_sat, inline="always")
_floats = jit.njit(_floats, inline="always")
_att = jit.njit(_att, inline="always")
_att_q = jit.njit(_att_q, inline="always")
_lpos = jit.njit(_lpos, inline="always")
_gpos = jit.njit(_gpos, inline="always")
_target = jit.njit(_target, inline="always")
_act = jit.njit(_act, inline="always")
_nvf = jit.njit(_nvf, inline="always")
state_frames = jit.njit(state_frames)


def arrays() -> tuple[np.ndarray, bytearray, np.ndarray, np.ndarray]:
    """``(out, raw, values, ends)`` for :func:`state_frames`; ``values`` is a view of ``raw``,
    which :func:`fill` packs."""
    raw = bytearray(8 * N_VALUES)
    return (np.zeros(MAX_BYTES, np.uint8), raw, np.frombuffer(raw, np.float64),
            np.zeros(MAX_FRAMES, np.int64))


_Z3 = (0.0, 0.0, 0.0)
_Z13 = (0.0,) * 13


def fill(raw: bytearray, s, home, sl0: float, cl0: float, home_d_m: float) -> tuple:
    """Pack the snapshot ``s`` (``telemetry.Snapshot``) into ``raw`` (:data:`LAYOUT`); returns
    (has_meas, has_ref, has_out). Raises (TypeError, ValueError, OverflowError, IndexError)
    where a value is not a float of the expected shape: the caller takes the payload route."""
    m, r, o, c = s.meas, s.reference, s.output, s.command
    if m is not None:
        p, vel, eta, w = m.p_ned_m, m.v_ned_m_s, m.eta_rad, m.omega_frd_rad_s
        if not len(p) == len(vel) == len(eta) == len(w) == 3:
            raise ValueError("not a 3-vector")
    else:
        p = vel = eta = w = _Z3
    if r is not None:
        rp, rpsi = r.p, r.psi
        p0, p1, p2 = rp[0], rp[1], rp[2]
        if not len(p0) == len(p1) == len(p2) == 3:
            raise ValueError("not a 3-vector")
        psi0, psi1 = rpsi[0], rpsi[1]
    else:
        p0 = p1 = p2 = _Z3
        psi0 = psi1 = 0.0
    named = tm._named_float_values(o) if o is not None else _Z13
    _PACK(raw, 0, s.t_s, *p, *vel, *eta, *w, *p0, *p1, *p2, psi0, psi1, c[0], c[1], c[2], c[3],
          *named, home[0], home[1], home[2], sl0, cl0, home_d_m)
    return m is not None, r is not None, o is not None


def load() -> None:
    """Load :func:`state_frames` now (compile it, on a first run)."""
    out, _, v, ends = arrays()
    state_frames(out, 0x7F, v, True, True, True, 0, 1, 1, ends)
