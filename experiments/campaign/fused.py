"""The batched flight of the paper's law compiled whole: one call flies a chunk of runs from a
step to the end of the flight (the measurement, the law, the metrics, the loads and the RK4 step
of every step), so no Python runs between the steps and no thread waits for another at each one.

``experiments.campaign.engine.fly_batch`` flies the first step in Python (the law's initial
state is built there) and hands the rest to :func:`fly_rest` when :func:`supported` says it can:
the law is :class:`autopilot.control.batch.BatchController` in its vectorised passes, the world
has no wind and no measurement noise (their streams are drawn by numpy generators in Python),
and no trajectory is recorded. The chunks (:data:`CHUNK_RUNS` runs, the state of one chunk stays
in a core's L2 cache through a step) are spread over as many Python threads as the calling
thread has numba threads (``glmav.jit.set_threads``): the compiled call releases the GIL.

Every piece is the per-step loop's own compiled code, called per chunk in the same order:
``sitl.batch``'s measurement and RK4 span, ``sitl.loads``' Eq. 47 loop,
``autopilot.control.batch``'s passes over a span, ``experiments.campaign.metrics``' accumulator;
the ground contact and the divergence check are the loop's numpy rules written per run. So each
run gets the bits the per-step loop gives it, whatever the chunk size or the thread count
(``tests/twins/test_fused_campaign.py``). A run the law's kernel declines, or a call that raises,
makes :func:`fly_rest` return None: the caller flies the batch again by the per-step loop, whose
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

#: runs a compiled call flies together (a multiple of the law's pass span)
CHUNK_RUNS = 256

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
    return law and not record and not world.wind.active and not world.noise.active


def _keyed_serial(kernel):
    """The serial form of ``kernel.batch_update`` when it is a ``glmav.jit.BatchLoop`` (its
    cache key follows the kernel's source, so the flight compiled with it does too), else
    None: the per-step loop flies that law."""
    fn = getattr(getattr(kernel, "batch_update", None), "serial", None)
    return fn if jit.cache_key(fn) is not None else None


def _rest(k, n, check_every, dt, ground_z, after_s, max_step, lag, has_loads, x, xn, wc, eta,
          cmd, sat, sing, rp, rpsi, ma, crashed, ground_k, div_k):
    """Step k after the law: the metrics (``ma[0]`` holds cos(phi) cos(theta) of the true
    attitude ``eta``), ``BatchWorld.step`` (loads at t = k dt, RK4, the
    ground) and every ``check_every`` steps the divergence check (``engine._diverged_columns``);
    returns (x, xn) swapped when the world stepped. ``wc`` the world's constants and scratch,
    ``ma`` the accumulator's arrays (:data:`_ACC` and a scratch row first)."""
    good, kc, cu, sc, zero3, fm, mm, lw, lph, lfb, lfa, lmb, lma = wc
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
        if lag >= 0:
            _rk4_span(x, kc, cmd, m_ext, f_ext, has_loads, zero3, False, dt, lag == 1, 0, c, cu,
                      sc, xn)
        else:
            for i in range(c):
                _run_rk4(i, x, kc, cmd, m_ext, f_ext, has_loads, zero3, False, dt, xn)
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


def _fly(k0, n, check_every, dt, ground_z, after_s, max_step, lag, has_loads, x, xn, wc, mc,
         refp, refpsi, ma, crashed, ground_k, div_k, tz, tzd, obs, opsi, lc):
    """Steps k0..n-1 of ``engine.fly_batch``'s loop for one chunk, the paper law's passes
    (``autopilot.control.batch._staged_span``); ``mc`` the measurement's arrays, ``lc`` the
    law's constants and scratch. Returns -1, or the step at which the law's kernel declined a
    run (module doc)."""
    z, level, fp, fv, fe, fw, nref, eta, meas = mc
    ntz, ntzd, nobs, npsi, veh, vt, gk, trs, wk, lgood, pre, cmd, ach, sat, sing, ok = lc
    c = x.shape[1]
    for k in range(k0, n):
        _measure(x, z, level, fp, fv, fe, fw, nref, eta, meas)
        rp = refp[k]
        rpsi = refpsi[k]
        for lo in range(0, c, _SPAN):
            _staged_span(meas[0:3], meas[3:6], meas[6:9], meas[9:12], tz, tzd, obs, opsi, rp,
                         rpsi, veh, vt, gk, trs, wk, lgood, pre, ntz, ntzd, nobs, npsi, cmd,
                         ach, sat, sing, ok, lo, min(c, lo + _SPAN))
        for i in range(c):
            if not ok[i]:
                return k, x
        tz, ntz = ntz, tz
        tzd, ntzd = ntzd, tzd
        obs, nobs = nobs, obs
        opsi, npsi = npsi, opsi
        ct = ma[0]
        for i in range(c):  # np.cos(eta[0]) * np.cos(eta[1]): the law's own cosines of the
            # measured attitude, the truth's bits without noise, unless an angle is infinite
            # (the law's pass left zeros there, np.cos gives NaN)
            if math.isinf(eta[0, i]) or math.isinf(eta[1, i]):
                ct[i] = math.cos(eta[0, i]) * math.cos(eta[1, i])
            else:
                ct[i] = trs[0, i] * trs[2, i]
        x, xn = _rest(k, n, check_every, dt, ground_z, after_s, max_step, lag, has_loads, x,
                      xn, wc, eta, cmd, sat, sing, rp, rpsi, ma, crashed, ground_k, div_k)
    return -1, x


def _fly_law_template(k0, n, check_every, dt, ground_z, after_s, max_step, lag, has_loads, x,
                      xn, wc, mc, refp, refpsi, ma, crashed, ground_k, div_k, state, lc):
    """:func:`_fly` for a law whose kernel's ``batch_update`` (``autopilot.control.batch_law``)
    is the global ``_law_update`` of the copy :func:`_law_flight` compiles."""
    z, level, fp, fv, fe, fw, nref, eta, meas = mc
    new, veh, gk, cmd, tz, sat, sing = lc
    for k in range(k0, n):
        _measure(x, z, level, fp, fv, fe, fw, nref, eta, meas)
        rp = refp[k]
        rpsi = refpsi[k]
        if _law_update(meas[0:3], meas[3:6], meas[6:9], meas[9:12], state, rp, rpsi, veh, gk,
                       new, cmd, tz, sat, sing) >= 0:
            return k, x
        state, new = new, state
        ct = ma[0]
        for i in range(x.shape[1]):  # np.cos(eta[0]) * np.cos(eta[1])
            ct[i] = math.cos(eta[0, i]) * math.cos(eta[1, i])
        x, xn = _rest(k, n, check_every, dt, ground_z, after_s, max_step, lag, has_loads, x,
                      xn, wc, eta, cmd, sat, sing, rp, rpsi, ma, crashed, ground_k, div_k)
    return -1, x


#: the template's law update: each compiled copy binds its kernel's (:func:`_law_flight`)
_law_update = None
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


def _cols(a: np.ndarray, lo: int, hi: int) -> np.ndarray:
    return np.ascontiguousarray(a[..., lo:hi])


#: the MetricAccumulator arrays the compiled accumulator updates, in its argument order
_ACC = ("band", "last_out", "e_last", "e_next", "prev_out", "sum_e2", "sum_ax2", "max_e",
        "max_ax", "sum_y2", "max_y", "min_cc", "n_sat", "n_sing")


def _chunk(k0, n, check_every, ctrl, state, world, acc, refp, refpsi, good, lo, hi):
    """Runs lo..hi-1 flown compiled; returns (lo, hi, declined step or -1, x, the metric
    arrays, crashed, ground step, divergence step) for :func:`fly_rest` to store."""
    c = hi - lo
    e = np.empty
    ld, nz = world.loads, world.noise
    lag = -1 if world.c.lag is None else int(world.c.lag)
    wc = (_cols(good, lo, hi), _cols(world.c.kernel, lo, hi), e((4, c)), e((4, c)),
          np.zeros((3, c)), e((3, c)), e((3, c)), _cols(ld.w, lo, hi), _cols(ld.ph, lo, hi),
          _cols(ld.fb, lo, hi), _cols(ld.fa, lo, hi), _cols(ld.mb, lo, hi),
          _cols(ld.ma, lo, hi))
    mc = (np.zeros((12, c)), _cols(nz.level, lo, hi), _cols(nz.fp, lo, hi),
          _cols(nz.fv, lo, hi), _cols(nz.fe, lo, hi), _cols(nz.fw, lo, hi),
          _cols(nz.ref, lo, hi), e((3, c)), e((12, c)))
    accs = tuple(_cols(getattr(acc, k), lo, hi) for k in _ACC)
    crashed = world.crashed[lo:hi].copy()
    ground_k, div_k = np.zeros(c, dtype=np.int64), np.zeros(c, dtype=np.int64)
    head = (k0, n, check_every, world.dt_s, world.ground_z, acc.after_s, acc.max_step, lag,
            bool(ld.active), _cols(world.x, lo, hi), e((15, c)), wc, mc, refp, refpsi,
            (e(c),) + accs, crashed, ground_k, div_k)
    flags = (e(c, dtype=np.bool_), e(c, dtype=np.bool_))  # saturated, singular
    if isinstance(ctrl, BatchController):
        n3 = state.obs_p.shape[0]
        lc = (e(c), e(c), e((n3, c)), e((2, c)), np.ascontiguousarray(ctrl._veh[lo:hi]),
              _cols(ctrl._veh_t, lo, hi), ctrl._gk_pad, e((7, c)), e((law_batch.W_ROWS, c)),
              e(c, dtype=np.bool_), e(c, dtype=np.bool_), e((4, c)), e((4, c)), *flags,
              e(c, dtype=np.bool_))
        declined, x = _fly(*head, _cols(state.t_z_N, lo, hi),
                           _cols(state.t_z_dot_N_s, lo, hi), _cols(state.obs_p, lo, hi),
                           _cols(state.obs_psi, lo, hi), lc)
    else:
        st = _cols(state, lo, hi)
        lc = (np.empty_like(st), np.ascontiguousarray(ctrl._veh[lo:hi]), ctrl._gk, e((4, c)),
              e(c), *flags)
        declined, x = _law_flight(ctrl.kernel)(*head, st, lc)
    return lo, hi, declined, x, accs, crashed, ground_k, div_k


def fly_rest(k0: int, n: int, check_every: int, ctrl: BatchController | KernelBatchLaw,
             state: BatchState | np.ndarray,
             world, acc, refp: np.ndarray, refpsi: np.ndarray, good: np.ndarray,
             reasons: list[str]) -> bool:
    """Fly steps k0..n-1 of ``engine.fly_batch`` compiled (module doc), updating ``world``,
    ``acc`` and ``reasons`` as the per-step loop would; False (nothing changed) when a run's
    update was declined or a call raised: the caller flies the batch by the per-step loop."""
    nr = world.n
    bounds = [(lo, min(nr, lo + CHUNK_RUNS)) for lo in range(0, nr, CHUNK_RUNS)]
    threads = min(numba.get_num_threads(), len(bounds))

    def one(b):
        return _chunk(k0, n, check_every, ctrl, state, world, acc, refp, refpsi, good, *b)

    try:
        if threads > 1:
            with ThreadPoolExecutor(threads) as pool:
                results = list(pool.map(one, bounds))
        else:
            results = [one(b) for b in bounds]
    except (ArithmeticError, ValueError):
        return False
    if any(r[2] >= 0 for r in results):
        return False
    x = np.empty_like(world.x)
    crashed = np.empty_like(world.crashed)
    for lo, hi, _, xc, accs, ch, ground_k, div_k in results:
        x[:, lo:hi] = xc
        crashed[lo:hi] = ch
        for name, a in zip(_ACC, accs, strict=True):
            getattr(acc, name)[..., lo:hi] = a
        dt = world.dt_s
        for j in np.flatnonzero(ground_k):
            reasons[lo + j] = f"hit the ground at t = {int(ground_k[j]) * dt:.3f} s"
        for j in np.flatnonzero(div_k):
            reasons[lo + j] = (f"diverged by t = {int(div_k[j]) * dt:.3f} s: non-finite "
                               "state or collapsed attitude quaternion")
    world.x, world.crashed = x, crashed
    world.k = n - 1
    acc.n_win += sum(1 for k in range(k0, n) if k * acc.dt >= acc.after_s)
    return True
