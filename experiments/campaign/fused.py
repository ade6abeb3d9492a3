"""The batched campaign flight compiled whole: one call flies a chunk of runs from a step to the
end of the flight (the measurement, the law, the metrics, the loads, the wind and the RK4 step
of every step), so no Python runs between the steps and no thread waits for another at each one.

``experiments.campaign.engine.fly_batch`` flies the first step in Python (the law's initial
state is built there) and hands the rest to :func:`fly_rest` when :func:`supported` says it can:
the law is :class:`autopilot.control.batch.BatchController` in its vectorised passes or a
:class:`autopilot.control.batch_law.KernelBatchLaw` (its kernel's ``batch_update`` bound into a
copy of the flight, :func:`_law_flight`), the world's wind is made of the stacked parts
``sitl.wind`` has (constants, gusts, one turbulence series at most: :func:`_wind`) and no
trajectory is recorded. With measurement noise the flight goes a block of the noise's draws at a
time (:func:`_segments`): the normals are drawn in Python between the calls, from each run's own
generator in the per-step loop's order (:func:`_draws`). The chunks (:data:`CHUNK_RUNS` runs:
a chunk's state stays in a core's L2 cache through a step; smaller ones last, :func:`chunk_bounds`)
are spread over as many Python threads as the calling thread has numba threads
(``glmav.jit.set_threads``): the compiled call releases the GIL.

Every piece is the per-step loop's own compiled code, called per chunk in the same order:
``sitl.batch``'s measurement and RK4 span, ``sitl.loads``' Eq. 47 loop,
``autopilot.control.batch``'s passes over a span, ``experiments.campaign.metrics``' accumulator;
the ground contact and the divergence check are the loop's numpy rules written per run. So each
run gets the bits the per-step loop gives it, whatever the chunk size or the thread count
(``tests/twins/test_fused_campaign.py``). A run the law's kernel declines, or a call that raises,
makes :func:`fly_rest` return False: the caller flies the batch again by the per-step loop, whose
exception names the step and the run.
"""

from __future__ import annotations

import math
import types
from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np

from autopilot.control import batch as law_batch
from autopilot.control.batch import BatchController, BatchState
from autopilot.control.batch_law import KernelBatchLaw
from experiments.campaign import metrics
from glmav import jit
from sitl import batch as world_batch
from sitl import loads as world_loads
from sitl.wind import StackedConstant, StackedGust, StackedSeries

#: runs a compiled call flies together: their state (~2 kB a run) stays in a core's L2 cache,
#: and a batch makes enough chunks for the threads to share them evenly when one core is
#: slowed by other work (measured against 64 and 256: bench_campaign's batch sizes)
CHUNK_RUNS = 128
#: runs of each of the chunks a flight on several threads ends with: the chunks' times differ
#: (another tenant slows one core), and a thread that runs out of chunks waits for the other's
#: last one, half a chunk on average; half-size chunks at the end halve that wait (64 runs fly
#: within a few % of 128 a run-step, 32 ~25 % slower)
TAIL_RUNS = 64

_measure = world_batch._measure.serial
_rk4_span = world_batch._rk4_span
_run_rk4 = world_batch._run_rk4
_sine_loads = world_loads._sine_loads
_staged_span = law_batch._staged_span
_accumulate = metrics._accumulate.serial
_SPAN = law_batch.SPAN


def supported(ctrl, world, record: bool) -> bool:
    """True when :func:`fly_rest` can fly this batch (module doc)."""
    # the law's own update: a subclass that overrides it is another law
    if isinstance(ctrl, BatchController):
        law = type(ctrl).update is BatchController.update and ctrl.passes
    else:
        law = (isinstance(ctrl, KernelBatchLaw) and type(ctrl).update is KernelBatchLaw.update
               and _keyed_serial(ctrl.kernel) is not None)
    parts = world.wind.parts if world.wind.active else []
    wind = (all(type(p) in _WIND_KINDS for p in parts)
            and sum(isinstance(p, StackedSeries) for p in parts) <= 1)
    return law and wind and not record


