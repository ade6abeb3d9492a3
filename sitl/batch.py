"""The physical world of many vehicles at once: paper Eq. 1-11, RK4, loads, wind and noise over a
leading batch axis (numpy, structure of arrays).

:class:`BatchWorld` flies N independent vehicles, run ``i`` being exactly what
``sitl.runtime.SimCore(scenarios[i], vehicles[i])`` flies: the same initial state
(``sitl.model.initial_state``), the same random streams (the scenario seed split by
``SeedSequence.spawn(3)``: wind field, measurement noise, HIL sensors), the same sources
(``sitl.scenario.build_sources``: the scalar constructors draw the wind series, this module only
reads them), the same measurement noise (``sitl.sensors.MeasurementNoise``: 12 standard normals a
step from the run's own generator, drawn here in blocks, which is the same stream) and the same
step (``sitl.model`` Eq. 5-11 and RK4, every expression in the scalar code's order so that the
two paths agree to round-off; ``tests/test_batch_equality.py`` holds them together).

The RK4 step runs in :mod:`sitl.batch_kernels` (numba, one loop over the vehicles, each stepped
by the scalar simulator's compiled step, so the same bits as SimCore) when numba is installed,
else in :class:`BatchRK4` (numpy, the same expressions, equal to round-off).

Layout: the state is one ``(15, N)`` array (rows = ``sitl.model`` state components), vehicle
constants are ``(N,)`` arrays (the true vehicle may differ per run), the environment is
evaluated once per step (held over it, as SimCore does). Branches are ``np.where``; the rotor-lag
branch of the model is taken per run (tau > 0) and skipped when no run has a lag.

What it does not model (:class:`BatchUnsupported` names it, and the campaign then flies those
runs through the scalar loop): ground starts. Ground contact in flight is a crash: the run is
flagged (``crashed``) and frozen where it hit the plane (z >= ground_z), where the scalar
simulator would let it rest on the ground; either way the run has failed.

No wall clock, no global random state; ``step`` allocates only numpy temporaries.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from glmav import jit
from glmav.params import VehicleParams
from glmav.signals import Measurement
from sitl import batch_kernels
from sitl.loads import ConstantLoads, NoLoads, SineLoads
from sitl.model import STATE_SIZE, ModelConstants, check_step_size, initial_state, model_constants
from sitl.scenario import Scenario, build_sources
from sitl.wind import ConstantWind, Gust, NoWind, SampledSeries, SumWind

NOISE_BLOCK_STEPS = 64  # measurement-noise draws per refill (per run: 64 x 12 normals)


class BatchUnsupported(ValueError):
    """A run this engine cannot fly (the caller falls back to the scalar loop)."""


# --- vehicle constants -------------------------------------------------------------------------


_CONST_FIELDS = ("kx", "ky", "kz", "downwash_k", "inv_mass", "g", "weight", "ex", "ey", "ez",
                 "inv_jxx", "inv_jyy", "inv_jzz", "tau_s", "inv_tau", "o1_min", "o1_max",
                 "o2_min", "o2_max", "delta_max")


class BatchConstants:
    """:class:`sitl.model.ModelConstants` of N vehicles, one ``(N,)`` array per field."""

    def __init__(self, vehicles: Sequence[VehicleParams]) -> None:
        cs: list[ModelConstants] = [model_constants(v) for v in vehicles]
        for name in _CONST_FIELDS:
            setattr(self, name, np.array([getattr(c, name) for c in cs], dtype=float))

        def arr(name: str) -> np.ndarray:
            return np.array([getattr(v, name) for v in vehicles], dtype=float)

        # the rotor coefficients of Eq. 5 / Eq. 10 (glmav.rotor), products as it forms them
        s = arr("sigma_efficiency")
        self.sigma_alpha = s * arr("alpha_N_s2_per_rad2")
        self.sigma = s
        self.beta, self.d = arr("beta_N_s2_per_rad2"), arr("rotor2_offset_d_m")
        self.gamma1, self.gamma2 = arr("gamma1_Nm_s2_per_rad2"), arr("gamma2_Nm_s2_per_rad2")
        self.lag = self.tau_s > 0.0
        self.any_lag = bool(np.any(self.lag))
        self.constants = cs
        # (N, K): each vehicle's constants of the compiled step (ModelConstants.kernel)
        self.kernel = np.array([c.kernel for c in cs], dtype=float)


# --- the environment: loads and wind of every run ----------------------------------------------


class _Loads:
    """Every run's loads as Eq. 47 sines (bias + amplitude sin(w t + phase); constant and none
    are sines of zero amplitude, which gives the same numbers)."""

    def __init__(self, sources: Sequence) -> None:
        n = len(sources)
        self.fb, self.fa = np.zeros((3, n)), np.zeros((3, n))
        self.mb, self.ma = np.zeros((3, n)), np.zeros((3, n))
        self.w, self.ph = np.zeros(n), np.zeros(n)
        for i, s in enumerate(sources):
            if isinstance(s, SineLoads):
                self.fb[:, i], self.fa[:, i] = s.force_bias_N, s.force_amplitude_N
                self.mb[:, i], self.ma[:, i] = s.moment_bias_Nm, s.moment_amplitude_Nm
                self.w[i], self.ph[i] = s.omega_rad_s, s.phase_rad
            elif isinstance(s, ConstantLoads):
                self.fb[:, i], self.mb[:, i] = s.force_ned_N, s.moment_frd_Nm
            elif not isinstance(s, NoLoads):
                raise BatchUnsupported(f"loads source {type(s).__name__} has no batched form")
        self.active = bool(np.any(self.fb) or np.any(self.fa) or np.any(self.mb)
                           or np.any(self.ma))

    def force_moment(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(F_ext NED (3, N), M_ext FRD (3, N)) at time t (``sitl.loads.sine_loads_eq47``)."""
        s = np.sin(self.w * t + self.ph)
        return self.fb + self.fa * s, self.mb + self.ma * s


