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

:class:`experiments.campaign.metrics.MetricAccumulator` computes the batched loop's metrics
(``gcs_tools.logs.metrics.tracking_metrics`` plus ``singular_fraction``) as the flight goes.

The batched loop's steps after the first run compiled where they can
(``experiments.campaign.fused``: the law, the world and the metrics of a chunk of runs in one
compiled call for the whole flight, the chunks on the numba threads' count of Python threads);
the same bits as the loop here (``tests/twins/test_fused_campaign.py``).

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

from autopilot.control import registry
from autopilot.control.batch_law import KernelDeclined, NoBatchForm
from autopilot.control.contract import ContractError
from autopilot.navigation.flight_plan import FlightPlan, plan_trajectory
from experiments.campaign import fused as fused_flight
from experiments.campaign.metrics import MetricAccumulator
from experiments.closed_loop import FlightRecord, make_cores, record_metrics
from experiments.closed_loop import fly as fly_closed_loop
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
              refs: Sequence[Reference] | None = None, fused: bool = True) -> FlightResult:
    """Fly every run in one batched loop with the law ``law`` (a registry name or a
    Selection); raises BatchUnsupported when it cannot (NoBatchForm, one of them, for a law
    without a batched form). ``fused``: the steps after the first compiled whole where
    ``experiments.campaign.fused`` can (False: the per-step loop throughout; the same bits)."""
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
    # the steps after the first compiled whole where they can be (module doc)
    compiled = fused and n > 1 and fused_flight.supported(ctrl, world, record)
    try:
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            for k in range(1 if compiled else n):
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
    if compiled and not fused_flight.fly_rest(
            1, n, DIVERGENCE_CHECK_STEPS, ctrl, state, world, acc,
            np.array([r.p for r in refs], dtype=np.float64),
            np.array([r.psi for r in refs], dtype=np.float64), good, reasons):
        # a run the compiled flight cannot take: the per-step loop says which, and when
        return fly_batch(runs, sel, duration_s, after_s=after_s, refs=refs, fused=False)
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

