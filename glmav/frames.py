"""The project's one frames module.

Conventions, everywhere: inertial frame NED (z down), body frame FRD, Euler angles ZYX
(eta = [phi, theta, psi]: roll, pitch, yaw), quaternions scalar-first [w, x, y, z] rotating body
vectors into the inertial frame (v_ned = R(q) v_frd), SI units and radians. MAVLink's scaled
integers (degE7, mm, cm/s, ...) are converted in glmav.mav only.
"""

from __future__ import annotations

import math

import numpy as np

EARTH_RADIUS_M = 6371000.0  # mean radius, as PX4's map projection uses (CONSTANTS_RADIUS_OF_EARTH)


def skew(v) -> np.ndarray:
    """Skew-symmetric matrix with skew(a) @ b == a x b (paper Eq. 19, and Eq. 21 for e3)."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rotation_rows(phi: float, theta: float, psi: float) -> tuple[float, ...]:
    """R_eta, body FRD -> inertial NED, Euler ZYX (paper Eq. 2), as a row-major 9-tuple of
    plain floats (hot paths); :func:`rotation_matrix` is the same as a numpy array."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return (ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp,
            ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp,
            -st, sf * ct, cf * ct)


def rotation_matrix(eta) -> np.ndarray:
    """R_eta, body FRD -> inertial NED, Euler ZYX (paper Eq. 2; see :func:`rotation_rows`)."""
    return np.array(rotation_rows(eta[0], eta[1], eta[2])).reshape(3, 3)


def euler_rate_matrix(eta) -> np.ndarray:
    """Q_eta with eta_dot = Q_eta omega, omega in FRD (paper Eq. 3-4). Singular at cos(theta)=0."""
    ph, th = eta[0], eta[1]
    cf, sf = math.cos(ph), math.sin(ph)
    ct, tt = math.cos(th), math.tan(th)
    return np.array(
        [[1.0, sf * tt, cf * tt], [0.0, cf, -sf], [0.0, sf / ct, cf / ct]]
    )


def euler_rate_matrix_dot(eta, eta_dot) -> np.ndarray:
    """d/dt Q_eta along eta_dot (used by Eq. 26, 34 and 46; ERRATA item 5 gives its last row)."""
    ph, th = eta[0], eta[1]
    dph, dth = eta_dot[0], eta_dot[1]
    cf, sf = math.cos(ph), math.sin(ph)
    ct, st = math.cos(th), math.sin(th)
    tt = st / ct
    sec2 = 1.0 / (ct * ct)
    return np.array(
        [
            [0.0, cf * dph * tt + sf * sec2 * dth, -sf * dph * tt + cf * sec2 * dth],
            [0.0, -sf * dph, -cf * dph],
            [
                0.0,
                (cf * dph * ct + sf * st * dth) * sec2,
                (-sf * dph * ct + cf * st * dth) * sec2,
            ],
        ]
    )


