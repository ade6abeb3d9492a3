"""Sensor models: the paper's measurement noise (§4.3) and IMU / mag / baro / GPS synthesis.

All functions are pure: they take the truth, a configuration and a ``numpy.random.Generator``
and return plain NamedTuples of floats in SI units (radians, m, m/s, m/s^2, rad/s) except where a
field name says otherwise (``_hPa``, ``_degC``, ``_gauss``: the sensor's native units, still no
MAVLink scaling, which is ``glmav.mav``'s job).

(a) :class:`MeasurementNoise` — the paper's "3 % white noise" on p, v, eta, omega, defined as

    std_k = relative_level * max(|x_k - x_ref_k|, floor_k)

per component, with x_ref the scenario's reference origin for the position (so 3 % of a 100 m
altitude is not 3 m of noise: it is 3 % of the distance from where the reference trajectory is
anchored) and x_ref = 0 for v, eta and omega. The floors (one per quantity, from the scenario
file) keep the noise from vanishing near x_ref. The noise is Gaussian, zero mean, independent
per component and per call; the noisy yaw is wrapped to (-pi, pi].

(b) :func:`imu_sample`, :func:`magnetometer_sample`, :func:`barometer_sample` (ISA standard
atmosphere), :func:`gps_fix` (azimuthal-equidistant projection of ``glmav.frames``) build the
HIL_SENSOR / HIL_GPS contents from the model's truth. Noise levels are :class:`SensorNoise`
(the scenario's optional ``[sensors]`` table; documented defaults).

(c) :class:`SensorSuite` binds the four sensors of (b) to one vehicle's noise levels, home and
Earth field and reads them all from one state in one call (the simulator's hot path): the same
numbers as the four functions called in the order GPS, IMU, magnetometer, barometer on the same
generator, with their formulas written out (checked float for float by the tests).

(d) :class:`NormalStream` hands a generator's standard normals out in order from blocks drawn
ahead, the same numbers as one ``standard_normal(k)`` call per draw (numpy's Generator fills an
array element by element from its bit generator, so consecutive draws concatenate; checked by
the tests). Every function here takes either a Generator or a NormalStream as ``rng``. Its
:meth:`NormalStream.window` hands the next numbers to compiled code as an array (the same
numbers, then :meth:`NormalStream.skip`): the simulator's compiled step frames
(``sitl.wire_kernel``) read them so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from glmav.config import require_nonnegative
from glmav.frames import ned_to_geodetic, wrap_pi
from glmav.signals import Measurement

Vec3 = tuple[float, float, float]
# NamedTuple from the tuple of its fields, without a call of the generated __new__ (hot paths)
_new = tuple.__new__


class NormalStream:
    """Standard normal draws of ``rng`` in order, drawn ``block`` at a time (module doc (d)).

    The stream owns the generator from then on: it has drawn up to a block ahead, so anything
    else drawing from ``rng`` would see numbers out of order."""

    __slots__ = ("rng", "block", "_buf", "_arr", "_i")

    def __init__(self, rng: np.random.Generator, block: int = 4096):
        if block < 1:
            raise ValueError("block must be >= 1")
        self.rng, self.block = rng, block
        self._buf: list[float] = []
        self._arr = np.zeros(0)  # the same numbers as an array, for compiled readers (window)
        self._i = 0

    def _refill(self, k: int) -> None:
        """Draw the next block behind the numbers not yet handed out."""
        i, n = self._i, max(self.block, k)
        new = self.rng.standard_normal(n)
        self._buf = self._buf[i:] + new.tolist()
        self._arr = np.concatenate((self._arr[i:], new))
        self._i = 0

    def take(self, k: int) -> list[float]:
        """The next ``k`` standard normals (those of ``rng.standard_normal(k).tolist()``)."""
        i = self._i
        j = i + k
        if j > len(self._buf):
            self._refill(k)
            i, j = 0, k
        self._i = j
        return self._buf[i:j]

    def window(self, k: int) -> tuple[np.ndarray, int]:
        """``(a, i)``: the next ``k`` normals are ``a[i:i + k]`` (what :meth:`take` would hand
        out), not yet taken: :meth:`skip` takes them."""
        if self._i + k > len(self._buf):
            self._refill(k)
        return self._arr, self._i

    def skip(self, k: int) -> None:
        """Take the ``k`` normals of the last :meth:`window` (``k`` at most its size)."""
        self._i += k


def _normals(rng, k: int) -> list[float]:
    """``k`` standard normals from a NormalStream or a Generator."""
    if rng.__class__ is NormalStream:
        return rng.take(k)
    return rng.standard_normal(k).tolist()

# --- (a) the paper's relative measurement noise ----------------------------------------------


@dataclass(frozen=True)
class MeasurementNoise:
    """Relative white noise on the measured p, v, eta, omega (module doc gives the definition)."""

    relative_level: float  # 0.03 = the paper's 3 %
    position_floor_m: float
    velocity_floor_m_s: float
    euler_floor_rad: float
    omega_floor_rad_s: float
    position_ref_ned_m: Vec3 = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("relative_level", "position_floor_m", "velocity_floor_m_s",
                     "euler_floor_rad", "omega_floor_rad_s"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name}: must be finite and >= 0, got {v!r}")
        ref = tuple(float(c) for c in self.position_ref_ned_m)
        if len(ref) != 3:
            raise ValueError("position_ref_ned_m: expected 3 components")
        object.__setattr__(self, "position_ref_ned_m", ref)

    def std(self, m: Measurement) -> tuple[Vec3, Vec3, Vec3, Vec3]:
        """Per-component noise standard deviations (p, v, eta, omega) for measurement ``m``."""
        k = self.relative_level
        ref = self.position_ref_ned_m
        fp, fv = self.position_floor_m, self.velocity_floor_m_s
        fe, fw = self.euler_floor_rad, self.omega_floor_rad_s
        p, v, e, w = m.p_ned_m, m.v_ned_m_s, m.eta_rad, m.omega_frd_rad_s
        return (
            tuple(k * max(abs(p[i] - ref[i]), fp) for i in range(3)),
            tuple(k * max(abs(v[i]), fv) for i in range(3)),
            tuple(k * max(abs(e[i]), fe) for i in range(3)),
            tuple(k * max(abs(w[i]), fw) for i in range(3)),
        )

    def corrupt(self, measurement: Measurement, rng: np.random.Generator) -> Measurement:
        """``measurement`` plus one draw of the noise (12 standard normals from ``rng``).

        With ``relative_level == 0`` the measurement is returned unchanged and ``rng`` is not used.
        """
        if self.relative_level == 0.0:
            return measurement
        z0, z1, z2, z3, z4, z5, z6, z7, z8, z9, z10, z11 = _normals(rng, 12)
        k = self.relative_level
        r0, r1, r2 = self.position_ref_ned_m
        fp, fv = self.position_floor_m, self.velocity_floor_m_s
        fe, fw = self.euler_floor_rad, self.omega_floor_rad_s
        t, (p0, p1, p2), (v0, v1, v2), (e0, e1, e2), (w0, w1, w2) = measurement
        # the std() formula, unrolled: this runs at the controller rate (1 kHz). std()'s
        # max(a, floor) is written ``floor if floor > a else a``, which is what max returns.
        a0, a1, a2 = abs(p0 - r0), abs(p1 - r1), abs(p2 - r2)
        b0, b1, b2 = abs(v0), abs(v1), abs(v2)
        c0, c1, c2 = abs(e0), abs(e1), abs(e2)
        d0, d1, d2 = abs(w0), abs(w1), abs(w2)
        return _new(Measurement, (
            t,
            (p0 + k * (fp if fp > a0 else a0) * z0,
             p1 + k * (fp if fp > a1 else a1) * z1,
             p2 + k * (fp if fp > a2 else a2) * z2),
            (v0 + k * (fv if fv > b0 else b0) * z3,
             v1 + k * (fv if fv > b1 else b1) * z4,
             v2 + k * (fv if fv > b2 else b2) * z5),
            (e0 + k * (fe if fe > c0 else c0) * z6,
             e1 + k * (fe if fe > c1 else c1) * z7,
             wrap_pi(e2 + k * (fe if fe > c2 else c2) * z8)),
            (w0 + k * (fw if fw > d0 else d0) * z9,
             w1 + k * (fw if fw > d1 else d1) * z10,
             w2 + k * (fw if fw > d2 else d2) * z11),
        ))


# --- (b) sensor synthesis for HIL messages ----------------------------------------------------


@dataclass(frozen=True)
class SensorNoise:
    """White-noise levels and biases of the synthetic sensors (scenario ``[sensors]`` table).

    Defaults are typical of a small-drone MEMS IMU sampled at 250 Hz to 1 kHz, a MEMS barometer
    (1.2 Pa is about 0.1 m) and a consumer GNSS receiver; GPS noise is white (no random walk).
    """

    accel_noise_std_m_s2: float = 0.03
    gyro_noise_std_rad_s: float = 0.003
    accel_bias_m_s2: Vec3 = (0.0, 0.0, 0.0)
    gyro_bias_rad_s: Vec3 = (0.0, 0.0, 0.0)
    mag_noise_std_gauss: float = 0.005
    baro_noise_std_Pa: float = 1.2
    gps_horizontal_std_m: float = 0.5
    gps_vertical_std_m: float = 1.0
    gps_velocity_std_m_s: float = 0.05
    gps_satellites: int = 10

    def validate(self) -> None:
        """Standard deviations must be >= 0 (the config loader adds the file name)."""
        require_nonnegative(self, "accel_noise_std_m_s2", "gyro_noise_std_rad_s",
                            "mag_noise_std_gauss", "baro_noise_std_Pa", "gps_horizontal_std_m",
                            "gps_vertical_std_m", "gps_velocity_std_m_s", "gps_satellites")


class ImuSample(NamedTuple):
    accel_frd_m_s2: Vec3  # specific force (a - g) in FRD: about (0, 0, -g) at rest, level
    gyro_frd_rad_s: Vec3


class MagSample(NamedTuple):
    field_frd_gauss: Vec3


class BaroSample(NamedTuple):
    pressure_hPa: float
    pressure_altitude_m: float  # ISA altitude of the measured pressure
    temperature_degC: float


class GpsFix(NamedTuple):
    lat_rad: float
    lon_rad: float
    alt_m: float  # AMSL
    vel_ned_m_s: Vec3
    eph_m: float  # horizontal position standard deviation
    epv_m: float  # vertical position standard deviation
    fix_type: int  # 3 = 3D fix
    satellites_visible: int


def imu_sample(specific_force_frd, omega_frd, rng: np.random.Generator,
               noise: SensorNoise) -> ImuSample:
    """Accelerometer = specific force (FRD, computed by the model) + bias + white noise;
    gyro = omega (FRD) + bias + white noise. Draws 6 standard normals."""
    z = _normals(rng, 6)
    sa, sg = noise.accel_noise_std_m_s2, noise.gyro_noise_std_rad_s
    ba, bg = noise.accel_bias_m_s2, noise.gyro_bias_rad_s
    f, w = specific_force_frd, omega_frd
    return ImuSample(
        (float(f[0]) + ba[0] + sa * z[0], float(f[1]) + ba[1] + sa * z[1],
         float(f[2]) + ba[2] + sa * z[2]),
        (float(w[0]) + bg[0] + sg * z[3], float(w[1]) + bg[1] + sg * z[4],
         float(w[2]) + bg[2] + sg * z[5]),
    )


def mag_field_frd(q_wxyz, field_ned_gauss) -> Vec3:
    """The Earth field seen in the body frame: R(q)^T m_ned (q rotates FRD into NED).

    R(q) is ``glmav.frames.quat_to_rotmat`` (q need not be unit); its transpose is applied
    element by element here to avoid numpy allocations at the sensor rate.
    """
    w, x, y, z = map(float, q_wxyz)
    mn, me, md = map(float, field_ned_gauss)
    s = 2.0 / (w * w + x * x + y * y + z * z)
    return (
        (1.0 - s * (y * y + z * z)) * mn + s * (x * y + w * z) * me + s * (x * z - w * y) * md,
        s * (x * y - w * z) * mn + (1.0 - s * (x * x + z * z)) * me + s * (y * z + w * x) * md,
        s * (x * z + w * y) * mn + s * (y * z - w * x) * me + (1.0 - s * (x * x + y * y)) * md,
    )


def magnetometer_sample(q_wxyz, field_ned_gauss, rng: np.random.Generator,
                        noise: SensorNoise) -> MagSample:
    """Magnetometer = R^T m_ned + white noise (gauss). Draws 3 standard normals."""
    b = mag_field_frd(q_wxyz, field_ned_gauss)
    z = _normals(rng, 3)
    s = noise.mag_noise_std_gauss
    return MagSample((b[0] + s * z[0], b[1] + s * z[1], b[2] + s * z[2]))


# ISA (ICAO Doc 7488 / ISO 2533) constants: physical constants, not tunable parameters.
ISA_P0_PA = 101325.0
ISA_T0_K = 288.15
ISA_LAPSE_K_PER_M = 0.0065
ISA_TROPOPAUSE_M = 11000.0
ISA_G0_M_S2 = 9.80665
ISA_R_J_KG_K = 287.05287
ISA_EARTH_RADIUS_M = 6356766.0  # r0 of the geopotential altitude (US Standard Atmosphere 1976)
_ISA_EXP = ISA_G0_M_S2 / (ISA_R_J_KG_K * ISA_LAPSE_K_PER_M)  # 5.25588
_T11 = ISA_T0_K - ISA_LAPSE_K_PER_M * ISA_TROPOPAUSE_M
_P11 = ISA_P0_PA * (_T11 / ISA_T0_K) ** _ISA_EXP


def isa_atmosphere(altitude_m: float) -> tuple[float, float]:
    """ISA static pressure (Pa) and temperature (K) at geometric altitude ``altitude_m`` (AMSL).

    The geometric altitude z is converted to geopotential H = r0 z / (r0 + z); troposphere
    (H <= 11 km): T = T0 - L H, p = p0 (T / T0)^(g0 / (R L)); isothermal above (valid to 20 km).
    1013.25 hPa at 0 m, 898.76 hPa at 1000 m.
    """
    h = ISA_EARTH_RADIUS_M * altitude_m / (ISA_EARTH_RADIUS_M + altitude_m)
    if h <= ISA_TROPOPAUSE_M:
        t = ISA_T0_K - ISA_LAPSE_K_PER_M * h
        return ISA_P0_PA * (t / ISA_T0_K) ** _ISA_EXP, t
    return _P11 * math.exp(-ISA_G0_M_S2 * (h - ISA_TROPOPAUSE_M) / (ISA_R_J_KG_K * _T11)), _T11


def isa_pressure_altitude(pressure_Pa: float) -> float:
    """Inverse of :func:`isa_atmosphere`'s pressure: the geometric ISA altitude (m) of a static
    pressure."""
    if pressure_Pa >= _P11:
        ratio = (pressure_Pa / ISA_P0_PA) ** (1.0 / _ISA_EXP)
        h = (ISA_T0_K / ISA_LAPSE_K_PER_M) * (1.0 - ratio)
    else:
        h = ISA_TROPOPAUSE_M - ISA_R_J_KG_K * _T11 / ISA_G0_M_S2 * math.log(pressure_Pa / _P11)
    return ISA_EARTH_RADIUS_M * h / (ISA_EARTH_RADIUS_M - h)


def barometer_sample(z_ned_m: float, home_alt_m: float, rng: np.random.Generator,
                     noise: SensorNoise) -> BaroSample:
    """Barometer at altitude home_alt - z (AMSL): ISA pressure + white noise, the pressure
    altitude of the noisy pressure, and the ISA temperature. Draws 1 standard normal."""
    p, t = isa_atmosphere(home_alt_m - z_ned_m)
    p += noise.baro_noise_std_Pa * _normals(rng, 1)[0]
    return BaroSample(p / 100.0, isa_pressure_altitude(p), t - 273.15)


def gps_fix(p_ned, v_ned, home_geodetic, rng: np.random.Generator, noise: SensorNoise) -> GpsFix:
    """A 3D GPS fix of the true NED position and velocity, ``home_geodetic = (lat rad, lon rad,
    alt m AMSL)``: white noise is added in NED (horizontal, vertical, velocity stds) and the
    position projected with ``glmav.frames.ned_to_geodetic``. eph / epv report the configured
    standard deviations. Draws 6 standard normals."""
    z = _normals(rng, 6)
    sh, sv, sw = noise.gps_horizontal_std_m, noise.gps_vertical_std_m, noise.gps_velocity_std_m_s
    noisy = (float(p_ned[0]) + sh * z[0], float(p_ned[1]) + sh * z[1], float(p_ned[2]) + sv * z[2])
    lat, lon, alt = ned_to_geodetic(noisy, home_geodetic)
    vel = (float(v_ned[0]) + sw * z[3], float(v_ned[1]) + sw * z[4], float(v_ned[2]) + sw * z[5])
    return GpsFix(lat, lon, alt, vel, sh, sv, 3, noise.gps_satellites)


# --- (c) the four sensors of one vehicle in one call --------------------------------------------


class SensorSuite:
    """GPS, IMU, magnetometer and barometer of one vehicle: ``noise`` (SensorNoise), ``home`` =
    (lat rad, lon rad, alt m AMSL) and the Earth field (NED, gauss) bound once (module doc (c)).

    :meth:`sample` is ``gps_fix`` (when asked), ``imu_sample``, ``magnetometer_sample`` and
    ``barometer_sample`` of one state, in that order on one generator: the same expressions in
    the same order, so the same floats, with one draw of the normals for the last three and no
    intermediate tuples."""

    __slots__ = ("noise", "home", "field_ned_gauss", "_imu", "_mag", "_baro_std", "_home_alt")

    def __init__(self, noise: SensorNoise, home_geodetic, field_ned_gauss):
        self.noise = noise
        self.home = tuple(float(c) for c in home_geodetic)
        self.field_ned_gauss = tuple(float(c) for c in field_ned_gauss)
        ba, bg = noise.accel_bias_m_s2, noise.gyro_bias_rad_s
        self._imu = (noise.accel_noise_std_m_s2, noise.gyro_noise_std_rad_s,
                     ba[0], ba[1], ba[2], bg[0], bg[1], bg[2])
        self._mag = (noise.mag_noise_std_gauss, *self.field_ned_gauss)
        self._baro_std = noise.baro_noise_std_Pa
        self._home_alt = self.home[2]

    def sample(self, x, specific_force_frd, rng,
               with_gps: bool) -> tuple[GpsFix | None, ImuSample, MagSample, BaroSample]:
        """(GPS fix or None, IMU, magnetometer, barometer) of the model state ``x`` (the tuple of
        floats of ``sitl.model``: p_ned 0:3, v_ned 3:6, q_wxyz 6:10, omega_frd 10:13) with the
        accelerometer reading ``specific_force_frd`` (plain floats: unlike the four functions,
        no ``float()`` of each input). Draws 6 normals for the fix (when ``with_gps``), then
        10."""
        fix = gps_fix(x[0:3], x[3:6], self.home, rng, self.noise) if with_gps else None
        z0, z1, z2, z3, z4, z5, z6, z7, z8, z9 = _normals(rng, 10)
        sa, sg, ba0, ba1, ba2, bg0, bg1, bg2 = self._imu
        f = specific_force_frd
        imu = _new(ImuSample, (
            (f[0] + ba0 + sa * z0, f[1] + ba1 + sa * z1, f[2] + ba2 + sa * z2),
            (x[10] + bg0 + sg * z3, x[11] + bg1 + sg * z4, x[12] + bg2 + sg * z5)))
        # mag_field_frd, then magnetometer_sample's noise
        sm, mn, me, md = self._mag
        w, qx, qy, qz = x[6], x[7], x[8], x[9]
        xx, yy, zz, xy, xz, yz = qx * qx, qy * qy, qz * qz, qx * qy, qx * qz, qy * qz
        wx, wy, wz = w * qx, w * qy, w * qz
        s = 2.0 / (w * w + xx + yy + zz)
        mag = _new(MagSample, ((
            (1.0 - s * (yy + zz)) * mn + s * (xy + wz) * me + s * (xz - wy) * md + sm * z6,
            s * (xy - wz) * mn + (1.0 - s * (xx + zz)) * me + s * (yz + wx) * md + sm * z7,
            s * (xz + wy) * mn + s * (yz - wx) * me + (1.0 - s * (xx + yy)) * md + sm * z8,
        ),))
        p, t = isa_atmosphere(self._home_alt - x[2])
        p += self._baro_std * z9
        return fix, imu, mag, _new(BaroSample, (p / 100.0, isa_pressure_altitude(p), t - 273.15))