def _keyed_serial(kernel):
    """The serial form of ``kernel.batch_update`` when it is a ``glmav.jit.BatchLoop`` (its
    cache key follows the kernel's source, so the flight compiled with it does too), else
    None: the per-step loop flies that law."""
    fn = getattr(getattr(kernel, "batch_update", None), "serial", None)
    return fn if jit.cache_key(fn) is not None else None


def _wind(t, x, kinds, cv, st, lo, sadv, sdt, ga, gs, gd, gax, out):
    """``sitl.wind.BatchWind.wind_ned(t, x[0:3])`` for the chunk of runs from ``lo``: its
    stacked parts in order (``kinds``: 0 constant, 1 the series, 2 gust), the parts' numpy
    expressions written per run, added to zeros in the same order. The constants' and gusts'
    arrays have a leading part axis; the one series part is read in the whole batch's table
    ``st`` (3, N, samples), not copied a chunk."""
    ns = st.shape[2]
    for i in range(x.shape[1]):
        w0 = w1 = w2 = 0.0
        ic = ig = 0
        for q in range(kinds.shape[0]):
            if kinds[q] == 0:  # StackedConstant
                a0, a1, a2 = cv[ic, 0, i], cv[ic, 1, i], cv[ic, 2, i]
                ic += 1
            elif kinds[q] == 1:  # StackedSeries
                u = (t - x[0, i] * sadv[0, i] - x[1, i] * sadv[1, i]) / sdt[i]
                fi = np.floor(u)
                a = u - fi
                j0 = np.int64(fi) % ns
                j1 = j0 + 1 if j0 + 1 < ns else 0
                r = lo + i
                s0, s1, s2 = st[0, r, j0], st[1, r, j0], st[2, r, j0]
                a0 = s0 + a * (st[0, r, j1] - s0)
                a1 = s1 + a * (st[1, r, j1] - s1)
                a2 = s2 + a * (st[2, r, j1] - s2)
            else:  # StackedGust
                tau = t - gs[ig, i]
                if tau <= 0.0 or tau >= gd[ig, i]:
                    g = 0.0
                else:
                    g = 0.5 * ga[ig, i] * (1.0 - math.cos(2.0 * math.pi * tau / gd[ig, i]))
                a0, a1, a2 = g * gax[ig, 0, i], g * gax[ig, 1, i], g * gax[ig, 2, i]
                ig += 1
            w0 += a0
            w1 += a1
            w2 += a2
        out[0, i], out[1, i], out[2, i] = w0, w1, w2


def _rest(k, n, check_every, dt, ground_z, after_s, max_step, lag, has_loads, x, xn, wc, eta,
          cmd, sat, sing, rp, rpsi, ma, crashed, ground_k, div_k):
    """Step k after the law: the metrics (``ma[0]`` holds cos(phi) cos(theta) of the true
    attitude ``eta``), ``BatchWorld.step`` (loads at t = k dt, RK4, the ground) and every
    ``check_every`` steps the divergence check (``engine._diverged_columns``); returns (x, xn)
    swapped when the world stepped. ``wc`` the world's constants and scratch,
    ``ma`` the accumulator's arrays (``MetricAccumulator.ARRAYS`` after a scratch row)."""
    good, kc, cu, sc, zero3, fm, mm, lw, lph, lfb, lfa, lmb, lma, wd, wo = wc
    ct, band, last_out, e_last, e_next, prev_out, sum_e2, sum_ax2, max_e, max_ax, sum_y2, \
        max_y, min_cc, n_sat, n_sing = ma
    c = x.shape[1]
    _accumulate(x[0:3], k, k * dt >= after_s, rp[0], eta[2], rpsi[0], ct, sat, sing, max_step,
                band, last_out, e_last, e_next, prev_out, sum_e2, sum_ax2, max_e, max_ax, sum_y2,
                max_y, min_cc, n_sat, n_sing)
    if k + 1 < n:
        if has_loads:
            _sine_loads(lw, lph, lfb, lfa, lmb, lma, k * dt, fm, mm)
            f_ext, m_ext = fm, mm
        else:
            f_ext, m_ext = zero3, zero3
        has_wind = wd[0].shape[0] > 0
        if has_wind:
            _wind(k * dt, x, *wd, wo)
            wind = wo
        else:
            wind = zero3
        if lag >= 0:
            _rk4_span(x, kc, cmd, m_ext, f_ext, has_loads, wind, has_wind, dt, lag == 1, 0, c,
                      cu, sc, xn)
        else:
            for i in range(c):
                _run_rk4(i, x, kc, cmd, m_ext, f_ext, has_loads, wind, has_wind, dt, xn)
        for i in range(c):
            if xn[2, i] >= ground_z or crashed[i]:
                if not crashed[i]:
                    ground_k[i] = k + 1
                    crashed[i] = True
                for j in range(15):
                    xn[j, i] = x[j, i]
        x, xn = xn, x
    if (k + 1) % check_every == 0 or k + 1 == n:
        for i in range(c):
            if crashed[i]:
                continue
            fin = True
            for j in range(15):
                if not np.isfinite(x[j, i]):
                    fin = False
            qn = x[6, i] * x[6, i] + x[7, i] * x[7, i] + x[8, i] * x[8, i] + x[9, i] * x[9, i]
            if not (fin and qn > 1e-12):
                div_k[i] = k + 1
                crashed[i] = True
                for j in range(15):
                    x[j, i] = good[j, i]
        for i in range(c):
            for j in range(15):
                good[j, i] = x[j, i]
    return x, xn