def _wind_parts(src) -> tuple:
    if isinstance(src, SumWind):
        return tuple(p for s in src.sources for p in _wind_parts(s))
    if isinstance(src, NoWind):
        return ()
    return (src,)


def _is_series(src) -> bool:
    return isinstance(src, SampledSeries)  # Kaimal or Dryden: a sampled (u, v, w) series


class _Wind:
    """Every run's wind: the same structure (a sum of constant, series and gust parts, in the
    scalar ``SumWind`` order) with per-run values."""

    def __init__(self, sources: Sequence) -> None:
        parts = [_wind_parts(s) for s in sources]
        sig = [tuple((type(p).__name__, len(p._n) if _is_series(p) else 0) for p in ps)
               for ps in parts]
        if any(s != sig[0] for s in sig):
            raise BatchUnsupported("wind: runs differ in the structure of their wind sources")
        self.kinds: list[tuple] = []
        n = len(sources)
        for j, (name, _) in enumerate(sig[0] if sig else ()):
            col = [ps[j] for ps in parts]
            if isinstance(col[0], ConstantWind):
                self.kinds.append(("const", np.array([c._v for c in col]).T.copy()))
            elif _is_series(col[0]):
                ns = len(col[0]._n)
                tab = np.empty((3, n, ns))
                for i, c in enumerate(col):
                    tab[0, i], tab[1, i], tab[2, i] = c._n, c._e, c._d
                adv = np.array([c._adv[:2] for c in col]).T.copy()
                dts = np.array([c.sample_dt_s for c in col])
                self.kinds.append(("series", tab.reshape(3, n * ns), adv, dts, ns,
                                   np.arange(n) * ns))
            elif isinstance(col[0], Gust):
                self.kinds.append(("gust", np.array([c.amplitude_m_s for c in col]),
                                   np.array([c.start_s for c in col]),
                                   np.array([c.duration_s for c in col]),
                                   np.array([c._axis for c in col]).T.copy()))
            else:
                raise BatchUnsupported(f"wind source {name} has no batched form")
        self.active = bool(self.kinds)

    def wind_ned(self, t: float, p: np.ndarray) -> np.ndarray:
        """(3, N) wind at time t and positions p (3, N): the sum of the parts, in order."""
        out = np.zeros((3, p.shape[1]))
        for part in self.kinds:
            if part[0] == "const":
                out += part[1]
            elif part[0] == "series":  # SampledSeries.wind_ned, vectorised
                _, tab, adv, dts, ns, off = part
                x = (t - p[0] * adv[0] - p[1] * adv[1]) / dts
                fi = np.floor(x)
                a = x - fi
                i = fi.astype(np.int64) % ns
                j = np.where(i + 1 < ns, i + 1, 0)
                i += off
                j += off
                si, sj = tab[:, i], tab[:, j]
                out += si + a * (sj - si)
            else:  # gust: sitl.wind.one_minus_cos_gust along the gust axis
                _, amp, start, dur, axis = part
                tau = t - start
                g = np.where((tau <= 0.0) | (tau >= dur), 0.0,
                             0.5 * amp * (1.0 - np.cos(2.0 * math.pi * tau / dur)))
                out += g * axis
        return out


