"""The sim link's frames compiled with numba, byte for byte :mod:`glmav.mav.hil_fast` (and so
:mod:`glmav.mav.hil`'s message-tuple route).

What the simulator writes at every lockstep step, without the interpreter: the MAVLink 2 frame
(header, payload with its trailing zeros truncated, at least one byte kept, X.25 checksum
CRC-16/MCRF4XX over the frame after the magic and then the message's CRC_EXTRA byte, the
sequence number given), the HIL_STATE_QUATERNION of an SI state around a home
(``glmav.frames.ned_to_geodetic`` with CPython's ``math.hypot`` written out: :func:`_hypot`) and
the HIL_SENSOR of SI readings. Each writer puts one frame into a preallocated ``uint8`` array at
a position and returns the position after it, or -1 where ``struct`` would raise (a float out of
float32 range, an integer field out of its range, NaN or inf where the wire wants an integer):
the caller then takes the Python route, which raises the reference's error.

The Python entries :func:`encode_hil_state_si` and :func:`encode_hil_sensor_si` (the twins of
``hil_fast``'s, for the tests and for callers that want one frame) wrap the compiled writers;
the simulator's fused step (``sitl.wire_kernel``) calls the writers from compiled code. numba
without fastmath: the reference's operations in its order, ``round`` half to even as Python's,
``float32`` conversion round to nearest as ``struct``'s. tests/twins/test_hil_kernel.py holds
every byte to the reference.
"""

from __future__ import annotations

import math

import numpy as np

from glmav import jit
from glmav.frames import EARTH_RADIUS_M
from glmav.mav import codec_kernel, hil, hil_fast
from glmav.mav.codec import REGISTRY
from glmav.mav.crc import _TABLE

CRC_TABLE = np.array(_TABLE, dtype=np.uint16)
EXTRA_STATE = REGISTRY[hil.MSG_ID_HIL_STATE_QUATERNION].crc_extra
EXTRA_SENSOR = REGISTRY[hil.MSG_ID_HIL_SENSOR].crc_extra
MSG_STATE = hil.MSG_ID_HIL_STATE_QUATERNION
MSG_SENSOR = hil.MSG_ID_HIL_SENSOR
MSG_ACT = hil.MSG_ID_HIL_ACTUATOR_CONTROLS
_MG_PER_M_S2 = 1000.0 / hil.G0_M_S2  # hil_fast._MG_PER_M_S2
_RAD_TO_DEG = 180.0 / math.pi  # math.degrees: x * (180 / pi), as CPython's radToDeg
_DEG_TO_RAD = math.pi / 180.0  # math.radians: x * (pi / 180), as CPython's degToRad
_R = EARTH_RADIUS_M
_T27 = 134217729.0  # 2 ** 27 + 1, Veltkamp's splitting constant
#: the largest frame the writers put (HIL_SENSOR: 10 + 65 + 2)
MAX_FRAME = 77


def _hypot(a, b):
    """``math.hypot(a, b)`` as CPython 3.11 computes it (``vector_norm``: scaled, the squares
    summed with their rounding errors, one Newton correction), bit for bit; -1.0 for the
    subnormal case it handles by another route (the caller falls back)."""
    a = abs(a)
    b = abs(b)
    mx = 0.0  # math_hypot's running max: a NaN never becomes it, an inf wins over a NaN
    if a > mx:
        mx = a
    if b > mx:
        mx = b
    if math.isinf(mx):
        return mx
    if math.isnan(a) or math.isnan(b):
        return math.nan
    if mx == 0.0:
        return mx
    _, e = math.frexp(mx)
    if e < -1023:
        return -1.0
    scale = math.ldexp(1.0, -e)
    csum = 1.0
    frac1 = 0.0
    frac2 = 0.0
    frac3 = 0.0
    for i in range(2):
        x = (a if i == 0 else b) * scale
        t = x * _T27
        hi = t - (t - x)
        lo = x - hi
        x = hi * hi
        old = csum
        csum += x
        frac1 += (old - csum) + x
        x = 2.0 * hi * lo
        old = csum
        csum += x
        frac2 += (old - csum) + x
        frac3 += lo * lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2 + frac3))
    x = h
    t = x * _T27
    hi = t - (t - x)
    lo = x - hi
    x = -hi * hi
    old = csum
    csum += x
    frac1 += (old - csum) + x
    x = -2.0 * hi * lo
    old = csum
    csum += x
    frac2 += (old - csum) + x
    x = -lo * lo
    old = csum
    csum += x
    frac3 += (old - csum) + x
    x = csum - 1.0 + (frac1 + frac2 + frac3)
    return (h + x / (2.0 * h)) / scale


