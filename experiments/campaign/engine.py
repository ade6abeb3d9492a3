"""Fly many runs: the batched closed loop (sitl.batch + autopilot.control.batch) and the scalar
closed loop the processes use (sitl.runtime.SimCore + the control law), with the per-run metrics
of ``glmav-paper`` accumulated as the flight goes (no trajectories kept unless asked).

A run is a :class:`RunInput`: the scenario the simulator flies (its seed, initial state, loads,
wind, noise), the TRUE vehicle, the NOMINAL vehicle the controller is designed on. Every run of
one :func:`fly` call shares the controller and the reference trajectory.

- :func:`fly_batch`: one loop over time, every run a column. Used for the laws with a batched
  form (``autopilot.control.registry.build_batch``: the paper law's presets and every law whose
  update is compiled per vehicle, ``autopilot.control.batch_law``: all the built-in ones).
- :func:`fly_scalar_one`: the in-process closed loop of ``experiments.closed_loop`` (SimCore +
  AutopilotCore, the two processes' cores, joined directly without wire quantisation), with any
  law of ``autopilot.control.registry``; metrics by ``experiments.closed_loop.record_metrics``
  (``gcs_tools.logs.metrics.tracking_metrics``, the one definition) on the record.
- :func:`fly`: the batched loop when it can, the scalar loop per run otherwise.

:class:`MetricAccumulator` computes ``gcs_tools.logs.metrics.tracking_metrics`` (plus
``singular_fraction``) from running sums, maxima and the last band exit; it agrees with the
record-based definition to round-off (``tests/twins/test_batch_equality.py``).

Failure semantics of the batched loop: a run that touches the ground plane is frozen and flagged
``crashed``; a run whose guard trips keeps flying the safe command (the scalar flight logic would
switch to LAND): ``singular_fraction > 0`` marks both as failed in the campaign's criteria.

A flight that diverges or raises is that run's failure, never the campaign's, on either engine:
the run is ``crashed`` with a one-line reason (:func:`crash_reason`: "hit the ground at t = ..",
"diverged at t = ..: ..", "raised at t = ..: ..") and the other runs fly on. The batched loop
checks every :data:`DIVERGENCE_CHECK_STEPS` steps for a run whose state is no longer finite (or
whose attitude quaternion collapsed) and freezes it at its last finite state; a batch in which
some run's step raises is flown again run by run, so that only that run fails. The scalar loop
stops a run at its first non-finite state and classifies what its flight raised
(``glmav.frames.DegenerateQuaternion``: the attitude diverged). A law that breaks the contract
(:class:`autopilot.control.contract.ContractError`) is not a flight failure: it propagates.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import prange

from autopilot.control import registry
from autopilot.control.batch_law import KernelDeclined, NoBatchForm
from autopilot.control.contract import ContractError
from autopilot.navigation.flight_plan import FlightPlan, plan_trajectory
from experiments.closed_loop import FlightRecord, make_cores, record_metrics
from experiments.closed_loop import fly as fly_closed_loop
from gcs_tools.logs.metrics import SETTLING_BAND
from glmav import jit
from glmav.frames import DegenerateQuaternion
from glmav.params import VehicleParams
from glmav.signals import Reference
from sitl.batch import BatchUnsupported, BatchWorld
from sitl.scenario import Scenario

METRIC_KEYS = ("settling_time_5pct_s", "rms_position_error_m", "max_position_error_m",
               "rms_error_x_m", "max_error_x_m", "rms_error_y_m", "max_error_y_m",
               "rms_error_z_m", "max_error_z_m", "rms_yaw_error_rad", "max_yaw_error_rad",
               "max_tilt_rad", "saturation_fraction", "singular_fraction")


@dataclass(frozen=True)
class RunInput:
    """One run: the world it flies in, the autopilot's flight plan and the two vehicle files."""

    scenario: Scenario
    plan: FlightPlan
    vehicle_true: VehicleParams
    vehicle_nominal: VehicleParams


def batch_selection(name: str | registry.Selection, vehicle: VehicleParams
                    ) -> registry.Selection | None:
    """The law ``name`` (a registry name or a :class:`autopilot.control.registry.Selection`)
    when the batched loop can fly it (it has a batched form on ``vehicle``), else None."""
    sel = registry.select(name) if isinstance(name, str) else name
    try:
        sel.build_batch([vehicle])
    except NoBatchForm:
        return None
    return sel


# --- metrics, accumulated -------------------------------------------------------------------