class _Noise:
    """Every run's measurement noise (``sitl.sensors.MeasurementNoise.corrupt``), drawing 12
    normals a step from the run's own generator, in blocks."""

    def __init__(self, noises: Sequence, rngs: Sequence[np.random.Generator],
                 block: int) -> None:
        self.level = np.array([m.relative_level for m in noises])
        self.on = self.level > 0.0
        self.idx = np.flatnonzero(self.on)
        self.active = self.idx.size > 0
        self.fp = np.array([m.position_floor_m for m in noises])
        self.fv = np.array([m.velocity_floor_m_s for m in noises])
        self.fe = np.array([m.euler_floor_rad for m in noises])
        self.fw = np.array([m.omega_floor_rad_s for m in noises])
        self.ref = np.array([m.position_ref_ned_m for m in noises]).T.copy()
        self.rngs = [rngs[i] for i in self.idx]
        self.block = block
        self._buf = np.zeros((12, self.idx.size, block))
        self._used = block

    def _draws(self) -> np.ndarray:
        """(12, N) standard normals for this step (zeros for noise-free runs)."""
        if self._used == self.block:
            for j, rng in enumerate(self.rngs):
                self._buf[:, j, :] = rng.standard_normal((self.block, 12)).T
            self._used = 0
        z = np.zeros((12, self.level.size))
        z[:, self.idx] = self._buf[:, :, self._used]
        self._used += 1
        return z

    def corrupt(self, p, v, e, w):
        """Noisy (p, v, eta, omega), each (3, N); runs with level 0 pass through unchanged."""
        if not self.active:
            return p, v, e, w
        z = self._draws()
        k = self.level
        mx = np.maximum
        pn = p + k * mx(np.abs(p - self.ref), self.fp) * z[0:3]
        vn = v + k * mx(np.abs(v), self.fv) * z[3:6]
        en = e + k * mx(np.abs(e), self.fe) * z[6:9]
        en[2] = np.where(self.on, wrap_pi(en[2]), e[2])
        wn = w + k * mx(np.abs(w), self.fw) * z[9:12]
        return pn, vn, en, wn


def wrap_pi(a: np.ndarray) -> np.ndarray:
    """``glmav.frames.wrap_pi`` element-wise (fmod form, the same numbers)."""
    r = np.fmod(a + math.pi, 2.0 * math.pi)
    r = np.where(r <= 0.0, r + 2.0 * math.pi, r)
    return r - math.pi


def euler_from_quat(q: np.ndarray) -> np.ndarray:
    """``glmav.frames.euler_from_quat`` over columns: q (4, N) -> (phi, theta, psi) (3, N)."""
    w, x, y, z = q
    n = np.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    sth = np.clip(2.0 * (w * y - z * x), -1.0, 1.0)
    return np.array([np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)),
                     np.arcsin(sth),
                     np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))])


# --- the model, vectorised ---------------------------------------------------------------------