def _crc(buf, start, end, crc):
    """CRC-16/MCRF4XX of ``buf[start:end]`` continuing from ``crc`` (``glmav.mav.crc``)."""
    for i in range(start, end):
        crc = (crc >> 8) ^ CRC_TABLE[(crc ^ buf[i]) & 0xFF]
    return crc


def _put_int(out, i, v, n):
    """``n`` little-endian bytes of the integer ``v`` (two's complement) at ``out[i]``."""
    for j in range(n):
        out[i + j] = (v >> (8 * j)) & 0xFF


def _put_f32(out, i, x, s32, u32):
    """``struct.pack('<f', x)`` at ``out[i]``; False where struct raises (overflow)."""
    s32[0] = x
    y = s32[0]
    if math.isinf(y) and not math.isinf(x):
        return False
    _put_int(out, i, np.int64(u32[0]), 4)
    return True


def _round_in(v, lo, hi):
    """``round(v)`` when it lies in [lo, hi] (lo, hi integers below 2**62 in size), else the
    flag that struct (or round itself: NaN, inf) would raise: (value, ok)."""
    if not (v >= lo - 0.5 and v <= hi + 0.5):  # NaN fails too
        return 0, False
    r = round(v)
    if r < lo or r > hi:
        return 0, False
    return r, True


def _sat_i16(v):
    """``hil_fast._sat_i16``: round then saturate to int16; (value, ok) with NaN / inf not ok
    (round raises)."""
    if not math.isfinite(v):
        return 0, False
    if v >= 32767.5:
        return 32767, True
    if v <= -32768.5:
        return -32768, True
    return round(v), True


def _finish(out, pos, plen, msgid, extra, seq, sysid, compid):
    """The MAVLink 2 frame around the full payload already at ``out[pos + 10:pos + 10 +
    plen]``: trailing zeros truncated (one byte kept), header, checksum; the end position."""
    n = plen
    while n > 1 and out[pos + 9 + n] == 0:
        n -= 1
    out[pos] = 0xFD
    out[pos + 1] = n
    out[pos + 2] = 0
    out[pos + 3] = 0
    out[pos + 4] = seq & 0xFF
    out[pos + 5] = sysid & 0xFF
    out[pos + 6] = compid & 0xFF
    out[pos + 7] = msgid & 0xFF
    out[pos + 8] = (msgid >> 8) & 0xFF
    out[pos + 9] = (msgid >> 16) & 0xFF
    end = pos + 10 + n
    crc = _crc(out, pos + 1, end, 0xFFFF)
    crc = (crc >> 8) ^ CRC_TABLE[(crc ^ extra) & 0xFF]
    out[end] = crc & 0xFF
    out[end + 1] = (crc >> 8) & 0xFF
    return end + 2