def _accumulate(p, k, window, p_d, psi, psi_d, cos_tilt, saturated, singular, max_step, band,
                last_out, e_last, e_next, prev_out, sum_e2, sum_ax2, max_e, max_ax, sum_y2,
                max_y, min_cc, n_sat, n_sing):
    """:meth:`MetricAccumulator.update_reference` for every run (column), its numpy
    operations written per run in their order (np.maximum, np.fmax, np.fmin, np.clip and
    np.mod spelt out with their NaN rules), so the same bits
    (tests/experiments/test_campaign_metrics.py)."""
    for i in prange(p.shape[1]):
        e0, e1, e2 = p[0, i] - p_d[0], p[1, i] - p_d[1], p[2, i] - p_d[2]
        en = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        if k == 0:  # SETTLING_BAND * np.maximum(en, max_step): NaN wins
            band[i] = SETTLING_BAND * (en if (en >= max_step or en != en) else max_step)
        if prev_out[i]:
            e_next[i] = en
        out = not en <= band[i]
        if out:
            last_out[i] = k
            e_last[i] = en
        prev_out[i] = out
        if window:
            sum_e2[i] += en * en
            sum_ax2[0, i] += e0 * e0
            sum_ax2[1, i] += e1 * e1
            sum_ax2[2, i] += e2 * e2
            max_e[i] = np.fmax(max_e[i], en)
            max_ax[0, i] = np.fmax(max_ax[0, i], abs(e0))
            max_ax[1, i] = np.fmax(max_ax[1, i], abs(e1))
            max_ax[2, i] = np.fmax(max_ax[2, i], abs(e2))
            ye = np.pi - np.mod(np.pi - (psi[i] - psi_d), 2.0 * np.pi)
            sum_y2[i] += ye * ye
            max_y[i] = np.fmax(max_y[i], abs(ye))
        c = cos_tilt[i]
        if c < -1.0:  # np.clip: NaN stays NaN
            c = -1.0
        elif c > 1.0:
            c = 1.0
        min_cc[i] = np.fmin(min_cc[i], c)
        n_sat[i] += saturated[i]
        n_sing[i] += singular[i]


_accumulate = jit.batch_loop(_accumulate)


