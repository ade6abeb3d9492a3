"""The physical world of many vehicles at once: paper Eq. 1-11, RK4, loads, wind and noise over a
leading batch axis (numpy, structure of arrays).

:class:`BatchWorld` flies N independent vehicles, run ``i`` being exactly what
``sitl.runtime.SimCore(scenarios[i], vehicles[i])`` flies: the same initial state
(``sitl.model.initial_state``), the same random streams (the scenario seed split by
``SeedSequence.spawn(3)``: wind field, measurement noise, HIL sensors), the same sources
(``sitl.scenario.build_sources``: the scalar constructors draw the wind series; each source then
gives its batched form), the same measurement noise (``sitl.sensors.MeasurementNoise``: 12
standard normals a step from the run's own generator, drawn here in blocks, which is the same
stream) and the same step (the scalar simulator's own compiled step for each vehicle);
``tests/twins/test_batch_equality.py`` holds the two paths together.

The RK4 step is :func:`rk4_step`: one compiled loop over the vehicles, each stepped by the scalar
simulator's compiled step (``sitl.model_kernel``), spread over the process's numba threads
(``glmav.jit.BatchLoop``: each vehicle's iteration reads and writes its own column only, so the
bits do not depend on the thread count, ``glmav.jit.set_threads``), so the same bits as SimCore
(``tests/twins/test_batch_world.py``: each vehicle against ``sitl.model.reference_step``). Loads and
wind come in their sources' batched forms (``sitl.loads.BatchLoads`` of each source's
``sine_terms``, ``sitl.wind.BatchWind`` of each source's ``batch_parts``).

Layout: the state is one ``(15, N)`` array (rows = ``sitl.model`` state components), the vehicle
constants one row per run (the true vehicle may differ per run), the environment is evaluated
once per step (held over it, as SimCore does).

What it does not model (:class:`BatchUnsupported` names it, and the campaign then flies those
runs through the scalar loop): ground starts. Ground contact in flight is a crash: the run is
flagged (``crashed``) and frozen where it hit the plane (z >= ground_z), where the scalar
simulator would let it rest on the ground; either way the run has failed.

No wall clock, no global random state; ``step`` allocates only numpy temporaries.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numba import prange

from glmav import frames, jit
from glmav.distinct import Distinct, per_distinct
from glmav.params import VehicleParams
from glmav.signals import Measurement
from sitl import model_kernel, wire_kernel
from sitl.loads import BatchLoads
from sitl.model import STATE_SIZE, ModelConstants, check_step_size, initial_state, model_constants
from sitl.scenario import RANDOM_WIND_KINDS, Scenario, build_loads, build_noise, build_wind
from sitl.wind import BatchWind

NOISE_BLOCK_STEPS = 64  # measurement-noise draws per refill (per run: 64 x 12 normals)


class BatchUnsupported(ValueError):
    """A run this engine cannot fly (the caller falls back to the scalar loop)."""


# --- vehicle constants -------------------------------------------------------------------------


class BatchConstants:
    """The :class:`sitl.model.ModelConstants` of N vehicles (``constants``) and, as one (K, N)
    array, each vehicle's constants of the compiled step (``kernel``: ModelConstants.kernel, a
    column a vehicle); ``lag`` True / False when every vehicle has / has not rotor lag, None
    when they differ."""

    def __init__(self, vehicles: Sequence[VehicleParams]) -> None:
        cs: list[ModelConstants] = per_distinct(vehicles, model_constants)
        self.constants = cs
        self.kernel = np.ascontiguousarray(np.array([c.kernel for c in cs], dtype=float).T)
        has_lag = self.kernel[25] > 0.0
        self.lag = bool(has_lag[0]) if (has_lag == has_lag[0]).all() else None


def _start_quat(euler_rad) -> tuple:
    """The start attitude of ``sitl.model.initial_state``."""
    return frames.quat_from_euler([float(a) for a in euler_rad])


# --- the environment: loads and wind of every run ----------------------------------------------


def _batch_loads(sources: Sequence) -> BatchLoads:
    try:
        return BatchLoads(sources)
    except NotImplementedError as exc:  # a source without Eq. 47 terms (LoadSource.sine_terms)
        raise BatchUnsupported(f"loads: {exc}") from None


def _batch_wind(sources: Sequence) -> BatchWind:
    try:
        return BatchWind(sources)
    except (NotImplementedError, ValueError) as exc:  # WindSource.batch_parts, or mismatched
        raise BatchUnsupported(str(exc)) from None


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
        # noise-free runs read no normals: one array of zeros serves every step
        self._zeros = None if self.active else np.zeros((12, self.level.size))

    def _refill(self) -> None:
        """A new block of normals from each noisy run's generator, once the last is used."""
        if self._used == self.block:
            for j, rng in enumerate(self.rngs):
                self._buf[:, j, :] = rng.standard_normal((self.block, 12)).T
            self._used = 0

    def steps_left(self) -> int:
        """Steps the draws at hand serve before the next refill (a whole block when used)."""
        return self.block - self._used if self._used < self.block else self.block

    def take(self, m: int) -> np.ndarray:
        """The normals of the next ``m`` steps (at most :meth:`steps_left`) of the runs
        ``idx``, (12, len(idx), m): what ``m`` calls of :meth:`_draws` give them."""
        self._refill()
        if m > self.block - self._used:
            raise ValueError(f"take: {m} steps, {self.block - self._used} left in the block")
        out = self._buf[:, :, self._used:self._used + m]
        self._used += m
        return out

    def _draws(self) -> np.ndarray:
        """(12, N) standard normals for this step (zeros for noise-free runs)."""
        self._refill()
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

    def measure(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(the truth's Euler angles (3, N), the measured (12, N) = p, v, eta, omega): what
        ``euler_from_quat`` then :meth:`corrupt` give, in one compiled pass (:func:`_measure`)
        with the same draws."""
        n = x.shape[1]
        z = self._draws() if self.active else self._zeros
        eta, out = np.empty((3, n)), np.empty((12, n))
        _measure(x, z, self.level, self.fp, self.fv, self.fe, self.fw, self.ref, eta, out)
        return eta, out


def _measure(x, z, level, fp, fv, fe, fw, ref, eta, out):
    """Every run's ``glmav.frames.euler_from_quat`` of the true quaternion into ``eta`` and
    ``sitl.sensors.MeasurementNoise.corrupt`` (the (12, N) normals ``z``) into ``out``, with the
    simulator's compiled step pieces (``sitl.wire_kernel``); a zero quaternion gives NaN angles
    (what numpy's 0/0 gave) where the scalar code raises: the batched loop's divergence check
    takes that run."""
    for i in prange(x.shape[1]):
        n = wire_kernel.quat_norm(x[6, i], x[7, i], x[8, i], x[9, i])
        if n == 0.0:
            e0 = e1 = e2 = math.nan
        else:
            e0, e1, e2 = wire_kernel.euler_from_quat(x[6, i], x[7, i], x[8, i], x[9, i], n)
        eta[0, i], eta[1, i], eta[2, i] = e0, e1, e2
        k = level[i]
        if k == 0.0:  # noise-free: the truth itself
            for j in range(3):
                out[j, i] = x[j, i]
                out[3 + j, i] = x[3 + j, i]
                out[9 + j, i] = x[10 + j, i]
            out[6, i], out[7, i], out[8, i] = e0, e1, e2
            continue
        for j in range(3):
            out[j, i] = wire_kernel._noisy(x[j, i], ref[j, i], fp[i], k, z[j, i])
            out[3 + j, i] = wire_kernel._noisy(x[3 + j, i], 0.0, fv[i], k, z[3 + j, i])
            out[9 + j, i] = wire_kernel._noisy(x[10 + j, i], 0.0, fw[i], k, z[9 + j, i])
        out[6, i] = wire_kernel._noisy(e0, 0.0, fe[i], k, z[6, i])
        out[7, i] = wire_kernel._noisy(e1, 0.0, fe[i], k, z[7, i])
        out[8, i] = wire_kernel._wrap_pi(wire_kernel._noisy(e2, 0.0, fe[i], k, z[8, i]))


_measure = jit.batch_loop(_measure)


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


# --- the RK4 step, compiled ---------------------------------------------------------------------


def _inputs(i, x0, mext, fext, has_f, wind, has_w):
    """Vehicle i's state (15-tuple), moment, and force and wind with their flags: a load or
    wind counts per vehicle when non-zero, as ``sitl.model._prepare`` counts it (an absent one
    is zeros)."""
    x = (x0[0, i], x0[1, i], x0[2, i], x0[3, i], x0[4, i], x0[5, i], x0[6, i], x0[7, i],
         x0[8, i], x0[9, i], x0[10, i], x0[11, i], x0[12, i], x0[13, i], x0[14, i])
    f = (fext[0, i], fext[1, i], fext[2, i])
    w = (wind[0, i], wind[1, i], wind[2, i])
    hf = has_f and (f[0] != 0.0 or f[1] != 0.0 or f[2] != 0.0)
    hw = has_w and (w[0] != 0.0 or w[1] != 0.0 or w[2] != 0.0)
    return (x, (mext[0, i], mext[1, i], mext[2, i]), f if hf else (0.0, 0.0, 0.0), hf,
            w if hw else (0.0, 0.0, 0.0), hw)


def _run_rk4(i, x0, k, u, mext, fext, has_f, wind, has_w, dt, xn):
    """Vehicle ``i`` of :func:`_rk4_mixed`: ``sitl.model_kernel._step`` into column i of xn."""
    x, me, f, hf, w, hw = _inputs(i, x0, mext, fext, has_f, wind, has_w)
    r = model_kernel._step(x, _column26(k, i), u[0, i], u[1, i], u[2, i], u[3, i], me, f, hf,
                           w, hw, dt)
    _store15(xn, i, r)


def _rk4_mixed(x0, k, u, mext, fext, has_f, wind, has_w, dt, xn):
    """Every vehicle's ``sitl.model_kernel._step`` into xn (15, N), vehicle by vehicle, with
    or without rotor lag each (``k`` (K, N) the vehicles' ``model_kernel.constants`` as
    columns; loads and wind as :func:`_inputs` takes them). The loop of a batch whose
    vehicles differ in having rotor lag."""
    for i in prange(x0.shape[1]):
        _run_rk4(i, x0, k, u, mext, fext, has_f, wind, has_w, dt, xn)


def _column26(k, i):
    """Column i of the (26, N) kernel constants as the tuple ``model_kernel`` takes."""
    return (k[0, i], k[1, i], k[2, i], k[3, i], k[4, i], k[5, i], k[6, i], k[7, i], k[8, i],
            k[9, i], k[10, i], k[11, i], k[12, i], k[13, i], k[14, i], k[15, i], k[16, i],
            k[17, i], k[18, i], k[19, i], k[20, i], k[21, i], k[22, i], k[23, i], k[24, i],
            k[25, i])


def _store15(xn, i, r):
    """The 15 state components ``r`` into column i of xn (no inner loop: the loop around it
    is the one the compiler vectorises)."""
    xn[0, i], xn[1, i], xn[2, i], xn[3, i], xn[4, i] = r[0], r[1], r[2], r[3], r[4]
    xn[5, i], xn[6, i], xn[7, i], xn[8, i], xn[9, i] = r[5], r[6], r[7], r[8], r[9]
    xn[10, i], xn[11, i], xn[12, i], xn[13, i], xn[14, i] = r[10], r[11], r[12], r[13], r[14]


def _rk4_span(x0, k, u, mext, fext, has_f, wind, has_w, dt, lag, lo, hi, cu, sc, xn):
    """Vehicles lo..hi-1 of :func:`_rk4_uniform` in two passes: the clipped command and the
    swashplate angles' sines and cosines (``math.sin``/``cos``, the scalar step's libm calls)
    into ``cu`` / ``sc`` (:func:`_rk4_trig`), then the rest of ``model_kernel._step``
    (:func:`_rk4_vector`)."""
    _rk4_trig(u, k, lo, hi, cu, sc)
    _rk4_vector(x0, k, cu, sc, mext, fext, has_f, wind, has_w, dt, lag, lo, hi, xn)


def _rk4_trig(u, k, lo, hi, cu, sc):
    """The first pass of :func:`_rk4_span`: ``model_kernel._clipped`` and the libm calls."""
    for i in range(lo, hi):
        o1, o2, dx, dy = model_kernel._clipped(u[0, i], u[1, i], u[2, i], u[3, i],
                                               _column26(k, i))
        cu[0, i], cu[1, i] = o1, o2
        sc[0, i], sc[1, i] = math.sin(dx), math.cos(dx)
        sc[2, i], sc[3, i] = math.sin(dy), math.cos(dy)


def _rk4_vector(x0, k, cu, sc, mext, fext, has_f, wind, has_w, dt, lag, lo, hi, xn):
    """The second pass of :func:`_rk4_span`: ``model_kernel._prepared_sc`` and ``_rk4``
    (arithmetic and square roots only, every vehicle's lag the constant ``lag``), a loop the
    compiler turns into vector instructions (numba's numpy error model, so a division by zero
    does not branch out of it: its inf / nan is what the divergence check takes; otherwise
    the same operations in the same order, so the same bits)."""
    # unsigned indices: numba then leaves out the negative-index wrap, whose select would hide
    # from the vectoriser that the loop walks each row with unit stride
    ulo, uhi = np.uint64(lo), np.uint64(hi)
    if lag:
        for i in range(ulo, uhi):
            _vector_step(i, x0, k, cu, sc, mext, fext, has_f, wind, has_w, dt, True, xn)
    else:
        for i in range(ulo, uhi):
            _vector_step(i, x0, k, cu, sc, mext, fext, has_f, wind, has_w, dt, False, xn)


def _vector_step(i, x0, k, cu, sc, mext, fext, has_f, wind, has_w, dt, lag, xn):
    """Vehicle i's ``model_kernel._step`` from its clipped command and angles (inlined into
    the loops of :func:`_rk4_span`)."""
    kc = _column26(k, i)
    x, me, f, hf, w, hw = _inputs(i, x0, mext, fext, has_f, wind, has_w)
    lg, c1, c2, thrust, gamma, v_r, f_wr, cols = model_kernel._prepared_sc(
        cu[0, i], cu[1, i], sc[0, i], sc[1, i], sc[2, i], sc[3, i], me, kc, lag)
    r = model_kernel._rk4(x, kc, lg, c1, c2, thrust, gamma, v_r, f_wr, cols, me, f, hf, w, hw,
                          dt)
    _store15(xn, i, r)


#: vehicles a thread's span of :func:`_rk4_uniform` takes at a time
RK4_SPAN = 256


def _rk4_uniform(x0, k, u, mext, fext, has_f, wind, has_w, dt, lag, cu, sc, xn):
    """:func:`_rk4_mixed` for a batch whose vehicles all have rotor lag (``lag``) or none:
    spans of :data:`RK4_SPAN` vehicles (:func:`_rk4_span`, vectorised), spread over the
    threads."""
    n = x0.shape[1]
    for c in prange((n + RK4_SPAN - 1) // RK4_SPAN):
        lo = c * RK4_SPAN
        _rk4_span(x0, k, u, mext, fext, has_f, wind, has_w, dt, lag, lo, min(n, lo + RK4_SPAN),
                  cu, sc, xn)


_column26 = jit.njit(_column26, inline="always")
_inputs = jit.njit(_inputs, inline="always")
_store15 = jit.njit(_store15, inline="always")
_run_rk4 = jit.njit(_run_rk4)
_rk4_mixed = jit.batch_loop(_rk4_mixed)
_vector_step = jit.njit(_vector_step, inline="always")
_rk4_trig = jit.njit(_rk4_trig)
_rk4_vector = jit.njit(_rk4_vector, error_model="numpy")
_rk4_span = jit.njit(_rk4_span)
_rk4_uniform = jit.batch_loop(_rk4_uniform)


def rk4_step(x: np.ndarray, k: np.ndarray, u: np.ndarray, f_ext: np.ndarray | None,
             m_ext: np.ndarray | None, wind: np.ndarray | None, dt: float,
             zero3: np.ndarray, lag: bool | None = None,
             scratch: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """The next state (15, N) of every vehicle, each by the single vehicle's compiled step:
    ``k`` the (K, N) kernel constants (:attr:`BatchConstants.kernel`), ``u`` the (4, N)
    commands, loads and wind (3, N) or None for none, ``zero3`` a (3, N) array of zeros
    standing for an absent one; ``lag`` True / False when every vehicle has / has not rotor
    lag (the vectorised loop), None when they differ; ``scratch`` two (4, N) work arrays."""
    xn = np.empty_like(x)
    u = np.ascontiguousarray(u, dtype=float)
    args = (x, k, u, zero3 if m_ext is None else m_ext, zero3 if f_ext is None else f_ext,
            f_ext is not None, zero3 if wind is None else wind, wind is not None, dt)
    if lag is None:
        _rk4_mixed(*args, xn)
    else:
        cu, sc = scratch if scratch is not None else (np.empty((4, x.shape[1])),
                                                     np.empty((4, x.shape[1])))
        _rk4_uniform(*args, bool(lag), cu, sc, xn)
    return xn


# --- the world ---------------------------------------------------------------------------------


def _start_values(vals: tuple) -> tuple:
    """One run's ``initial_state`` values, their length checked as there."""
    if len(vals) != STATE_SIZE:
        raise ValueError(f"expected 3-vectors for p, v, eta, omega; got {len(vals) - 6} floats")
    return vals


def _initial_columns(cols: list[tuple], n: int) -> np.ndarray:
    """The (15, N) start states from each run's ``initial_state`` values (``float`` of each,
    as there)."""
    x0 = np.empty((STATE_SIZE, n))
    x0[:] = np.array([[float(a) for a in vals] for vals in cols], dtype=float).T
    return x0


def initial_states_reference(scenarios: Sequence[Scenario], vehicles: Sequence[VehicleParams]
                             ) -> np.ndarray:
    """The (15, N) start states as ``sitl.model.initial_state`` gives them a run (the
    reference of :class:`BatchWorld`'s)."""
    x0 = np.empty((STATE_SIZE, len(scenarios)))
    for i, (sc, v) in enumerate(zip(scenarios, vehicles, strict=True)):
        ini = sc.initial
        x0[:, i] = initial_state(ini.position_ned_m, ini.velocity_ned_m_s, ini.euler_rad,
                                 ini.omega_frd_rad_s, model_constants(v), hover_rotors=True)
    return x0


class BatchWorld:
    """N simulators in lockstep (see module doc). ``x`` is the (15, N) true state, ``k`` the step.

    ``BatchWorld(scenarios, vehicles, dt_s)``: one scenario (its seed, initial state, loads, wind,
    noise) and one TRUE vehicle per run. What runs share is made once per distinct value (the
    vehicle constants, the loads, the wind of a kind that draws nothing, the noise, the start
    attitude: pure functions of it); ``tests/experiments/test_campaign_setup.py`` holds the
    arrays to a construction run by run.
    """

    def __init__(self, scenarios: Sequence[Scenario], vehicles: Sequence[VehicleParams], *,
                 dt_s: float = 0.001, ground_z: float = 0.0,
                 noise_block: int = NOISE_BLOCK_STEPS) -> None:
        if len(scenarios) != len(vehicles) or not scenarios:
            raise ValueError("BatchWorld: need one vehicle per scenario, at least one run")
        self.n = n = len(scenarios)
        self.dt_s = dt_s
        self.ground_z = ground_z
        self.c = BatchConstants(vehicles)
        for cst in {id(c): c for c in self.c.constants}.values():  # once a distinct vehicle
            check_step_size(cst, dt_s)
        loads, winds, noises, rngs = [], [], [], []
        # the sources and start attitudes that do not depend on the run's random streams are
        # made once per distinct configuration (build_loads, build_wind, build_noise and
        # quat_from_euler are pure): the same objects' numbers as a build_sources a run
        made_loads, made_wind, made_noise, made_quat = (Distinct() for _ in range(4))
        made_rotors: dict[int, tuple[float, float]] = {}
        cols = []
        for i, sc in enumerate(scenarios):
            ini = sc.initial
            if ini.mode != "airborne":
                raise BatchUnsupported(f"scenario {sc.name!r}: ground starts are not batched")
            # the generators only where a stream is drawn from (~50 us a run to make them)
            random_wind = sc.wind.kind in RANDOM_WIND_KINDS
            noisy = sc.noise.relative_level > 0.0
            rng_wind = rng_meas = None
            if random_wind or noisy:
                seeds = np.random.SeedSequence(sc.seed).spawn(3)
                if random_wind:
                    rng_wind = np.random.default_rng(seeds[0])
                if noisy:
                    rng_meas = np.random.default_rng(seeds[1])
            ld = made_loads.get(sc.loads, build_loads, sc.loads)
            wd = (build_wind(sc.wind, rng_wind) if random_wind
                  else made_wind.get(sc.wind, build_wind, sc.wind, None))
            nz = made_noise.get(sc.noise, build_noise, sc)  # of sc.noise alone
            loads.append(ld)
            winds.append(wd)
            noises.append(nz)
            rngs.append(rng_meas)
            # initial_state(..., hover_rotors=True), its parts made once a distinct value
            c = self.c.constants[i]
            q = made_quat.get(ini.euler_rad, _start_quat, ini.euler_rad)
            rot = made_rotors.get(id(c))  # the constants are the vehicles' (self.c holds them)
            if rot is None:
                rot = made_rotors[id(c)] = c.params.hover_omegas()
            cols.append(_start_values((*ini.position_ned_m, *ini.velocity_ned_m_s, *q,
                                       *ini.omega_frd_rad_s, *rot)))
        x0 = _initial_columns(cols, n)
        self.loads = _batch_loads(loads)
        self.wind = _batch_wind(winds)
        self.noise = _Noise(noises, rngs, noise_block)
        self.x = x0
        self.k = 0
        self.crashed = np.zeros(n, dtype=bool)
        self._zero3 = np.zeros((3, n))
        self._scratch = (np.empty((4, n)), np.empty((4, n)))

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

    def sense(self) -> tuple[np.ndarray, Measurement]:
        """(:meth:`truth_euler`, :meth:`measurement`) in one compiled pass (``_Noise.measure``),
        the same numbers; the Measurement's fields are (3, N) views of one array."""
        eta, m = self.noise.measure(self.x)
        return eta, Measurement(self.t_s, m[0:3], m[3:6], m[6:9], m[9:12])

    def rk4(self, u: np.ndarray, f_ext: np.ndarray | None, m_ext: np.ndarray | None,
            wind: np.ndarray | None) -> np.ndarray:
        """The RK4 step of every run from the current state (no ground): :func:`rk4_step`."""
        return rk4_step(self.x, self.c.kernel, u, f_ext, m_ext, wind, self.dt_s, self._zero3,
                        self.c.lag, self._scratch)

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