def _state_frame(out, pos, t_s, p0, p1, p2, v0, v1, v2, q0, q1, q2, q3, w0, w1, w2, a0, a1,
                 a2, lat0, lon0, alt0, sl0, cl0, seq, sysid, compid, s32, u32):
    """``hil_fast.encode_hil_state_si`` at ``out[pos]`` (``sl0``, ``cl0``: sin and cos of the
    home latitude ``lat0``); the end position, or -1 where the reference raises."""
    # glmav.frames.ned_to_geodetic
    xr, yr = p0 / _R, p1 / _R
    c = _hypot(xr, yr)
    if c < 0.0:
        return -1
    if c > 1e-12:
        sc, cc = math.sin(c), math.cos(c)
        lat = math.asin(cc * sl0 + xr * sc * cl0 / c)
        lon = lon0 + math.atan2(yr * sc, c * cl0 * cc - xr * sl0 * sc)
    else:
        lat, lon = lat0, lon0
    alt = alt0 - p2
    b = pos + 10
    ok = True
    r, good = _round_in(t_s * 1e6, 0, 2**62)
    ok &= good
    _put_int(out, b, r, 8)
    ok &= _put_f32(out, b + 8, q0, s32, u32)
    ok &= _put_f32(out, b + 12, q1, s32, u32)
    ok &= _put_f32(out, b + 16, q2, s32, u32)
    ok &= _put_f32(out, b + 20, q3, s32, u32)
    ok &= _put_f32(out, b + 24, w0, s32, u32)
    ok &= _put_f32(out, b + 28, w1, s32, u32)
    ok &= _put_f32(out, b + 32, w2, s32, u32)
    r, good = _round_in(lat * _RAD_TO_DEG * 1e7, -2147483648, 2147483647)
    ok &= good
    _put_int(out, b + 36, r, 4)
    r, good = _round_in(lon * _RAD_TO_DEG * 1e7, -2147483648, 2147483647)
    ok &= good
    _put_int(out, b + 40, r, 4)
    r, good = _round_in(alt * 1000.0, -2147483648, 2147483647)
    ok &= good
    _put_int(out, b + 44, r, 4)
    k = _MG_PER_M_S2
    i = b + 48
    for v in (v0 * 100.0, v1 * 100.0, v2 * 100.0):
        r, good = _sat_i16(v)
        ok &= good
        _put_int(out, i, r, 2)
        i += 2
    _put_int(out, i, 0, 4)  # ind_airspeed, true_airspeed
    i += 4
    for v in (a0 * k, a1 * k, a2 * k):
        r, good = _sat_i16(v)
        ok &= good
        _put_int(out, i, r, 2)
        i += 2
    if not ok:
        return -1
    return _finish(out, pos, 64, MSG_STATE, EXTRA_STATE, seq, sysid, compid)


def _sensor_frame(out, pos, t_s, a0, a1, a2, g0, g1, g2, m0, m1, m2, abs_hpa, diff_hpa,
                  alt_m, temp_c, fields, seq, sysid, compid, s32, u32):
    """``hil_fast.encode_hil_sensor_si`` (sensor id 0) at ``out[pos]``; the end position, or
    -1 where the reference raises."""
    b = pos + 10
    r, ok = _round_in(t_s * 1e6, 0, 2**62)
    _put_int(out, b, r, 8)
    i = b + 8
    for v in (a0, a1, a2, g0, g1, g2, m0, m1, m2, abs_hpa, diff_hpa, alt_m, temp_c):
        ok &= _put_f32(out, i, v, s32, u32)
        i += 4
    _put_int(out, i, fields, 4)
    out[i + 4] = 0  # id
    if not ok:
        return -1
    return _finish(out, pos, 65, MSG_SENSOR, EXTRA_SENSOR, seq, sysid, compid)


def _one_state(out, t_s, p, v, q, w, a, home, sl0, cl0, seq, sysid, compid):
    s32 = np.empty(1, np.float32)
    u32 = s32.view(np.uint32)
    return _state_frame(out, 0, t_s, p[0], p[1], p[2], v[0], v[1], v[2], q[0], q[1], q[2], q[3],
                        w[0], w[1], w[2], a[0], a[1], a[2], home[0], home[1], home[2], sl0, cl0,
                        seq, sysid, compid, s32, u32)


def _one_sensor(out, t_s, a, g, m, abs_hpa, diff_hpa, alt_m, temp_c, fields, seq, sysid, compid):
    s32 = np.empty(1, np.float32)
    u32 = s32.view(np.uint32)
    return _sensor_frame(out, 0, t_s, a[0], a[1], a[2], g[0], g[1], g[2], m[0], m[1], m[2],
                         abs_hpa, diff_hpa, alt_m, temp_c, fields, seq, sysid, compid, s32, u32)


