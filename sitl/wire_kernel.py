"""The simulator's per-step sensor frames in one compiled call, bit for bit the Python route.

The reference is ``SimWire.sensor_frames(SimCore.sensors())`` (``sitl.runtime``,
``sitl.sensors``, ``sitl.wire``, ``glmav.mav.hil_fast``): the measured state (truth ->
``glmav.frames.euler_from_quat`` -> ``MeasurementNoise.corrupt``), the accelerometer's specific
force (``sitl.model_kernel._specific_force``), IMU, magnetometer and barometer
(``SensorSuite.sample``: ``isa_atmosphere``, ``isa_pressure_altitude``), then the
HIL_STATE_QUATERNION (the measured attitude through ``quat_from_euler``) and HIL_SENSOR frames
(``glmav.mav.hil_kernel``'s writers). :func:`step_frames` is all of it, the same expressions in
the same order (numba without fastmath; the libm functions are CPython's), writing both frames
into a preallocated ``uint8`` array. The standard normals are drawn in Python, as before, from
the core's two ``NormalStream``s (their blocks handed over as arrays: ``NormalStream.window``),
so the random streams are unchanged.

It covers the steps without a GPS fix (the 10 Hz HIL_GPS step, a launch world and a home that is
not plain floats take the Python route, ``SimWire.step_frames`` decides); a state the reference
raises on (a zero quaternion, a value out of its wire range) returns -1 and takes the Python
route, which raises. tests/twins/test_sim_wire_kernel.py holds the bytes and the draws equal.
"""

from __future__ import annotations

import math

import numpy as np

from glmav import angle_kernel, jit
from glmav.mav import hil_kernel
from sitl import model_kernel
from sitl.sensors import (
    _ISA_EXP,
    _P11,
    _T11,
    ISA_EARTH_RADIUS_M,
    ISA_G0_M_S2,
    ISA_LAPSE_K_PER_M,
    ISA_P0_PA,
    ISA_R_J_KG_K,
    ISA_T0_K,
    ISA_TROPOPAUSE_M,
)

_PI = math.pi
_TWO_PI = 2.0 * math.pi

#: the layout of the parameter array ``P`` of :func:`step_frames` (``params`` builds it)
P_FIELDS = ("level", "ref0", "ref1", "ref2", "floor_p", "floor_v", "floor_e", "floor_w",
            "accel_std", "gyro_std", "ba0", "ba1", "ba2", "bg0", "bg1", "bg2", "mag_std",
            "mag_n", "mag_e", "mag_d", "baro_std", "home_alt", "lat0", "lon0", "alt0", "sin_lat0",
            "cos_lat0", "fields")
K0 = len(P_FIELDS)  # P[K0:]: the model's constants (sitl.model_kernel.constants)


def params(noise, suite, home, fields: int, k: tuple) -> np.ndarray:
    """``P`` of a MeasurementNoise, a SensorSuite, the wire's home, HIL_SENSOR's
    fields_updated (the layout :data:`P_FIELDS`) and the model's constants ``k`` (one array:
    a tuple argument costs numba's dispatch about 1 us)."""
    sa, sg, ba0, ba1, ba2, bg0, bg1, bg2 = suite._imu
    lat0, lon0, alt0 = home
    vals = (noise.relative_level, *noise.position_ref_ned_m, noise.position_floor_m,
            noise.velocity_floor_m_s, noise.euler_floor_rad, noise.omega_floor_rad_s,
            sa, sg, ba0, ba1, ba2, bg0, bg1, bg2, *suite._mag, suite._baro_std, suite._home_alt,
            lat0, lon0, alt0, math.sin(lat0), math.cos(lat0), float(fields))
    assert len(vals) == K0
    return np.array(vals + tuple(k), dtype=np.float64)


def _wrap_pi(angle):
    """``glmav.frames.wrap_pi`` (C fmod: exact, so any correct one)."""
    a = angle_kernel.fmod_two_pi(angle + _PI)
    if a <= 0.0:
        a += _TWO_PI
    return a - _PI