class MetricAccumulator:
    """``tracking_metrics`` of N runs from one sample per step (module doc)."""

    def __init__(self, n_runs: int, n_steps: int, dt: float, ref_p0: np.ndarray,
                 after_s: float = 10.0) -> None:
        self.n, self.steps, self.dt, self.after_s = n_runs, n_steps, dt, after_s
        self.max_step = float(np.max(np.linalg.norm(np.diff(ref_p0, axis=0), axis=1))) \
            if n_steps > 1 else 0.0
        z = np.zeros
        self.band = z(n_runs)
        self.last_out = np.full(n_runs, -1, dtype=np.int64)
        self.e_last, self.e_next = z(n_runs), z(n_runs)
        self.prev_out = z(n_runs, dtype=bool)
        self.sum_e2, self.sum_ax2 = z(n_runs), z((3, n_runs))
        self.max_e, self.max_ax = np.full(n_runs, -np.inf), z((3, n_runs))
        self.sum_y2, self.max_y = z(n_runs), z(n_runs)
        self.min_cc = np.full(n_runs, np.inf)
        self.n_sat, self.n_sing = z(n_runs), z(n_runs)
        self.n_win = 0

    def update(self, k: int, p: np.ndarray, p_d, psi: np.ndarray, psi_d: float,
               cos_tilt: np.ndarray, saturated: np.ndarray, singular: np.ndarray) -> None:
        """Sample k: true position p (3, N), reference p_d (3,), yaw psi (N,) and psi_d,
        cos(phi) cos(theta) (N,), the allocation's and the guard's flags (N,). One compiled
        loop over the runs (:func:`_accumulate`), the numbers of :meth:`update_reference`."""
        window = k * self.dt >= self.after_s
        if window:
            self.n_win += 1
        _accumulate(np.ascontiguousarray(p), k, window, np.asarray(p_d, dtype=np.float64),
                    np.ascontiguousarray(psi), float(psi_d), np.ascontiguousarray(cos_tilt),
                    saturated, singular, self.max_step, self.band, self.last_out,
                    self.e_last, self.e_next, self.prev_out, self.sum_e2, self.sum_ax2,
                    self.max_e, self.max_ax, self.sum_y2, self.max_y, self.min_cc, self.n_sat,
                    self.n_sing)

    def update_reference(self, k: int, p: np.ndarray, p_d, psi: np.ndarray, psi_d: float,
                         cos_tilt: np.ndarray, saturated: np.ndarray, singular: np.ndarray
                         ) -> None:
        """:meth:`update` in numpy over the runs (the reference of its compiled loop)."""
        e = p - np.asarray(p_d, dtype=float)[:, None]
        en = np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        if k == 0:
            self.band = SETTLING_BAND * np.maximum(en, self.max_step)
        self.e_next = np.where(self.prev_out, en, self.e_next)
        out = ~(en <= self.band)
        self.last_out = np.where(out, k, self.last_out)
        self.e_last = np.where(out, en, self.e_last)
        self.prev_out = out
        if k * self.dt >= self.after_s:
            self.n_win += 1
            self.sum_e2 += en * en
            self.sum_ax2 += e * e
            np.fmax(self.max_e, en, out=self.max_e)
            np.fmax(self.max_ax, np.abs(e), out=self.max_ax)
            ye = np.pi - np.mod(np.pi - (psi - psi_d), 2.0 * np.pi)
            self.sum_y2 += ye * ye
            np.fmax(self.max_y, np.abs(ye), out=self.max_y)
        np.fmin(self.min_cc, np.clip(cos_tilt, -1.0, 1.0), out=self.min_cc)
        self.n_sat += saturated
        self.n_sing += singular

    def result(self) -> dict[str, np.ndarray]:
        """Metric name -> (N,) values (``tracking_metrics`` keys plus ``singular_fraction``)."""
        n, dt = self.steps, self.dt
        ts = np.zeros(self.n)
        k = self.last_out
        e0, e1 = self.e_last, self.e_next
        with np.errstate(divide="ignore", invalid="ignore"):
            frac = np.where(np.isfinite(e0) & (e0 != e1), (e0 - self.band) / (e0 - e1), 1.0)
        t_k = k * dt
        ts = np.where(k < 0, 0.0, np.where(k == n - 1, np.nan,
                                           t_k + frac * ((k + 1) * dt - t_k)))
        ts = np.where(self.band > 0.0, ts, 0.0)
        w = self.n_win
        nan = np.full(self.n, np.nan)
        out = {"settling_time_5pct_s": ts,
               "rms_position_error_m": np.sqrt(self.sum_e2 / w) if w else nan,
               "max_position_error_m": self.max_e if w else nan}
        for i, ax in enumerate("xyz"):
            out[f"rms_error_{ax}_m"] = np.sqrt(self.sum_ax2[i] / w) if w else nan
            out[f"max_error_{ax}_m"] = self.max_ax[i].copy() if w else nan
        out["rms_yaw_error_rad"] = np.sqrt(self.sum_y2 / w) if w else nan
        out["max_yaw_error_rad"] = self.max_y.copy() if w else nan
        out["max_tilt_rad"] = np.arccos(self.min_cc)
        out["saturation_fraction"] = self.n_sat / n
        out["singular_fraction"] = self.n_sing / n
        return out


# --- the batched loop -------------------------------------------------------------------------


@dataclass
class FlightResult:
    """Metrics (name -> (N,) array), crash flags, and the trajectories when recorded:
    ``record`` (steps, 13, N) = [p, v, eta, command] like
    ``experiments.closed_loop.FlightRecord.state_matrix``."""

    metrics: dict[str, np.ndarray]
    crashed: np.ndarray
    record: np.ndarray | None = None
    reasons: list[str] | None = None  # per run: why it crashed ("" if it did not)


#: the batched loop looks for diverged runs every this many steps (module doc)
DIVERGENCE_CHECK_STEPS = 20


class FlightRaised(RuntimeError):
    """A batched flight raised at ``t_s`` (the original exception is ``__cause__``)."""

    def __init__(self, t_s: float, exc: BaseException) -> None:
        super().__init__(f"at t = {t_s:.3f} s: {type(exc).__name__}: {exc}")
        self.t_s, self.exc = t_s, exc


def crash_reason(exc: BaseException, t_s: float) -> str:
    """One line: why a flight that raised ``exc`` at ``t_s`` failed (module doc)."""
    msg = " ".join(str(exc).split()) or type(exc).__name__
    if isinstance(exc, DegenerateQuaternion):
        return f"diverged at t = {t_s:.3f} s: {msg}"
    if isinstance(exc, (FloatingPointError, OverflowError, ZeroDivisionError)):
        return f"diverged at t = {t_s:.3f} s: {type(exc).__name__}: {msg}"
    return f"raised at t = {t_s:.3f} s: {type(exc).__name__}: {msg}"


def _diverged_columns(x: np.ndarray) -> np.ndarray:
    """(N,) runs whose state (15, N) is not finite or whose quaternion has collapsed."""
    with np.errstate(invalid="ignore", over="ignore"):
        qn = x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9]
        return ~(np.isfinite(x).all(axis=0) & (qn > 1e-12))