def _get_uint(buf, i, n):
    v = np.int64(0)
    for j in range(n):
        v |= np.int64(buf[i + j]) << (8 * j)
    return v


def _get_int(buf, i, n):
    v = _get_uint(buf, i, n)
    if v >= np.int64(1) << (8 * n - 1):
        v -= np.int64(1) << (8 * n)
    return v


def _get_f32(buf, i, u32, s32):
    u32[0] = _get_uint(buf, i, 4)
    return np.float64(s32[0])


def _fitted(buf, a, b, size, pay):
    """The payload ``buf[a:b]`` zero-extended to ``size`` bytes in ``pay``; False when it is
    longer (``hil._fit``'s HilDecodeError)."""
    n = b - a
    if n > size:
        return False
    for i in range(n):
        pay[i] = buf[a + i]
    for i in range(n, size):
        pay[i] = 0
    return True


def _state(pay, k, v, u32, s32):
    """``hil_fast.StateDecoder`` (``k`` = its sin / cos of the home latitude, home longitude,
    altitude) of a fitted payload into ``v[1:14]`` (t, p, v, eta, omega); False where it raises
    (a non-finite float, a zero quaternion)."""
    t = np.uint64(_get_uint(pay, 0, 8))
    w, x, y, z = (_get_f32(pay, 8, u32, s32), _get_f32(pay, 12, u32, s32),
                  _get_f32(pay, 16, u32, s32), _get_f32(pay, 20, u32, s32))
    wx, wy, wz = (_get_f32(pay, 24, u32, s32), _get_f32(pay, 28, u32, s32),
                  _get_f32(pay, 32, u32, s32))
    if not math.isfinite(w + x + y + z + wx + wy + wz):
        return False
    if not w * w + x * x + y * y + z * z:
        return False
    lat, lon, alt = _get_int(pay, 36, 4), _get_int(pay, 40, 4), _get_int(pay, 44, 4)
    vx, vy, vz = _get_int(pay, 48, 2), _get_int(pay, 50, 2), _get_int(pay, 52, 2)
    sl0, cl0, lon0, alt0 = k[0], k[1], k[2], k[3]
    lat_rad = (lat * 1e-7) * _DEG_TO_RAD
    dlon = (lon * 1e-7) * _DEG_TO_RAD - lon0
    sl, cl = math.sin(lat_rad), math.cos(lat_rad)
    cdl = math.cos(dlon)
    a = sl0 * sl + cl0 * cl * cdl
    a = (a if a > -1.0 else -1.0) if a < 1.0 else 1.0
    c = math.acos(a)
    g = c / math.sin(c) if c > 1e-12 else 1.0
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    sth = 2.0 * (w * y - z * x)
    sth = 1.0 if sth > 1.0 else (-1.0 if sth < -1.0 else sth)
    v[1] = np.float64(t) * 1e-6
    v[2] = g * (cl0 * sl - sl0 * cl * cdl) * _R
    v[3] = g * cl * math.sin(dlon) * _R
    v[4] = alt0 - alt * 1e-3
    v[5], v[6], v[7] = vx * 0.01, vy * 0.01, vz * 0.01
    v[8] = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    v[9] = math.asin(sth)
    v[10] = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    v[11], v[12], v[13] = wx, wy, wz
    return True


def _sensor_time(pay, u32, s32):
    """``hil_fast.hil_sensor_time_usec`` of a fitted payload: (time_usec, all 13 floats
    finite)."""
    ok = True
    for i in range(13):
        ok &= math.isfinite(_get_f32(pay, 8 + 4 * i, u32, s32))
    return _get_uint(pay, 0, 8), ok