class _Prepared(NamedTuple):
    """What :func:`sitl.model._prepare` computes once per step, for every run."""

    cmd1: np.ndarray
    cmd2: np.ndarray
    w1c: np.ndarray  # clipped command squared
    w2c: np.ndarray
    tx2: np.ndarray  # Eq. 5 per unit Omega2^2 (T_x, T_y), T_z's lower-rotor column
    ty2: np.ndarray
    tz2: np.ndarray
    l2: np.ndarray  # Eq. 10 per unit Omega2^2 (L, M)
    m2: np.ndarray
    m_ext: np.ndarray | None  # (3, N); None: zero for every run
    f_ext: np.ndarray | None  # (3, N)
    wind: np.ndarray | None  # (3, N)


def prepare(c: BatchConstants, u: np.ndarray, f_ext: np.ndarray, m_ext: np.ndarray,
            wind: np.ndarray) -> _Prepared:
    """Clip the command (``sitl.model.clip_command``) and build the Eq. 5 / Eq. 10 columns."""
    o1 = np.clip(u[0], c.o1_min, c.o1_max)
    o2 = np.clip(u[1], c.o2_min, c.o2_max)
    dx = np.clip(u[2], -c.delta_max, c.delta_max)
    dy = np.clip(u[3], -c.delta_max, c.delta_max)
    sx, cx = np.sin(dx), np.cos(dx)
    sy, cy = np.sin(dy), np.cos(dy)
    db = c.d * c.beta
    return _Prepared(o1, o2, o1 * o1, o2 * o2, -c.beta * sy * cx, -c.beta * sx,
                     c.sigma * c.beta * cx * cy, -db * sx, db * sy * cx, m_ext, f_ext, wind)


def derivative(x: np.ndarray, c: BatchConstants, pre: _Prepared, out: np.ndarray) -> np.ndarray:
    """x_dot of every run into ``out`` (15, N): ``sitl.model._stage`` (Eq. 1, 3, 5-11)."""
    vx, vy, vz = x[3], x[4], x[5]
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    wp, wq, wr = x[10], x[11], x[12]
    if c.any_lag:
        o1, o2 = x[13], x[14]
        w1 = np.where(c.lag, o1 * o1, pre.w1c)
        w2 = np.where(c.lag, o2 * o2, pre.w2c)
        out[13] = np.where(c.lag, (pre.cmd1 - o1) * c.inv_tau, 0.0)
        out[14] = np.where(c.lag, (pre.cmd2 - o2) * c.inv_tau, 0.0)
    else:
        w1, w2 = pre.w1c, pre.w2c
        out[13] = 0.0
        out[14] = 0.0
    # Eq. 5 (thrust) and Eq. 10 + Eq. 11 (moments)
    tx = pre.tx2 * w2
    ty = pre.ty2 * w2
    tz = c.sigma_alpha * w1 + pre.tz2 * w2
    gl = pre.l2 * w2
    gm = pre.m2 * w2
    gn = c.gamma1 * w1 + c.gamma2 * w2
    if pre.m_ext is not None:
        gl = gl + pre.m_ext[0]
        gm = gm + pre.m_ext[1]
        gn = gn + pre.m_ext[2]
    # Eq. 6: downwash V_r = (0, 0, v_i) and its own drag f_w(V_r)
    vi = np.sqrt(np.abs(tz) * c.downwash_k)
    fwr_z = c.kz * vi * np.sqrt(vi * vi)
    # rotation body -> NED of the (unnormalised) quaternion (glmav.frames.quat_rotation_rows)
    s = 2.0 / (qw * qw + qx * qx + qy * qy + qz * qz)
    xx, yy, zz = s * qx * qx, s * qy * qy, s * qz * qz
    xy, xz, yz = s * qx * qy, s * qx * qz, s * qy * qz
    wx_, wy_, wz_ = s * qw * qx, s * qw * qy, s * qw * qz
    r00, r01, r02 = 1.0 - yy - zz, xy - wz_, xz + wy_
    r10, r11, r12 = xy + wz_, 1.0 - xx - zz, yz - wx_
    r20, r21, r22 = xz - wy_, yz + wx_, 1.0 - xx - yy
    # Eq. 6-7: air velocity and drag (a zero wind adds exact zeros: skipped)
    ax = 0.0 - (r00 * vx + r10 * vy + r20 * vz)
    ay = 0.0 - (r01 * vx + r11 * vy + r21 * vz)
    az = vi - (r02 * vx + r12 * vy + r22 * vz)
    if pre.wind is not None:
        wn, we, wd = pre.wind
        ax += r00 * wn + r10 * we + r20 * wd
        ay += r01 * wn + r11 * we + r21 * wd
        az += r02 * wn + r12 * we + r22 * wd
    nrm = np.sqrt(ax * ax + ay * ay + az * az)
    fbx = c.kx * ax * nrm - 0.0
    fby = c.ky * ay * nrm - 0.0
    fbz = c.kz * az * nrm - fwr_z
    if pre.f_ext is not None:  # F_ext rotated into FRD, added term by term (sitl.model order)
        fn, fe, fd = pre.f_ext
        fbx = fbx + r00 * fn + r10 * fe + r20 * fd
        fby = fby + r01 * fn + r11 * fe + r21 * fd
        fbz = fbz + r02 * fn + r12 * fe + r22 * fd
    # Eq. 8 (gravity) and Eq. 9 (total force)
    mg = c.weight
    sg = 2.0 * mg / (qw * qw + qx * qx + qy * qy + qz * qz)
    fx = (tx + sg * (qx * qz - qw * qy)) + fbx
    fy = (ty + sg * (qy * qz + qw * qx)) + fby
    fz = (tz + (mg - sg * (qx * qx + qy * qy))) + fbz
    im = c.inv_mass
    out[0], out[1], out[2] = vx, vy, vz
    out[3] = (r00 * fx + r01 * fy + r02 * fz) * im
    out[4] = (r10 * fx + r11 * fy + r12 * fz) * im
    out[5] = (r20 * fx + r21 * fy + r22 * fz) * im
    out[6] = 0.5 * (-qx * wp - qy * wq - qz * wr)
    out[7] = 0.5 * (qw * wp + qy * wr - qz * wq)
    out[8] = 0.5 * (qw * wq - qx * wr + qz * wp)
    out[9] = 0.5 * (qw * wr + qx * wq - qy * wp)
    out[10] = c.ex * wq * wr + gl * c.inv_jxx
    out[11] = c.ey * wr * wp + gm * c.inv_jyy
    out[12] = c.ez * wp * wq + gn * c.inv_jzz
    return out