def wrap_pi(angle: float) -> float:
    """Wrap an angle to (-pi, pi] (ERRATA item 8, Eq. 22)."""
    a = math.fmod(angle + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


def quat_from_euler(eta) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) of Euler ZYX angles (same rotation as Eq. 2); plain floats."""
    e0, e1, e2 = eta
    ph, th, ps = 0.5 * e0, 0.5 * e1, 0.5 * e2
    cf, sf = math.cos(ph), math.sin(ph)
    ct, st = math.cos(th), math.sin(th)
    cp, sp = math.cos(ps), math.sin(ps)
    return (
        cf * ct * cp + sf * st * sp,
        sf * ct * cp - cf * st * sp,
        cf * st * cp + sf * ct * sp,
        cf * ct * sp - sf * st * cp,
    )


class DegenerateQuaternion(ValueError):
    """A quaternion of zero norm has no attitude (a simulation whose attitude diverged: body
    rates overflowing the integrator drive q to 0)."""


def euler_from_quat(q) -> tuple[float, float, float]:
    """Euler ZYX angles (phi, theta, psi) of quaternion [w, x, y, z]; psi in (-pi, pi].
    Raises :class:`DegenerateQuaternion` for a zero quaternion."""
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if n == 0.0:
        raise DegenerateQuaternion("attitude quaternion of zero norm (the attitude diverged)")
    w, x, y, z = w / n, x / n, y / n, z / n
    sth = 2.0 * (w * y - z * x)
    sth = 1.0 if sth > 1.0 else (-1.0 if sth < -1.0 else sth)
    return (
        math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)),
        math.asin(sth),
        math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)),
    )


def quat_rotation_rows(w: float, x: float, y: float, z: float) -> tuple[float, ...]:
    """Row-major rotation body -> inertial of a (not necessarily unit) quaternion, as plain
    floats (hot paths); :func:`quat_to_rotmat` is the same as a numpy array."""
    s = 2.0 / (w * w + x * x + y * y + z * z)
    xx, yy, zz = s * x * x, s * y * y, s * z * z
    xy, xz, yz = s * x * y, s * x * z, s * y * z
    wx, wy, wz = s * w * x, s * w * y, s * w * z
    return (1.0 - yy - zz, xy - wz, xz + wy,
            xy + wz, 1.0 - xx - zz, yz - wx,
            xz - wy, yz + wx, 1.0 - xx - yy)


def quat_to_rotmat(q) -> np.ndarray:
    """Rotation matrix body -> inertial of a (not necessarily unit) quaternion [w, x, y, z]."""
    return np.array(quat_rotation_rows(q[0], q[1], q[2], q[3])).reshape(3, 3)


def quat_multiply(a, b) -> np.ndarray:
    """Hamilton product a * b of quaternions [w, x, y, z]."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


# --- geodetic <-> local NED (PX4's azimuthal-equidistant map projection around home) ----------


def geodetic_to_ned(lat_rad: float, lon_rad: float, alt_m: float, home) -> np.ndarray:
    """Local NED position (m) of a geodetic point relative to ``home = (lat, lon, alt)``."""
    return np.array(geodetic_to_ned_xyz(lat_rad, lon_rad, alt_m, home))


def geodetic_to_ned_xyz(lat_rad: float, lon_rad: float, alt_m: float,
                        home) -> tuple[float, float, float]:
    """:func:`geodetic_to_ned` as a tuple of plain floats (hot paths)."""
    lat0, lon0, alt0 = home
    sl, cl = math.sin(lat_rad), math.cos(lat_rad)
    sl0, cl0 = math.sin(lat0), math.cos(lat0)
    cdl = math.cos(lon_rad - lon0)
    arg = max(-1.0, min(1.0, sl0 * sl + cl0 * cl * cdl))
    c = math.acos(arg)
    k = c / math.sin(c) if c > 1e-12 else 1.0
    n = k * (cl0 * sl - sl0 * cl * cdl) * EARTH_RADIUS_M
    e = k * cl * math.sin(lon_rad - lon0) * EARTH_RADIUS_M
    return n, e, float(alt0 - alt_m)


def ned_to_geodetic(ned, home) -> tuple[float, float, float]:
    """Geodetic (lat rad, lon rad, alt m AMSL) of a local NED point relative to ``home``."""
    lat0, lon0, alt0 = home
    xr, yr = ned[0] / EARTH_RADIUS_M, ned[1] / EARTH_RADIUS_M
    c = math.hypot(xr, yr)
    sl0, cl0 = math.sin(lat0), math.cos(lat0)
    if c > 1e-12:
        sc, cc = math.sin(c), math.cos(c)
        lat = math.asin(cc * sl0 + xr * sc * cl0 / c)
        lon = lon0 + math.atan2(yr * sc, c * cl0 * cc - xr * sl0 * sc)
    else:
        lat, lon = lat0, lon0
    return lat, lon, alt0 - ned[2]