def reference_table(plan: FlightPlan, n_steps: int, dt: float) -> list[Reference]:
    """The shared reference at every step, t_k = k dt (what the flight logic samples)."""
    traj = plan_trajectory(plan)
    return [traj.sample(k * dt) for k in range(n_steps)]


def _same_reference(runs: Sequence[RunInput]) -> None:
    r0 = runs[0].plan.reference
    if not runs[0].plan.airborne_start:
        raise BatchUnsupported("the flight plan does not start airborne")
    if any(r.plan.reference != r0 or not r.plan.airborne_start for r in runs):
        raise BatchUnsupported("runs differ in their reference trajectory")


def n_steps_of(duration_s: float, dt: float) -> int:
    """Samples of a flight of ``duration_s`` (``experiments.closed_loop.fly``: one per step,
    both ends)."""
    return int(round(duration_s / dt)) + 1


def fly_batch(runs: Sequence[RunInput], law: str | registry.Selection, duration_s: float, *,
              after_s: float = 10.0, record: bool = False,
              refs: Sequence[Reference] | None = None) -> FlightResult:
    """Fly every run in one batched loop with the law ``law`` (a registry name or a
    Selection); raises BatchUnsupported when it cannot (NoBatchForm, one of them, for a law
    without a batched form)."""
    _same_reference(runs)
    sel = registry.select(law) if isinstance(law, str) else law
    try:
        ctrl = sel.build_batch([r.vehicle_nominal for r in runs])
    except NoBatchForm as exc:
        raise BatchUnsupported(str(exc)) from None
    dt = ctrl.dt
    n = n_steps_of(duration_s, dt)
    world = BatchWorld([r.scenario for r in runs], [r.vehicle_true for r in runs], dt_s=dt)
    if refs is None:
        refs = reference_table(runs[0].plan, n, dt)
    p0 = np.array([refs[k].p[0] for k in range(n)])
    acc = MetricAccumulator(len(runs), n, dt, p0, after_s)
    rec = np.empty((n, 13, len(runs))) if record else None
    reasons = [""] * len(runs)
    good = world.x.copy()  # the last state checked finite
    n_crashed = 0
    state = None
    k = 0
    try:
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            for k in range(n):
                eta, meas = world.sense()
                ref = refs[k]
                if state is None:
                    state = ctrl.initial_state(meas, ref)
                state, out = ctrl.update(state, meas, ref)
                x = world.x
                acc.update(k, x[0:3], ref.p[0], eta[2], ref.psi[0],
                           np.cos(eta[0]) * np.cos(eta[1]), out.saturated, out.singular)
                if rec is not None:
                    rec[k, 0:6] = x[0:6]
                    rec[k, 6:9] = eta
                    rec[k, 9:13] = out.command
                if k + 1 < n:
                    world.step(out.command)
                if np.count_nonzero(world.crashed) != n_crashed:
                    for i in np.flatnonzero(world.crashed):
                        if not reasons[i]:
                            reasons[i] = f"hit the ground at t = {(k + 1) * dt:.3f} s"
                    n_crashed = int(np.count_nonzero(world.crashed))
                if (k + 1) % DIVERGENCE_CHECK_STEPS == 0 or k + 1 == n:
                    bad = _diverged_columns(world.x) & ~world.crashed
                    if bad.any():
                        for i in np.flatnonzero(bad):
                            reasons[i] = (f"diverged by t = {(k + 1) * dt:.3f} s: non-finite "
                                          "state or collapsed attitude quaternion")
                        world.x[:, bad] = good[:, bad]  # frozen at its last finite state
                        world.crashed |= bad
                        n_crashed = int(np.count_nonzero(world.crashed))
                    good = world.x.copy()
    except Exception as exc:
        raise FlightRaised(k * dt, exc) from exc
    return FlightResult(acc.result(), world.crashed.copy(), rec, reasons)


# --- the scalar loop --------------------------------------------------------------------------


def _nonfinite_state(sim, ap) -> bool:
    """The scalar loop's stop rule: the true state is no longer finite (diverged)."""
    return not math.isfinite(sum(sim.x))


def fly_scalar_one(run: RunInput, controller: str, duration_s: float, *, after_s: float = 10.0
                   ) -> tuple[dict[str, float], bool, FlightRecord]:
    """One run through the in-process closed loop (``experiments.closed_loop``, no wire) with
    the registry's law ``controller`` on the run's nominal vehicle: (metrics, crashed, record).
    A flight that raises raises (:func:`fly_scalar_run` makes it the run's failure)."""
    m, crashed, rec, _ = _fly_scalar(run, controller, duration_s, after_s)
    return m, crashed, rec