def _receive(buf, n, table, desc, cnt, k, vals, times):
    """``StreamParser.feed`` then, for each frame, what ``AutopilotCore.handle`` decodes:
    HIL_STATE_QUATERNION through ``hil_fast.StateDecoder`` around the home ``k`` into
    ``vals[i, 1:14]``, HIL_SENSOR's time into ``times[i]``; ``vals[i, 0]`` is 1 for a frame
    decoded here, 0 for any other (another message, or one the caller decodes with the Python
    decoders: what they reject or a time past 2**63)."""
    pos, nf, discarded, nbytes = codec_kernel.scan(buf, 0, n, False, table, desc, cnt)
    s32 = np.empty(1, np.float32)
    u32 = s32.view(np.uint32)
    pay = np.empty(80, np.uint8)
    for i in range(nf):
        msgid, a, b = desc[i, 0], desc[i, 4], desc[i, 5]
        vals[i, 0] = 0.0
        if msgid == MSG_STATE:
            if _fitted(buf, a, b, 64, pay) and _state(pay, k, vals[i], u32, s32):
                vals[i, 0] = 1.0
        elif msgid == MSG_SENSOR:
            if _fitted(buf, a, b, 65, pay):
                t, ok = _sensor_time(pay, u32, s32)
                if ok and t >= 0:
                    times[i] = t
                    vals[i, 0] = 1.0
    return pos, nf, discarded, nbytes


def _answers(buf, n, table, desc, cnt, lim, vals, times):
    """``StreamParser.feed`` then, for each HIL_ACTUATOR_CONTROLS, what ``SimWire`` makes of it
    (``decode_hil_actuator_controls``, ``actuators_from_controls_checked`` with the limits
    ``lim`` = omega1_max, omega2_max, delta_max): ``vals[i]`` = 1, 0, the command, the clip
    mask, controls[4], and ``times[i]`` the time echoed; ``vals[i, 0]`` 0 for any other frame
    (another message, or one the caller decodes in Python: what it rejects)."""
    pos, nf, discarded, nbytes = codec_kernel.scan(buf, 0, n, False, table, desc, cnt)
    s32 = np.empty(1, np.float32)
    u32 = s32.view(np.uint32)
    pay = np.empty(96, np.uint8)
    for i in range(nf):
        vals[i, 0] = 0.0
        if desc[i, 0] != MSG_ACT or not _fitted(buf, desc[i, 4], desc[i, 5], 81, pay):
            continue
        t = _get_uint(pay, 0, 8)
        ok = t >= 0
        for j in range(16):
            ok &= math.isfinite(_get_f32(pay, 16 + 4 * j, u32, s32))
        if not ok:
            continue
        c0, c1 = _get_f32(pay, 16, u32, s32), _get_f32(pay, 20, u32, s32)
        c2, c3 = _get_f32(pay, 24, u32, s32), _get_f32(pay, 28, u32, s32)
        mask = 0
        if not (0.0 <= c0 <= 1.0 and 0.0 <= c1 <= 1.0 and -1.0 <= c2 <= 1.0
                and -1.0 <= c3 <= 1.0):  # hil._clip of each channel (no NaN: finite)
            if c0 < 0.0 or c0 > 1.0:
                c0 = 0.0 if c0 < 0.0 else 1.0
                mask |= 1
            if c1 < 0.0 or c1 > 1.0:
                c1 = 0.0 if c1 < 0.0 else 1.0
                mask |= 2
            if c2 < -1.0 or c2 > 1.0:
                c2 = -1.0 if c2 < -1.0 else 1.0
                mask |= 4
            if c3 < -1.0 or c3 > 1.0:
                c3 = -1.0 if c3 < -1.0 else 1.0
                mask |= 8
        vals[i, 0] = 1.0
        times[i] = t
        vals[i, 2] = c0 * lim[0]
        vals[i, 3] = c1 * lim[1]
        vals[i, 4] = c2 * lim[2]
        vals[i, 5] = c3 * lim[2]
        vals[i, 6] = mask
        vals[i, 7] = _get_f32(pay, 32, u32, s32)
    return pos, nf, discarded, nbytes