def _sense(j, x, zs, mc):
    """``BatchWorld.sense`` of a chunk into ``mc``'s arrays: the truth's Euler angles and the
    measurement, with the normals of the segment's step ``j`` (``zs``, or (1, 12, c) zeros)."""
    level, fp, fv, fe, fw, nref, eta, meas = mc
    _measure(x, zs[j if zs.shape[0] > 1 else 0], level, fp, fv, fe, fw, nref, eta, meas)


def _fly(k0, k1, n, check_every, dt, ground_z, after_s, max_step, lag, has_loads, x, xn, wc,
         mc, zs, refp, refpsi, ma, crashed, ground_k, div_k, ls, lsn, lc):
    """Steps k0..k1-1 (of n) of ``engine.fly_batch``'s loop for one chunk, the paper law's
    passes (``autopilot.control.batch._staged_span``): ``mc`` the measurement's arrays,
    ``zs`` (k1 - k0, 12, c) the noise's normals of those steps (or (1, 12, c) zeros), ``ls`` /
    ``lsn`` the law's state (T_z, T_z', observers) and its next one, ``lc`` the law's constants
    and scratch. Returns (-1, or the step at which the law's kernel declined a run; x, xn, ls,
    lsn as they now are)."""
    level, eta, meas = mc[0], mc[6], mc[7]
    veh, vt, gk, trs, wk, lgood, pre, cmd, ach, sat, sing, ok = lc
    c = x.shape[1]
    ct = ma[0]
    for k in range(k0, k1):
        _sense(k - k0, x, zs, mc)
        rp, rpsi = refp[k], refpsi[k]
        tz, tzd, obs, opsi = ls
        ntz, ntzd, nobs, npsi = lsn
        for lo in range(0, c, _SPAN):
            _staged_span(meas[0:3], meas[3:6], meas[6:9], meas[9:12], tz, tzd, obs, opsi, rp,
                         rpsi, veh, vt, gk, trs, wk, lgood, pre, ntz, ntzd, nobs, npsi, cmd,
                         ach, sat, sing, ok, lo, min(c, lo + _SPAN))
        for i in range(c):
            if not ok[i]:
                return k, x, xn, ls, lsn
        ls, lsn = lsn, ls
        for i in range(c):  # np.cos(eta[0]) * np.cos(eta[1]) of the true attitude: without
            # noise the law's own cosines of the measured one (the same bits), unless an angle
            # is infinite (the law's pass left zeros there, np.cos gives NaN)
            if level[i] != 0.0 or math.isinf(eta[0, i]) or math.isinf(eta[1, i]):
                ct[i] = math.cos(eta[0, i]) * math.cos(eta[1, i])
            else:
                ct[i] = trs[0, i] * trs[2, i]
        x, xn = _rest(k, n, check_every, dt, ground_z, after_s, max_step, lag, has_loads, x,
                      xn, wc, eta, cmd, sat, sing, rp, rpsi, ma, crashed, ground_k, div_k)
    return -1, x, xn, ls, lsn