def _isa_atmosphere(altitude_m):
    """``sitl.sensors.isa_atmosphere``."""
    h = ISA_EARTH_RADIUS_M * altitude_m / (ISA_EARTH_RADIUS_M + altitude_m)
    if h <= ISA_TROPOPAUSE_M:
        t = ISA_T0_K - ISA_LAPSE_K_PER_M * h
        return ISA_P0_PA * (t / ISA_T0_K) ** _ISA_EXP, t
    return _P11 * math.exp(-ISA_G0_M_S2 * (h - ISA_TROPOPAUSE_M) / (ISA_R_J_KG_K * _T11)), _T11


def _isa_pressure_altitude(pressure_pa):
    """``sitl.sensors.isa_pressure_altitude``."""
    if pressure_pa >= _P11:
        ratio = (pressure_pa / ISA_P0_PA) ** (1.0 / _ISA_EXP)
        h = (ISA_T0_K / ISA_LAPSE_K_PER_M) * (1.0 - ratio)
    else:
        h = ISA_TROPOPAUSE_M - ISA_R_J_KG_K * _T11 / ISA_G0_M_S2 * math.log(pressure_pa / _P11)
    return ISA_EARTH_RADIUS_M * h / (ISA_EARTH_RADIUS_M - h)


def quat_norm(w, qx, qy, qz):
    """The norm ``glmav.frames.euler_from_quat`` divides by."""
    return math.sqrt(w * w + qx * qx + qy * qy + qz * qz)


def euler_from_quat(w, qx, qy, qz, n):
    """``glmav.frames.euler_from_quat`` of a quaternion of norm ``n`` > 0 (the caller tests
    it: the reference raises at 0)."""
    w, qx, qy, qz = w / n, qx / n, qy / n, qz / n
    sth = 2.0 * (w * qy - qz * qx)
    sth = 1.0 if sth > 1.0 else (-1.0 if sth < -1.0 else sth)
    return (math.atan2(2.0 * (w * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy)),
            math.asin(sth),
            math.atan2(2.0 * (w * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz)))


def _noisy(v, ref, floor, k, z):
    """One component of ``MeasurementNoise.corrupt``: v + k max(|v - ref|, floor) z."""
    a = abs(v - ref)
    return v + k * (floor if floor > a else a) * z