class BatchRK4:
    """Classical RK4 of :func:`derivative` (``sitl.model._rk4``) with preallocated stages."""

    def __init__(self, n: int) -> None:
        self.k = np.empty((4, STATE_SIZE, n))
        self.tmp = np.empty((STATE_SIZE, n))

    def step(self, x: np.ndarray, c: BatchConstants, pre: _Prepared, dt: float) -> np.ndarray:
        k1, k2, k3, k4 = self.k
        tmp = self.tmp
        h = 0.5 * dt
        derivative(x, c, pre, k1)
        np.multiply(k1, h, out=tmp)
        tmp += x
        derivative(tmp, c, pre, k2)
        np.multiply(k2, h, out=tmp)
        tmp += x
        derivative(tmp, c, pre, k3)
        np.multiply(k3, dt, out=tmp)
        tmp += x
        derivative(tmp, c, pre, k4)
        # x + dt/6 (k1 + 2 (k2 + k3) + k4)
        np.add(k2, k3, out=tmp)
        tmp *= 2.0
        tmp += k1
        tmp += k4
        tmp *= dt / 6.0
        xn = x + tmp
        q = xn[6:10]
        q *= 1.0 / np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        if c.any_lag:
            xn[13] = np.where(c.lag, xn[13], pre.cmd1)
            xn[14] = np.where(c.lag, xn[14], pre.cmd2)
        else:
            xn[13], xn[14] = pre.cmd1, pre.cmd2
        return xn


# --- the world ---------------------------------------------------------------------------------