def _fly_law_template(k0, k1, n, check_every, dt, ground_z, after_s, max_step, lag,
                      has_loads, x, xn, wc, mc, zs, refp, refpsi, ma, crashed, ground_k, div_k,
                      ls, lsn, lc):
    """:func:`_fly` for a law whose kernel's ``batch_update`` (``autopilot.control.batch_law``)
    is the global ``_law_update`` of the copy :func:`_law_flight` compiles; ``ls`` / ``lsn``
    the law's state vectors (S, c) and the next ones."""
    eta, meas = mc[6], mc[7]
    veh, gk, cmd, tz, sat, sing = lc
    ct = ma[0]
    for k in range(k0, k1):
        _sense(k - k0, x, zs, mc)
        rp, rpsi = refp[k], refpsi[k]
        if _law_update(meas[0:3], meas[3:6], meas[6:9], meas[9:12], ls, rp, rpsi, veh, gk,
                       lsn, cmd, tz, sat, sing) >= 0:
            return k, x, xn, ls, lsn
        ls, lsn = lsn, ls
        for i in range(x.shape[1]):  # np.cos(eta[0]) * np.cos(eta[1])
            ct[i] = math.cos(eta[0, i]) * math.cos(eta[1, i])
        x, xn = _rest(k, n, check_every, dt, ground_z, after_s, max_step, lag, has_loads, x,
                      xn, wc, eta, cmd, sat, sing, rp, rpsi, ma, crashed, ground_k, div_k)
    return -1, x, xn, ls, lsn


#: the template's law update: each compiled copy binds its kernel's (:func:`_law_flight`)
_law_update = None
_wind = jit.njit(_wind)
_sense = jit.njit(_sense, inline="always")
_rest = jit.njit(_rest)
_fly = jit.njit(_fly)
_LAW_FLIGHTS: dict[str, object] = {}


def _law_flight(kernel):
    """:func:`_fly_law_template` compiled for ``kernel`` (a law's kernel module): a copy whose
    global ``_law_update`` is its serial ``batch_update``, named after it (its own cache entry,
    keyed on the kernel's source by ``glmav.jit``)."""
    f = _LAW_FLIGHTS.get(kernel.__name__)
    if f is None:
        g = dict(globals())
        g["_law_update"] = _keyed_serial(kernel)
        py = types.FunctionType(_fly_law_template.__code__, g, "_fly_law")
        py.__module__ = __name__
        py.__qualname__ = "_fly_law_" + kernel.__name__.replace(".", "_")
        py.__doc__ = _fly_law_template.__doc__
        f = _LAW_FLIGHTS[kernel.__name__] = jit.njit(py)
    return f


def chunk_bounds(runs: int, threads: int) -> list[tuple[int, int]]:
    """The chunks' run ranges (lo, hi), in the order the threads take them: CHUNK_RUNS runs each,
    and on several threads the last 2 x threads chunks TAIL_RUNS each (:data:`TAIL_RUNS`)."""
    tail = min(runs, 2 * threads * TAIL_RUNS) if threads > 1 else 0
    head = runs - tail
    return ([(lo, min(head, lo + CHUNK_RUNS)) for lo in range(0, head, CHUNK_RUNS)]
            + [(lo, min(runs, lo + TAIL_RUNS)) for lo in range(head, runs, TAIL_RUNS)])


def _cols(a: np.ndarray, lo: int, hi: int) -> np.ndarray:
    return np.ascontiguousarray(a[..., lo:hi])