_hypot = jit.njit(_hypot)
_crc = jit.njit(_crc)
_put_int = jit.njit(_put_int)
_put_f32 = jit.njit(_put_f32)
_round_in = jit.njit(_round_in)
_sat_i16 = jit.njit(_sat_i16)
_finish = jit.njit(_finish)
_state_frame = jit.njit(_state_frame)
_sensor_frame = jit.njit(_sensor_frame)
_one_state = jit.njit(_one_state)
_one_sensor = jit.njit(_one_sensor)
_get_uint = jit.njit(_get_uint)
_get_int = jit.njit(_get_int)
_get_f32 = jit.njit(_get_f32)
_fitted = jit.njit(_fitted)
_state = jit.njit(_state)
_sensor_time = jit.njit(_sensor_time)
receive = jit.njit(_receive)
answers = jit.njit(_answers)
ROWS = 64  # the rows of ``vals`` and ``times``: codec's _DESC_ROWS


def receive_arrays() -> tuple[np.ndarray, np.ndarray]:
    """``(vals, times)`` for :func:`receive`."""
    return np.zeros((ROWS, 14)), np.zeros(ROWS, np.int64)


def load_answers() -> tuple[np.ndarray, np.ndarray]:
    """Load :func:`answers` now (compile it, on a first run); its ``(vals, times)``."""
    vals, times = np.zeros((ROWS, 8)), np.zeros(ROWS, np.int64)
    answers(b"\xfd", 1, np.zeros((3, 1), np.int64), np.zeros((ROWS, 6), np.int64),
            np.zeros(9, np.int64), (1.0, 1.0, 1.0), vals, times)
    return vals, times


def load() -> None:
    """Load :func:`receive` now (compile it, on a first run)."""
    vals, times = receive_arrays()
    receive(b"\xfd", 1, np.zeros((3, 1), np.int64), np.zeros((ROWS, 6), np.int64),
            np.zeros(9, np.int64), (0.0, 1.0, 0.0, 0.0), vals, times)


def _f3(v) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def encode_hil_state_si(t_s: float, p_ned, v_ned, q_wxyz, omega_frd, accel_frd, home,
                        seq: int = 0, sysid: int = 1, compid: int = 1) -> bytes:
    """``hil_fast.encode_hil_state_si`` compiled (the same bytes and, through it, errors)."""
    out = np.zeros(MAX_FRAME, np.uint8)
    h = (float(home[0]), float(home[1]), float(home[2]))
    q = (float(q_wxyz[0]), float(q_wxyz[1]), float(q_wxyz[2]), float(q_wxyz[3]))
    n = _one_state(out, float(t_s), _f3(p_ned), _f3(v_ned), q, _f3(omega_frd), _f3(accel_frd),
                   h, math.sin(h[0]), math.cos(h[0]), seq, sysid, compid)
    if n < 0 or not (0 <= sysid <= 255 and 0 <= compid <= 255):
        return hil_fast.encode_hil_state_si(t_s, p_ned, v_ned, q_wxyz, omega_frd, accel_frd,
                                            home, seq, sysid, compid)
    return out[:n].tobytes()


def encode_hil_sensor_si(t_s: float, accel_frd_m_s2, gyro_frd_rad_s, mag_frd_gauss,
                         abs_pressure_hPa: float, diff_pressure_hPa: float, pressure_alt_m: float,
                         temperature_degC: float, fields_updated: int, seq: int = 0,
                         sysid: int = 1, compid: int = 1) -> bytes:
    """``hil_fast.encode_hil_sensor_si`` compiled (the same bytes and, through it, errors)."""
    out = np.zeros(MAX_FRAME, np.uint8)
    n = _one_sensor(out, float(t_s), _f3(accel_frd_m_s2), _f3(gyro_frd_rad_s), _f3(mag_frd_gauss),
                    float(abs_pressure_hPa), float(diff_pressure_hPa), float(pressure_alt_m),
                    float(temperature_degC), int(fields_updated), seq, sysid, compid)
    if n < 0 or not (0 <= fields_updated < 2**32 and 0 <= sysid <= 255 and 0 <= compid <= 255):
        return hil_fast.encode_hil_sensor_si(t_s, accel_frd_m_s2, gyro_frd_rad_s, mag_frd_gauss,
                                             abs_pressure_hPa, diff_pressure_hPa, pressure_alt_m,
                                             temperature_degC, fields_updated, seq, sysid, compid)
    return out[:n].tobytes()