def _step_frames(x, o1, o2, dx, dy, m_ext, f_ext, has_f, wind, has_w, on_ground, t, zm,
                 im, zs, iz, P, seq, sysid, out):
    """The HIL_STATE_QUATERNION and HIL_SENSOR frames of a step (module doc) at ``out[0]``,
    sequence numbers ``seq`` and ``seq + 1``; the end position, or -1 (the Python route).
    ``zm[im:im + 12]``: the measurement's normals (unused when ``P[0]``, the level, is 0);
    ``zs[iz:iz + 10]``: the sensors'; ``P``: :func:`params`."""
    # glmav.frames.euler_from_quat of the truth
    n = quat_norm(x[6], x[7], x[8], x[9])
    if n == 0.0:
        return -1
    e0, e1, e2 = euler_from_quat(x[6], x[7], x[8], x[9], n)
    p0, p1, p2, v0, v1, v2 = x[0], x[1], x[2], x[3], x[4], x[5]
    w0, w1, w2 = x[10], x[11], x[12]
    # MeasurementNoise.corrupt
    lvl = P[0]
    if lvl != 0.0:
        r0, r1, r2, fp, fv, fe, fw = P[1], P[2], P[3], P[4], P[5], P[6], P[7]
        p0 = _noisy(p0, r0, fp, lvl, zm[im])
        p1 = _noisy(p1, r1, fp, lvl, zm[im + 1])
        p2 = _noisy(p2, r2, fp, lvl, zm[im + 2])
        v0 = _noisy(v0, 0.0, fv, lvl, zm[im + 3])
        v1 = _noisy(v1, 0.0, fv, lvl, zm[im + 4])
        v2 = _noisy(v2, 0.0, fv, lvl, zm[im + 5])
        e0 = _noisy(e0, 0.0, fe, lvl, zm[im + 6])
        e1 = _noisy(e1, 0.0, fe, lvl, zm[im + 7])
        e2 = _wrap_pi(_noisy(e2, 0.0, fe, lvl, zm[im + 8]))
        w0 = _noisy(w0, 0.0, fw, lvl, zm[im + 9])
        w1 = _noisy(w1, 0.0, fw, lvl, zm[im + 10])
        w2 = _noisy(w2, 0.0, fw, lvl, zm[im + 11])
    f0, f1, f2 = model_kernel._specific_force(x, P[K0:], o1, o2, dx, dy, m_ext, f_ext, has_f, wind,
                                              has_w, on_ground)
    # SensorSuite.sample without the fix
    sa, sg, ba0, ba1, ba2, bg0, bg1, bg2 = P[8], P[9], P[10], P[11], P[12], P[13], P[14], P[15]
    ac0 = f0 + ba0 + sa * zs[iz]
    ac1 = f1 + ba1 + sa * zs[iz + 1]
    ac2 = f2 + ba2 + sa * zs[iz + 2]
    gy0 = x[10] + bg0 + sg * zs[iz + 3]
    gy1 = x[11] + bg1 + sg * zs[iz + 4]
    gy2 = x[12] + bg2 + sg * zs[iz + 5]
    sm, mn, me, md = P[16], P[17], P[18], P[19]
    w, qx, qy, qz = x[6], x[7], x[8], x[9]
    xx, yy, zz, xy, xz, yz = qx * qx, qy * qy, qz * qz, qx * qy, qx * qz, qy * qz
    wx, wy, wz = w * qx, w * qy, w * qz
    s = 2.0 / (w * w + xx + yy + zz)
    m0 = (1.0 - s * (yy + zz)) * mn + s * (xy + wz) * me + s * (xz - wy) * md + sm * zs[iz + 6]
    m1 = s * (xy - wz) * mn + (1.0 - s * (xx + zz)) * me + s * (yz + wx) * md + sm * zs[iz + 7]
    m2 = s * (xz + wy) * mn + s * (yz - wx) * me + (1.0 - s * (xx + yy)) * md + sm * zs[iz + 8]
    pa, tk = _isa_atmosphere(P[21] - x[2])
    pa += P[20] * zs[iz + 9]
    # glmav.frames.quat_from_euler of the measured attitude
    ph, th, ps = 0.5 * e0, 0.5 * e1, 0.5 * e2
    cf, sf = math.cos(ph), math.sin(ph)
    ct, st = math.cos(th), math.sin(th)
    cp, sp = math.cos(ps), math.sin(ps)
    s32 = np.empty(1, np.float32)
    u32 = s32.view(np.uint32)
    end = hil_kernel._state_frame(
        out, 0, t, p0, p1, p2, v0, v1, v2,
        cf * ct * cp + sf * st * sp, sf * ct * cp - cf * st * sp,
        cf * st * cp + sf * ct * sp, cf * ct * sp - sf * st * cp,
        w0, w1, w2, f0, f1, f2, P[22], P[23], P[24], P[25], P[26], seq, sysid, 1, s32, u32)
    if end < 0:
        return -1
    return hil_kernel._sensor_frame(
        out, end, t, ac0, ac1, ac2, gy0, gy1, gy2, m0, m1, m2, pa / 100.0, 0.0,
        _isa_pressure_altitude(pa), tk - 273.15, np.int64(P[27]), seq + 1, sysid, 1, s32, u32)


_wrap_pi = jit.njit(_wrap_pi)
_isa_atmosphere = jit.njit(_isa_atmosphere)
_isa_pressure_altitude = jit.njit(_isa_pressure_altitude)
_noisy = jit.njit(_noisy)
quat_norm = jit.njit(quat_norm, inline="always")
euler_from_quat = jit.njit(euler_from_quat, inline="always")
step_frames = jit.njit(_step_frames)


def load(k: tuple) -> None:
    """Load :func:`step_frames` now (compile it, on a first run), with a vehicle's model
    constants ``k``: a lockstep simulator does this before it serves, so that no step waits
    for numba."""
    x = (0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    z3 = (0.0, 0.0, 0.0)
    p = np.zeros(K0 + len(k))
    p[K0:] = k
    step_frames(x, 0.0, 0.0, 0.0, 0.0, z3, z3, False, z3, False, False, 0.0, np.zeros(12), 0,
                np.zeros(10), 0, p, 0, 1, np.zeros(2 * hil_kernel.MAX_FRAME, np.uint8))