class _Chunk:
    """Runs lo..hi-1 flown compiled: their arrays, kept from one segment of steps to the next
    (:meth:`fly`), and what :func:`fly_rest` stores from them."""

    def __init__(self, ctrl, state, world, acc, good, lo: int, hi: int) -> None:
        self.lo, self.hi = lo, hi
        c = hi - lo
        e = np.empty
        ld, nz = world.loads, world.noise
        self.head = (world.dt_s, world.ground_z, acc.after_s, acc.max_step,
                     -1 if world.c.lag is None else int(world.c.lag), bool(ld.active))
        self.x, self.xn = _cols(world.x, lo, hi), e((15, c))
        self.wc = (_cols(good, lo, hi), _cols(world.c.kernel, lo, hi), e((4, c)), e((4, c)),
                   np.zeros((3, c)), e((3, c)), e((3, c)), _cols(ld.w, lo, hi),
                   _cols(ld.ph, lo, hi), _cols(ld.fb, lo, hi), _cols(ld.fa, lo, hi),
                   _cols(ld.mb, lo, hi), _cols(ld.ma, lo, hi), _wind_arrays(world.wind, lo, hi),
                   e((3, c)))
        self.mc = (_cols(nz.level, lo, hi), _cols(nz.fp, lo, hi), _cols(nz.fv, lo, hi),
                   _cols(nz.fe, lo, hi), _cols(nz.fw, lo, hi), _cols(nz.ref, lo, hi),
                   e((3, c)), e((12, c)))
        self.zeros = np.zeros((1, 12, c))
        self.accs = tuple(_cols(getattr(acc, k), lo, hi) for k in metrics.MetricAccumulator.ARRAYS)
        self.ma = (e(c),) + self.accs  # a scratch row for cos(phi) cos(theta) first
        self.crashed = world.crashed[lo:hi].copy()
        self.ground_k, self.div_k = np.zeros(c, dtype=np.int64), np.zeros(c, dtype=np.int64)
        flags = (e(c, dtype=np.bool_), e(c, dtype=np.bool_))  # saturated, singular
        veh = np.ascontiguousarray(ctrl._veh[lo:hi])
        if isinstance(ctrl, BatchController):
            self.flight = _fly
            n3 = state.obs_p.shape[0]
            self.ls = (_cols(state.t_z_N, lo, hi), _cols(state.t_z_dot_N_s, lo, hi),
                       _cols(state.obs_p, lo, hi), _cols(state.obs_psi, lo, hi))
            self.lsn = (e(c), e(c), e((n3, c)), e((2, c)))
            self.lc = (veh, _cols(ctrl._veh_t, lo, hi), ctrl._gk_pad, e((7, c)),
                       e((law_batch.W_ROWS, c)), e(c, dtype=np.bool_), e(c, dtype=np.bool_),
                       e((4, c)), e((4, c)), *flags, e(c, dtype=np.bool_))
        else:
            self.flight = _law_flight(ctrl.kernel)
            self.ls = _cols(state, lo, hi)
            self.lsn = np.empty_like(self.ls)
            self.lc = (veh, ctrl._gk, e((4, c)), e(c), *flags)
        self.declined = -1

    def fly(self, k0: int, k1: int, n: int, check_every: int, refp, refpsi, zs) -> None:
        """Steps k0..k1-1; ``zs`` the noise's normals of those steps (None: no noise)."""
        out = self.flight(k0, k1, n, check_every, *self.head, self.x, self.xn, self.wc,
                          self.mc, self.zeros if zs is None else zs, refp, refpsi,
                          self.ma, self.crashed, self.ground_k, self.div_k, self.ls,
                          self.lsn, self.lc)
        self.declined, self.x, self.xn, self.ls, self.lsn = out


def _wind_arrays(wind, lo: int, hi: int) -> tuple:
    """The arguments of :func:`_wind` after ``t`` and ``x`` for runs lo..hi-1 of a
    ``sitl.wind.BatchWind`` (no parts: still air)."""
    parts = wind.parts if wind.active else []
    c = hi - lo
    kinds = np.array([_WIND_KINDS[type(p)] for p in parts], dtype=np.int64)
    cs = [p for p in parts if isinstance(p, StackedConstant)]
    gs = [p for p in parts if isinstance(p, StackedGust)]
    ser = [p for p in parts if isinstance(p, StackedSeries)]

    def rows(xs, shape):
        return np.ascontiguousarray(np.array(xs, dtype=float).reshape((len(xs),) + shape))

    if ser:
        (sp,) = ser  # supported(): one series part at most
        st, adv, dts = sp.tab, _cols(sp.adv, lo, hi), _cols(sp.dts, lo, hi)
    else:
        st, adv, dts = np.zeros((3, 1, 1)), np.zeros((2, c)), np.ones(c)
    return (kinds, rows([p.v[:, lo:hi] for p in cs], (3, c)), st, lo, adv, dts,
            rows([p.amp[lo:hi] for p in gs], (c,)), rows([p.start[lo:hi] for p in gs], (c,)),
            rows([p.dur[lo:hi] for p in gs], (c,)), rows([p.axis[:, lo:hi] for p in gs], (3, c)))


