"""The paper's controller (Eq. 15-46, ERRATA) for N vehicles at once, over a leading batch axis.

:class:`BatchController` is :class:`autopilot.control.controller.Controller` over runs: one
compiled loop that calls, for each run, the scalar controller's own compiled update
(:func:`autopilot.control.controller_kernel.update`: the law Eq. 33 / 45, the singularity guard
and safe command, the exact allocation Eq. 14, chi Eq. 37, the T_z / T_z' integration with
anti-windup and the zero-order-hold observers Eq. 38), so each run gets the bits of
``Controller.update_reference`` (``tests/twins/test_batch_equality.py``). Each run has its own
NOMINAL vehicle (mass, inertia, rotor coefficients); the gains are shared.

Measurements are :class:`glmav.signals.Measurement` whose fields hold ``(N,)`` arrays; the
reference is one :class:`glmav.signals.Reference` of floats shared by every run. The state is a
:class:`BatchState` of arrays. Supported presets: output feedback (Eq. 45-46) with the exact
allocation, paper or extended observer, with or without the yaw observer, tanh or sgn, either
Theta_p bound; :func:`supports` says whether a preset is one of them (otherwise the caller flies
the scalar controller).

The update runs in passes over spans of runs (``passes=True``, the default; see "the update in
passes" below): the scalar update's stages (``controller_kernel``: ``_angles``, ``_errors``,
``_robusts``, ``_law``, ``_inverse_pre``, ``_inverse_angles``, ``_post``), the libm ones in
scalar loops and the arithmetic in loops the compiler vectorises, four runs an instruction; a
run off the common path is flown by the scalar update; ``tests/twins/test_batch_passes.py``
holds the passes to the loop of one scalar update a run (``passes=False``) byte for byte.

The start-up rate check (:func:`autopilot.control.gains.check_rate`) depends on the nominal mass
and inertia; it runs once per distinct (mass, inertia) up to ``rate_checks`` vehicles and then on
the batch's extremes only.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numba import prange

from autopilot.control import controller_kernel
from autopilot.control.allocation import Allocator
from autopilot.control.batch_law import BatchOutput, KernelDeclined
from autopilot.control.controller import det_c_eq35
from autopilot.control.gains import Gains, check_rate
from autopilot.control.observer import ZohObserver
from glmav import jit
from glmav.distinct import per_distinct
from glmav.params import VehicleParams
from glmav.signals import Measurement, Reference


def supports(gains: Gains) -> bool:
    """True when :class:`BatchController` implements this preset (the compiled update's)."""
    return controller_kernel.covers(gains)


class BatchState(NamedTuple):
    """The controller states of N runs: T_z, T_z' (N,), observer (3 n, N) axis-major as in
    ``ControllerState.obs_p``, yaw observer (2, N)."""

    t_z_N: np.ndarray
    t_z_dot_N_s: np.ndarray
    obs_p: np.ndarray
    obs_psi: np.ndarray


def rotation_rows(phi, theta, psi) -> tuple:
    """``glmav.frames.rotation_rows`` over arrays, plus (cos phi, sin phi, cos theta, sin theta)."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    rot = (ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp,
           ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp,
           -st, sf * ct, cf * ct)
    return rot, cf, sf, ct, st


def _update(p, v, eta, w, tz_a, tzd_a, obs, obs_psi, rp, rpsi, veh, gk, new_tz, new_tzd,
            new_obs, new_psi, cmd, ach, sat, sing, ok):
    """``controller_kernel.update`` for every run (columns of the state and measurement
    arrays, rows of ``veh``; the reference, ``rp`` (5, 3) and ``rpsi`` (3,), is shared); writes
    the new state and outputs, and ``ok[i]`` False where the kernel cannot take run i's update
    (the Python one raises). Spread over the numba threads, one :func:`_update_run` call an
    iteration (each touches its own column only)."""
    for i in prange(p.shape[1]):
        _update_run(i, p, v, eta, w, tz_a, tzd_a, obs, obs_psi, rp, rpsi, veh, gk, new_tz,
                    new_tzd, new_obs, new_psi, cmd, ach, sat, sing, ok)


def _update_run(i, p, v, eta, w, tz_a, tzd_a, obs, obs_psi, rp, rpsi, veh, gk, new_tz, new_tzd,
                new_obs, new_psi, cmd, ach, sat, sing, ok):
    """Run ``i`` of :func:`_update` (a serial function: numba's parallel loops take arrays, not
    the tuples the scalar update is written on, and do not analyse its inlined body)."""
    n3 = obs.shape[0]
    refp = controller_kernel.reference_tuples(rp)
    refpsi = (rpsi[0], rpsi[1], rpsi[2])
    # the run's column as tuples (values in registers, as the scalar controller passes them)
    pi, vi = (p[0, i], p[1, i], p[2, i]), (v[0, i], v[1, i], v[2, i])
    ei, wi = (eta[0, i], eta[1, i], eta[2, i]), (w[0, i], w[1, i], w[2, i])
    si = (obs_psi[0, i], obs_psi[1, i])
    if n3 == 12:
        ob = (obs[0, i], obs[1, i], obs[2, i], obs[3, i], obs[4, i], obs[5, i], obs[6, i],
              obs[7, i], obs[8, i], obs[9, i], obs[10, i], obs[11, i])
        res = controller_kernel.update(pi, vi, ei, wi, tz_a[i], tzd_a[i], ob, si, refp,
                                       refpsi, veh[i], gk)
    else:
        ob9 = (obs[0, i], obs[1, i], obs[2, i], obs[3, i], obs[4, i], obs[5, i], obs[6, i],
               obs[7, i], obs[8, i])
        res = controller_kernel.update(pi, vi, ei, wi, tz_a[i], tzd_a[i], ob9, si, refp,
                                       refpsi, veh[i], gk)
    ok[i] = res[0]
    if not res[0]:
        return
    c, s = res[2], res[5]
    cmd[0, i], cmd[1, i], cmd[2, i], cmd[3, i] = c[0], c[1], c[2], c[3]
    ach[0, i] = res[3]
    ach[1, i], ach[2, i], ach[3, i] = res[4][0], res[4][1], res[4][2]
    sat[i] = s[0] or s[1] or s[2] or s[3]
    sing[i] = res[1]
    new_tz[i] = res[6]
    new_tzd[i] = res[7]
    ob = res[8]
    for k in range(n3):
        new_obs[k, i] = ob[k]
    new_psi[0, i] = res[9][0]
    new_psi[1, i] = res[9][1]


_update_run = jit.njit(_update_run)
_update = jit.batch_loop(_update)


# --- the update in passes over the runs, vectorised ---------------------------------------------
#
# controller_kernel.update for every run in seven passes over a span of runs: the libm calls
# (the attitude's sines and cosines and fmod; tanh; the allocation's asin and cos) in scalar
# passes, the arithmetic between them in loops the compiler vectorises (each run's lane does
# the scalar update's operations, in its order: the same bits). A vector pass recomputes the
# arithmetic before it from the inputs and the libm results stored so far (cheaper than storing
# it). Each pass handles the update's common path (regular, exact allocation inside the limits,
# finite); a run off it (declined, singular, saturated, non-finite) is flown again by the
# scalar update (_update_run) in the last pass, so every run gets controller_kernel.update's
# answer.

#: rows of the work array of the passes (per run)
_W_R, _W_RB, _W_V2, _W_AX, _W_EM, _W_CX, _W_CY = 0, 4, 8, 9, 10, 11, 12
W_ROWS = 13


def _col3(a, i):
    return (a[0, i], a[1, i], a[2, i])


def _col21(a, i):
    """Column i of the (21, N) vehicle rows as the tuple controller_kernel takes."""
    return (a[0, i], a[1, i], a[2, i], a[3, i], a[4, i], a[5, i], a[6, i], a[7, i], a[8, i],
            a[9, i], a[10, i], a[11, i], a[12, i], a[13, i], a[14, i], a[15, i], a[16, i],
            a[17, i], a[18, i], a[19, i], a[20, i])


def _obs12(obs, i):
    return (obs[0, i], obs[1, i], obs[2, i], obs[3, i], obs[4, i], obs[5, i], obs[6, i],
            obs[7, i], obs[8, i], obs[9, i], obs[10, i], obs[11, i])


def _obs9(obs, i):
    return (obs[0, i], obs[1, i], obs[2, i], obs[3, i], obs[4, i], obs[5, i], obs[6, i],
            obs[7, i], obs[8, i])


#: the gains row's length with the extended observer (controller_kernel.gains_row: the gains,
#: ad 4 x 4, bd 4 x 2, the yaw observer's ad and bd 2 x 2); the passes take it as a tuple
GAINS_LEN = controller_kernel._NG + 16 + 8 + 4 + 4


def _gains_tuple(gk):
    """The (zero-padded, :data:`GAINS_LEN`) gains row as a tuple: loop-invariant values the
    vectorised loops hold in registers (loads from an array they would repeat every run, not
    knowing the loop's stores leave it alone)."""
    return (gk[0], gk[1], gk[2], gk[3], gk[4], gk[5], gk[6], gk[7], gk[8], gk[9], gk[10],
            gk[11], gk[12], gk[13], gk[14], gk[15], gk[16], gk[17], gk[18], gk[19], gk[20],
            gk[21], gk[22], gk[23], gk[24], gk[25], gk[26], gk[27], gk[28], gk[29], gk[30],
            gk[31], gk[32], gk[33], gk[34], gk[35], gk[36], gk[37], gk[38], gk[39], gk[40],
            gk[41], gk[42], gk[43], gk[44], gk[45], gk[46], gk[47], gk[48], gk[49], gk[50])


def _tr(trs, i):
    return (trs[0, i], trs[1, i], trs[2, i], trs[3, i], trs[4, i], trs[5, i], trs[6, i])


def _errors_of(i, trs, p, v, eta, w, tz_a, ob, refp, refpsi, vt, gk):
    return controller_kernel._errors(_tr(trs, i), _col3(p, i), _col3(v, i), _col3(eta, i),
                                     _col3(w, i), tz_a[i], ob, refp, refpsi, _col21(vt, i), gk)


def _law_of(i, e, trs, w, tz_a, tzd_a, obs_psi, wk, refp, refpsi, vt, gk):
    rb = (wk[_W_RB, i], wk[_W_RB + 1, i], wk[_W_RB + 2, i], wk[_W_RB + 3, i])
    return controller_kernel._law(_tr(trs, i), e, rb, _col3(w, i), tz_a[i], tzd_a[i],
                                  (obs_psi[0, i], obs_psi[1, i]), refp, refpsi, _col21(vt, i),
                                  gk)


def _pass_errors(i, trs, p, v, eta, w, tz_a, ob, refp, refpsi, vt, gk, wk, sing):
    e = _errors_of(i, trs, p, v, eta, w, tz_a, ob, refp, refpsi, vt, gk)
    sing[i] = e[0]
    wk[_W_R, i], wk[_W_R + 1, i], wk[_W_R + 2, i] = e[7]
    wk[_W_R + 3, i] = e[9]


def _pass_inverse(i, trs, p, v, eta, w, tz_a, tzd_a, ob, obs_psi, refp, refpsi, vt, gk, wk,
                  pre):
    e = _errors_of(i, trs, p, v, eta, w, tz_a, ob, refp, refpsi, vt, gk)
    tau = _law_of(i, e, trs, w, tz_a, tzd_a, obs_psi, wk, refp, refpsi, vt, gk)[0]
    r = controller_kernel._inverse_pre(tz_a[i], tau[0], tau[1], tau[2], _col21(vt, i))
    pre[i] = r[0]
    wk[_W_V2, i], wk[_W_AX, i], wk[_W_EM, i] = r[2], r[3], tau[1]


def _pass_post(i, trs, p, v, eta, w, tz_a, tzd_a, ob, obs_psi, refp, refpsi, vt, gk, wk,
               good, new_tz, new_tzd, new_obs, new_psi, cmd, ach, sat, sing, ok):
    veh = _col21(vt, i)
    e = _errors_of(i, trs, p, v, eta, w, tz_a, ob, refp, refpsi, vt, gk)
    lw = _law_of(i, e, trs, w, tz_a, tzd_a, obs_psi, wk, refp, refpsi, vt, gk)
    tau = lw[0]
    tz = tz_a[i]
    r = controller_kernel._inverse_pre(tz, tau[0], tau[1], tau[2], veh)
    w1, w2, dcx, dcy = r[1], r[2], wk[_W_CX, i], wk[_W_CY, i]
    c = (math.sqrt(w1), math.sqrt(w2), dcx, dcy)
    res = controller_kernel._post(_tr(trs, i), e, lw, c, (tz, tau[0], tau[1], tau[2]),
                                  (False, False, False, False), tz, tzd_a[i], ob,
                                  (obs_psi[0, i], obs_psi[1, i]), refp, refpsi, veh, gk)
    cmd[0, i], cmd[1, i], cmd[2, i], cmd[3, i] = c[0], c[1], c[2], c[3]
    ach[0, i], ach[1, i], ach[2, i], ach[3, i] = tz, tau[0], tau[1], tau[2]
    sat[i] = False
    sing[i] = False
    ok[i] = True
    new_tz[i], new_tzd[i] = res[6], res[7]
    o = res[8]
    new_obs[0, i], new_obs[1, i], new_obs[2, i] = o[0], o[1], o[2]
    new_obs[3, i], new_obs[4, i], new_obs[5, i] = o[3], o[4], o[5]
    new_obs[6, i], new_obs[7, i], new_obs[8, i] = o[6], o[7], o[8]
    if len(ob) == 12:  # the extended observer (a constant of the loop's tuple type)
        new_obs[9, i], new_obs[10, i], new_obs[11, i] = o[9], o[10], o[11]
    new_psi[0, i], new_psi[1, i] = res[9][0], res[9][1]
    fin = (c[0] + c[1] + c[2] + c[3] + res[6] + res[7] + o[0] + o[1] + o[2] + o[3] + o[4]
           + o[5] + o[6] + o[7] + o[8] + o[9] + o[10] + o[11] + res[9][0] + res[9][1])
    # off the common path: the exact solution outside the limits, or not finite
    good[i] = good[i] and controller_kernel._in_box(w1, w2, dcx, dcy, veh) and math.isfinite(fin)


def _staged_vector(trs, p, v, eta, w, tz_a, tzd_a, obs, obs_psi, rp, rpsi, vt, gk, wk, good,
                   pre, new_tz, new_tzd, new_obs, new_psi, cmd, ach, sat, sing, ok, lo, hi,
                   stage):
    """Pass ``stage`` (1: errors, 2: law and the allocation's arithmetic, 3: the rest) over
    runs lo..hi-1, a vectorised loop (numba's numpy error model: a division by zero gives the
    IEEE numbers instead of branching out of the loop; such a run is off the common path)."""
    refp = controller_kernel.reference_tuples(rp)
    refpsi = (rpsi[0], rpsi[1], rpsi[2])
    gk = _gains_tuple(gk)
    ulo, uhi = np.uint64(lo), np.uint64(hi)  # unsigned: no negative-index wrap in the loop
    if obs.shape[0] == 12:
        if stage == 1:
            for i in range(ulo, uhi):
                _pass_errors(i, trs, p, v, eta, w, tz_a, _obs12(obs, i), refp, refpsi, vt, gk,
                             wk, sing)
        elif stage == 2:
            for i in range(ulo, uhi):
                _pass_inverse(i, trs, p, v, eta, w, tz_a, tzd_a, _obs12(obs, i), obs_psi, refp,
                              refpsi, vt, gk, wk, pre)
        else:
            for i in range(ulo, uhi):
                _pass_post(i, trs, p, v, eta, w, tz_a, tzd_a, _obs12(obs, i), obs_psi, refp,
                           refpsi, vt, gk, wk, good, new_tz, new_tzd, new_obs, new_psi, cmd,
                           ach, sat, sing, ok)
    else:
        if stage == 1:
            for i in range(ulo, uhi):
                _pass_errors(i, trs, p, v, eta, w, tz_a, _obs9(obs, i), refp, refpsi, vt, gk,
                             wk, sing)
        elif stage == 2:
            for i in range(ulo, uhi):
                _pass_inverse(i, trs, p, v, eta, w, tz_a, tzd_a, _obs9(obs, i), obs_psi, refp,
                              refpsi, vt, gk, wk, pre)
        else:
            for i in range(ulo, uhi):
                _pass_post(i, trs, p, v, eta, w, tz_a, tzd_a, _obs9(obs, i), obs_psi, refp,
                           refpsi, vt, gk, wk, good, new_tz, new_tzd, new_obs, new_psi, cmd,
                           ach, sat, sing, ok)


def _staged_span(p, v, eta, w, tz_a, tzd_a, obs, obs_psi, rp, rpsi, veh, vt, gk, trs, wk, good,
                 pre, new_tz, new_tzd, new_obs, new_psi, cmd, ach, sat, sing, ok, lo, hi):
    """Runs lo..hi-1 of :func:`_update_staged`: the seven passes."""
    args = (trs, p, v, eta, w, tz_a, tzd_a, obs, obs_psi, rp, rpsi, vt, gk, wk, good, pre,
            new_tz, new_tzd, new_obs, new_psi, cmd, ach, sat, sing, ok, lo, hi)
    for i in range(lo, hi):  # libm: the attitude's sines and cosines, fmod
        a_ok, tr = controller_kernel._angles((eta[0, i], eta[1, i], eta[2, i]), rpsi[0])
        good[i] = a_ok
        for j in range(7):
            trs[j, i] = tr[j]
    _staged_vector(*args, 1)
    use_tanh = gk[16] != 0.0
    eps, epspsi = gk[8], gk[9]
    for i in range(lo, hi):  # libm: tanh (or sgn)
        good[i] = good[i] and not sing[i]
        for j in range(3):
            wk[_W_RB + j, i] = controller_kernel._robust(wk[_W_R + j, i], eps, use_tanh)
        wk[_W_RB + 3, i] = controller_kernel._robust(wk[_W_R + 3, i], epspsi, use_tanh)
    _staged_vector(*args, 2)
    for i in range(lo, hi):  # libm: the allocation's asin and cos
        good[i] = good[i] and pre[i]
        if good[i]:
            a_ok, cx, cy = controller_kernel._inverse_angles(wk[_W_V2, i], wk[_W_AX, i],
                                                             wk[_W_EM, i], _col21(vt, i))
            good[i] = a_ok
            wk[_W_CX, i], wk[_W_CY, i] = cx, cy
        else:
            wk[_W_CX, i], wk[_W_CY, i] = 0.0, 0.0
    _staged_vector(*args, 3)
    for i in range(lo, hi):  # the runs off the common path: the scalar update
        if not good[i]:
            _update_run(i, p, v, eta, w, tz_a, tzd_a, obs, obs_psi, rp, rpsi, veh, gk, new_tz,
                        new_tzd, new_obs, new_psi, cmd, ach, sat, sing, ok)


#: runs a thread's span of :func:`_update_staged` takes at a time
SPAN = 256


def _update_staged(p, v, eta, w, tz_a, tzd_a, obs, obs_psi, rp, rpsi, veh, vt, gk, trs, wk,
                   good, pre, new_tz, new_tzd, new_obs, new_psi, cmd, ach, sat, sing, ok):
    """:func:`_update` in passes (see above), spans of :data:`SPAN` runs over the threads;
    ``vt`` the vehicle rows as columns (21, N), ``gk`` the gains row zero-padded to
    :data:`GAINS_LEN`, ``trs`` (7, N), ``wk`` (W_ROWS, N), ``good`` and ``pre`` (N,) work
    arrays."""
    n = p.shape[1]
    for c in prange((n + SPAN - 1) // SPAN):
        lo = c * SPAN
        _staged_span(p, v, eta, w, tz_a, tzd_a, obs, obs_psi, rp, rpsi, veh, vt, gk, trs, wk,
                     good, pre, new_tz, new_tzd, new_obs, new_psi, cmd, ach, sat, sing, ok, lo,
                     min(n, lo + SPAN))


_col3 = jit.njit(_col3, inline="always")
_col21 = jit.njit(_col21, inline="always")
_obs12 = jit.njit(_obs12, inline="always")
_obs9 = jit.njit(_obs9, inline="always")
_tr = jit.njit(_tr, inline="always")
_gains_tuple = jit.njit(_gains_tuple, inline="always")
_errors_of = jit.njit(_errors_of, inline="always")
_law_of = jit.njit(_law_of, inline="always")
_pass_errors = jit.njit(_pass_errors, inline="always")
_pass_inverse = jit.njit(_pass_inverse, inline="always")
_pass_post = jit.njit(_pass_post, inline="always")
_staged_vector = jit.njit(_staged_vector, error_model="numpy")
_staged_span = jit.njit(_staged_span)
_update_staged = jit.batch_loop(_update_staged)


def vehicle_row_of(v: VehicleParams) -> np.ndarray:
    """The compiled update's constants of nominal vehicle ``v`` (``controller_kernel.vehicle_row``
    as the scalar Controller has them)."""
    return controller_kernel.vehicle_row(
        Allocator(v, "exact"), v.mass_kg, v.gravity_m_s2, (v.jxx_kg_m2, v.jyy_kg_m2, v.jzz_kg_m2),
        abs(det_c_eq35(v.weight_N, 0.0, 0.0, v.mass_kg, v.jxx_kg_m2, v.jyy_kg_m2, v.jzz_kg_m2)))


@functools.lru_cache(maxsize=32)
def _zoh_observer(gains: tuple, dt: float, chi_row: int, axes: int) -> ZohObserver:
    """``ZohObserver(gains, dt, chi_row, axes)``, made once per distinct arguments (its matrix
    exponentials cost ~5 ms; the observer is read only)."""
    return ZohObserver(gains, dt, chi_row=chi_row, axes=axes)


_RATES_CHECKED: set = set()


def _rate_checked(v: VehicleParams, gains: Gains, rate: float) -> None:
    """``check_rate(v, gains, rate)`` (it raises for an unstable rate), skipped for a (mass,
    gravity, inertia, gains, rate) that passed it before in this process (``check_rate`` is
    a pure function of them: the linearisation at hover)."""
    key = (v.mass_kg, v.gravity_m_s2, v.jxx_kg_m2, v.jyy_kg_m2, v.jzz_kg_m2, gains, rate)
    try:
        if key in _RATES_CHECKED:
            return
    except TypeError:  # unhashable gains (a hand-built preset): checked every time
        check_rate(v, gains, rate)
        return
    check_rate(v, gains, rate)
    if len(_RATES_CHECKED) >= 256:
        _RATES_CHECKED.clear()
    _RATES_CHECKED.add(key)


class BatchController:
    """N copies of the paper's discrete controller (see module doc)."""

    def __init__(self, vehicles: Sequence[VehicleParams], gains: Gains,
                 rate_hz: float | None = None, rate_checks: int = 8, name: str = "paper",
                 passes: bool = True) -> None:
        if not supports(gains):
            raise ValueError("BatchController: output feedback with exact allocation only")
        self.name = name
        rate = gains.rate_hz if rate_hz is None else float(rate_hz)
        self._check_rates(vehicles, gains, rate, rate_checks)
        self.gains, self.rate_hz, self.dt = gains, rate, 1.0 / rate
        g = gains

        def arr(name: str) -> np.ndarray:
            return np.array([getattr(v, name) for v in vehicles], dtype=float)

        self.n_runs = len(vehicles)
        self._m, self._g = arr("mass_kg"), arr("gravity_m_s2")
        self._n = 4 if g.extended else 3
        hs = (g.h1_per_s, g.h2_per_s2, g.h3_per_s3) + ((g.h4_per_s4,) if g.extended else ())
        self.observer = _zoh_observer(hs, self.dt, 2, 3)
        self.yaw_observer = (_zoh_observer((g.lpsi1_per_s, g.lpsi2_per_s2), self.dt, 0, 1)
                             if g.yaw_observer else None)
        # the compiled update's constants: each vehicle's as the scalar Controller has them (one
        # row of controller_kernel.vehicle_row per distinct vehicle, the campaigns' runs share
        # their nominal one), the gains and observer matrices once
        self._veh = np.array(per_distinct(vehicles, vehicle_row_of))  # (N, 21)
        # the update in vectorised passes (module doc; False: one scalar update a run) and
        # its vehicle rows as columns
        self.passes = passes
        self._veh_t = np.ascontiguousarray(self._veh.T)
        self._gk = controller_kernel.gains_row(g, self.dt, self.observer, self.yaw_observer)
        self._gk_pad = np.zeros(max(GAINS_LEN, self._gk.size))
        self._gk_pad[:self._gk.size] = self._gk

    @staticmethod
    def _check_rates(vehicles, gains, rate, limit) -> None:
        """``check_rate`` of the distinct (mass, inertia) (module doc); a vehicle, gains and
        rate checked before pass without the linearisation again (:func:`_rate_checked`)."""
        keys = {}
        for v in vehicles:
            keys.setdefault((v.mass_kg, v.jxx_kg_m2, v.jyy_kg_m2, v.jzz_kg_m2), v)
        vs = list(keys.values())
        if len(vs) > limit:
            ms = np.array([k[0] for k in keys])
            js = np.array([min(k[1], k[2]) for k in keys])
            pick = {int(np.argmin(ms)), int(np.argmax(ms)), int(np.argmin(js)),
                    int(np.argmax(js))}
            vs = [vs[i] for i in sorted(pick)]
        for v in vs:
            _rate_checked(v, gains, rate)

    # -- helpers -----------------------------------------------------------------------------

    def _tracking(self, p, v, tz, tzd, rot, w, ref_p):
        """``tracking_errors_eq15_18``: (d0, d1, d2, d3), each a 3-tuple of (N,) arrays."""
        pd0, pd1, pd2, pd3 = ref_p[0], ref_p[1], ref_p[2], ref_p[3]
        wx, wy = w[0], w[1]
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot
        m = self._m
        k = tz / m
        kd = tzd / m
        d0 = (p[0] - pd0[0], p[1] - pd0[1], p[2] - pd0[2])
        d1 = (v[0] - pd1[0], v[1] - pd1[1], v[2] - pd1[2])
        d2 = (k * r02 - pd2[0], k * r12 - pd2[1], k * r22 + self._g - pd2[2])
        d3 = (kd * r02 + k * (r00 * wy - r01 * wx) - pd3[0],
              kd * r12 + k * (r10 * wy - r11 * wx) - pd3[1],
              kd * r22 + k * (r20 * wy - r21 * wx) - pd3[2])
        return d0, d1, d2, d3

    def _model_observer(self, tz, tzd, meas: Measurement, ref: Reference, rot, cf, sf, ct):
        """Observer states consistent with the model (``Controller._model_observer_state``)."""
        _, d1, d2, d3 = self._tracking(meas.p_ned_m, meas.v_ned_m_s, tz, tzd, rot,
                                       meas.omega_frd_rad_s, ref.p)
        rows = []
        zero = np.zeros(self.n_runs)
        for i in range(3):
            rows += [d1[i], d2[i], d3[i]] + ([zero] if self._n == 4 else [])
        w = meas.omega_frd_rad_s
        dpsi1 = (sf * w[1] + cf * w[2]) / ct - ref.psi[1]
        return np.array(rows), np.array([dpsi1, zero])

    def initial_state(self, meas: Measurement, ref: Reference) -> BatchState:
        """T_z = -m g, T_z' = 0, observers at the model's values (``Controller.initial_state``)."""
        tz = -self._m * self._g
        tzd = np.zeros(self.n_runs)
        rot, cf, sf, ct, _ = rotation_rows(*meas.eta_rad)
        obs_p, obs_psi = self._model_observer(tz, tzd, meas, ref, rot, cf, sf, ct)
        return BatchState(tz, tzd, obs_p, obs_psi)

    # -- one discrete step -------------------------------------------------------------------

    def update(self, state: BatchState, meas: Measurement, ref: Reference
               ) -> tuple[BatchState, BatchOutput]:
        """``Controller.update`` for every run (law, guard, allocation, chi, integration).
        Runs whose guard trips may produce inf/nan in the unused law branch: ignored."""
        nr = self.n_runs
        obs_p = np.ascontiguousarray(state.obs_p)
        new_tz, new_tzd = np.empty(nr), np.empty(nr)
        new_obs, new_psi = np.empty_like(obs_p), np.empty((2, nr))
        cmd, ach = np.empty((4, nr)), np.empty((4, nr))
        sat, sing = np.empty(nr, dtype=np.bool_), np.empty(nr, dtype=np.bool_)
        ok = np.empty(nr, dtype=np.bool_)
        rows = np.ascontiguousarray  # no copy of the (3, N) rows a BatchWorld measures
        args = (rows(meas.p_ned_m, dtype=np.float64), rows(meas.v_ned_m_s, dtype=np.float64),
                rows(meas.eta_rad, dtype=np.float64), rows(meas.omega_frd_rad_s, dtype=np.float64),
                np.ascontiguousarray(state.t_z_N, dtype=float),
                np.ascontiguousarray(state.t_z_dot_N_s, dtype=float), obs_p,
                np.ascontiguousarray(state.obs_psi),
                np.array(ref.p, dtype=np.float64), np.array(ref.psi, dtype=np.float64),
                self._veh)
        outs = (new_tz, new_tzd, new_obs, new_psi, cmd, ach, sat, sing, ok)
        if self.passes:
            work = (np.empty((7, nr)), np.empty((W_ROWS, nr)), np.empty(nr, dtype=np.bool_),
                    np.empty(nr, dtype=np.bool_))
            _update_staged(*args, self._veh_t, self._gk_pad, *work, *outs)
        else:
            _update(*args, self._gk, *outs)
        if not ok.all():
            raise KernelDeclined(self.name, int(np.argmin(ok)))
        return (BatchState(new_tz, new_tzd, new_obs, new_psi),
                BatchOutput(cmd, ach[0], sat, sing))