def _fly_scalar(run: RunInput, controller: str, duration_s: float, after_s: float
                ) -> tuple[dict[str, float], bool, FlightRecord, str]:
    law = registry.select(controller).build(run.vehicle_nominal)
    sim, ap = make_cores(run.scenario, run.plan, law, run.vehicle_true, run.vehicle_nominal)
    try:
        rec = fly_closed_loop(sim, ap, duration_s, stop=_nonfinite_state)
    except ContractError:
        raise
    except Exception as exc:
        raise FlightRaised(sim.t_s, exc) from exc
    with np.errstate(invalid="ignore", over="ignore"):
        m = record_metrics(rec, after_s=after_s)
    ground = np.flatnonzero(rec.p[:, 2] >= 0.0)
    reason = ""
    if not np.isfinite(rec.x[-1]).all():
        reason = f"diverged at t = {rec.t[-1]:.3f} s: non-finite state"
    elif ground.size:
        reason = f"hit the ground at t = {rec.t[ground[0]]:.3f} s"
    return {k: float(m[k]) for k in METRIC_KEYS}, bool(reason), rec, reason


def fly_scalar_run(run: RunInput, controller: str, duration_s: float, *, after_s: float = 10.0
                   ) -> tuple[dict[str, float], bool, str]:
    """:func:`fly_scalar_one` as a campaign flies it: (metrics, crashed, reason); a flight that
    diverges or raises is crashed with its reason and NaN metrics where none exist."""
    try:
        m, crashed, _, reason = _fly_scalar(run, controller, duration_s, after_s)
    except FlightRaised as exc:
        return ({k: math.nan for k in METRIC_KEYS}, True,
                crash_reason(exc.exc, exc.t_s))
    return m, crashed, reason


def _batch_run_by_run(runs: Sequence[RunInput], sel: registry.Selection, duration_s: float,
                      after_s: float) -> FlightResult:
    """Every run as a batch of one: a run whose flight raises is crashed with its reason (where
    the compiled kernel declined a step, KernelDeclined, the scalar loop flies the run: its
    reference raises the reason)."""
    ms = {k: np.full(len(runs), np.nan) for k in METRIC_KEYS}
    crashed = np.zeros(len(runs), dtype=bool)
    reasons = [""] * len(runs)
    for i, run in enumerate(runs):
        try:
            r = fly_batch([run], sel, duration_s, after_s=after_s)
        except FlightRaised as exc:
            if isinstance(exc.exc, KernelDeclined):
                m, crashed[i], reasons[i] = fly_scalar_run(run, sel.name, duration_s,
                                                           after_s=after_s)
                for k in METRIC_KEYS:
                    ms[k][i] = m[k]
                continue
            crashed[i], reasons[i] = True, crash_reason(exc.exc, exc.t_s)
            continue
        for k in METRIC_KEYS:
            ms[k][i] = r.metrics[k][0]
        crashed[i], reasons[i] = r.crashed[0], r.reasons[0]
    return FlightResult(ms, crashed, None, reasons)


def fly(runs: Sequence[RunInput], controller: str, duration_s: float, *,
        after_s: float = 10.0) -> tuple[dict[str, np.ndarray], np.ndarray, str, list[str]]:
    """Metrics of every run: (metric -> (N,) array, crashed (N,), engine "batch"|"scalar",
    reasons (N,): why each crashed run did, "" for the others)."""
    sel = batch_selection(controller, runs[0].vehicle_nominal) if runs else None
    if sel is not None:
        try:
            res = fly_batch(runs, sel, duration_s, after_s=after_s)
        except BatchUnsupported:
            pass
        except FlightRaised as exc:
            if isinstance(exc.exc, ContractError):
                raise exc.exc from None
            res = _batch_run_by_run(runs, sel, duration_s, after_s)
            return res.metrics, res.crashed, "batch", res.reasons
        else:
            return res.metrics, res.crashed, "batch", res.reasons
    ms = {k: np.empty(len(runs)) for k in METRIC_KEYS}
    crashed = np.zeros(len(runs), dtype=bool)
    reasons = [""] * len(runs)
    for i, run in enumerate(runs):
        m, crashed[i], reasons[i] = fly_scalar_run(run, controller, duration_s, after_s=after_s)
        for k in METRIC_KEYS:
            ms[k][i] = m[k]
    return ms, crashed, "scalar", reasons