_WIND_KINDS = {StackedConstant: 0, StackedSeries: 1, StackedGust: 2}


def _segments(k0: int, n: int, noise) -> list[tuple[int, int]]:
    """Steps k0..n-1 as the compiled calls take them: one call, or with noise one a block of
    the noise's draws (the draws are made in Python between them, from each run's generator
    in the per-step loop's order)."""
    if not noise.active:
        return [(k0, n)]
    out, k, left = [], k0, noise.steps_left()
    while k < n:
        m = min(n - k, left)
        out.append((k, k + m))
        k, left = k + m, noise.block
    return out


def _draws(noise, m: int, chunks) -> list[np.ndarray]:
    """The next ``m`` steps' normals of every chunk ((m, 12, c) each, zeros for its runs
    without noise): what ``m`` calls of ``sitl.batch._Noise._draws`` give."""
    block = noise.take(m)  # (12, noisy runs, m)
    pos = np.full(noise.level.size, -1)
    pos[noise.idx] = np.arange(noise.idx.size)
    out = []
    for ch in chunks:
        zs = np.zeros((m, 12, ch.hi - ch.lo))
        p = pos[ch.lo:ch.hi]
        on = np.flatnonzero(p >= 0)
        zs[:, :, on] = block[:, p[on], :].transpose(2, 0, 1)
        out.append(zs)
    return out


def fly_rest(k0: int, n: int, check_every: int, ctrl: BatchController | KernelBatchLaw,
             state: BatchState | np.ndarray, world, acc, refp: np.ndarray, refpsi: np.ndarray,
             good: np.ndarray, reasons: list[str]) -> bool:
    """Fly steps k0..n-1 of ``engine.fly_batch`` compiled (module doc), updating ``world``,
    ``acc`` and ``reasons`` as the per-step loop would; False when a run's update was declined
    or a call raised (the world's noise may have drawn ahead): the caller flies the batch again
    by the per-step loop."""
    threads = numba.get_num_threads()
    chunks = [_Chunk(ctrl, state, world, acc, good, lo, hi)
              for lo, hi in chunk_bounds(world.n, threads)]
    threads = min(threads, len(chunks))
    pool = ThreadPoolExecutor(threads) if threads > 1 else None
    try:
        for a, b in _segments(k0, n, world.noise):
            zs = _draws(world.noise, b - a, chunks) if world.noise.active else [None] * len(chunks)
            jobs = [(ch, z) for ch, z in zip(chunks, zs, strict=True)]

            def one(job, a=a, b=b):
                job[0].fly(a, b, n, check_every, refp, refpsi, job[1])

            if pool is None:
                for job in jobs:
                    one(job)
            else:
                list(pool.map(one, jobs))
            if any(ch.declined >= 0 for ch in chunks):
                return False
    except (ArithmeticError, ValueError):
        return False
    finally:
        if pool is not None:
            pool.shutdown()
    x = np.empty_like(world.x)
    crashed = np.empty_like(world.crashed)
    dt = world.dt_s
    for ch in chunks:
        lo, hi = ch.lo, ch.hi
        x[:, lo:hi] = ch.x
        crashed[lo:hi] = ch.crashed
        for name, a in zip(metrics.MetricAccumulator.ARRAYS, ch.accs, strict=True):
            getattr(acc, name)[..., lo:hi] = a
        for j in np.flatnonzero(ch.ground_k):
            reasons[lo + j] = f"hit the ground at t = {int(ch.ground_k[j]) * dt:.3f} s"
        for j in np.flatnonzero(ch.div_k):
            reasons[lo + j] = (f"diverged by t = {int(ch.div_k[j]) * dt:.3f} s: non-finite "
                               "state or collapsed attitude quaternion")
    world.x, world.crashed = x, crashed
    world.k = n - 1
    acc.n_win += sum(1 for k in range(k0, n) if k * acc.dt >= acc.after_s)
    return True