class BatchWorld:
    """N simulators in lockstep (see module doc). ``x`` is the (15, N) true state, ``k`` the step.

    ``BatchWorld(scenarios, vehicles, dt_s)``: one scenario (its seed, initial state, loads, wind,
    noise) and one TRUE vehicle per run.
    """

    def __init__(self, scenarios: Sequence[Scenario], vehicles: Sequence[VehicleParams], *,
                 dt_s: float = 0.001, ground_z: float = 0.0,
                 noise_block: int = NOISE_BLOCK_STEPS, kernel: str = "auto") -> None:
        if len(scenarios) != len(vehicles) or not scenarios:
            raise ValueError("BatchWorld: need one vehicle per scenario, at least one run")
        self.n = n = len(scenarios)
        self.dt_s = dt_s
        self.ground_z = ground_z
        self.c = BatchConstants(vehicles)
        for cst in self.c.constants:
            check_step_size(cst, dt_s)
        x0 = np.empty((STATE_SIZE, n))
        loads, winds, noises, rngs = [], [], [], []
        for i, sc in enumerate(scenarios):
            ini = sc.initial
            if ini.mode != "airborne":
                raise BatchUnsupported(f"scenario {sc.name!r}: ground starts are not batched")
            seeds = np.random.SeedSequence(sc.seed).spawn(3)
            rng_wind, rng_meas = np.random.default_rng(seeds[0]), np.random.default_rng(seeds[1])
            src = build_sources(sc, rng_wind)
            loads.append(src.loads)
            winds.append(src.wind)
            noises.append(src.noise)
            rngs.append(rng_meas)
            x0[:, i] = initial_state(ini.position_ned_m, ini.velocity_ned_m_s, ini.euler_rad,
                                     ini.omega_frd_rad_s, self.c.constants[i], hover_rotors=True)
        self.loads = _Loads(loads)
        self.wind = _Wind(winds)
        self.noise = _Noise(noises, rngs, noise_block)
        self.x = x0
        self.k = 0
        self.crashed = np.zeros(n, dtype=bool)
        self.kernel = jit.choose(kernel, "numba", "numpy", available=batch_kernels.available())
        self._rk4 = BatchRK4(n)
        self._zero3 = np.zeros((3, n))

    @property
    def t_s(self) -> float:
        return self.k * self.dt_s

    def truth_euler(self) -> np.ndarray:
        """(3, N) Euler angles of the true attitude (``SimCore.truth``)."""
        return euler_from_quat(self.x[6:10])

    def measurement(self, eta: np.ndarray | None = None) -> Measurement:
        """What every autopilot measures now (``SimCore.measurement``), as a Measurement whose
        fields hold (N,) arrays; ``eta`` may pass the :meth:`truth_euler` already computed."""
        x = self.x
        e = self.truth_euler() if eta is None else eta
        p, v, e, w = self.noise.corrupt(x[0:3], x[3:6], e, x[10:13])
        return Measurement(self.t_s, tuple(p), tuple(v), tuple(e), tuple(w))

    def rk4(self, u: np.ndarray, f_ext: np.ndarray | None, m_ext: np.ndarray | None,
            wind: np.ndarray | None) -> np.ndarray:
        """The RK4 step of every run from the current state (no ground), by the kernel."""
        if self.kernel == "numba":
            return batch_kernels.rk4_step(self.x, self.c.kernel, u, f_ext, m_ext, wind,
                                          self.dt_s, self._zero3)
        return self._rk4.step(self.x, self.c, prepare(self.c, u, f_ext, m_ext, wind), self.dt_s)

    def step(self, u: np.ndarray) -> None:
        """Advance every run one step with the commands ``u`` (4, N) held (``SimCore.step``)."""
        t, x = self.t_s, self.x
        if self.loads.active:
            f_ext, m_ext = self.loads.force_moment(t)
        else:
            f_ext = m_ext = None
        wind = self.wind.wind_ned(t, x[0:3]) if self.wind.active else None
        xn = self.rk4(u, f_ext, m_ext, wind)
        hit = (xn[2] >= self.ground_z) | self.crashed
        if np.any(hit):
            self.crashed |= hit
            xn[:, hit] = x[:, hit]
        self.x = xn
        self.k += 1
