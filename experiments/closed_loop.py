"""The in-process closed loop: the simulator core and the autopilot core joined in one process.

The simulator core (``sitl.runtime.SimCore``: the full model Eq. 1-11, loads, wind, noise, the
launch stepper of a launch world) and the autopilot core (``autopilot.runtime.AutopilotCore``:
flight logic, observer, controller, allocation) are built by :func:`make_cores` as the two
processes build them, and flown by :func:`fly`, one :class:`FlightRecord` row per control step.

- ``wire=False``: ``SimCore.measurement()`` -> ``AutopilotCore.control`` directly, no
  quantisation (what the campaigns' scalar path and most tests fly);
- ``wire=True``: they exchange the very MAVLink frames the two processes exchange over TCP in
  lockstep (quantisation included), so a process run matches it to round-off. A gun-launched
  start needs it (the launch sequence reads the quaternion and the accelerations, and the
  deployment is controls[4], which only exist on the wire). The simulator's side of the common
  step (the answer applied, the step, the next frames) is one compiled call there, the lockstep
  server's ``sitl.lockstep.FusedStep`` (``fused=False``: its Python route, the same record).

:func:`run_closed_loop` is both in one call; :func:`record_metrics` the tracking metrics of a
record (``gcs_tools.logs.metrics.tracking_metrics``, the keys of ``glmav-gcs review``). Every
experiment (glmav-paper, scenario 5, the tuning procedure, the gun-launch run, the campaigns'
scalar runs) and every in-process test flies through here.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from itertools import chain

import numpy as np

from autopilot.commander.launch import LaunchSequence
from autopilot.commander.modes import FlightManager
from autopilot.control.contract import ControlLaw
from autopilot.control.gains import Gains
from autopilot.navigation.flight_plan import FlightPlan, plan_trajectory
from autopilot.runtime import AutopilotCore
from autopilot.vehicle import load_nominal_vehicle
from gcs_tools.logs.metrics import tracking_metrics
from glmav.frames import euler_from_quat
from glmav.mav.codec import StreamParser
from glmav.params import VehicleParams
from sitl import lockstep_kernel as lk
from sitl.launch import Phase
from sitl.lockstep import FusedStep, fused_why_not
from sitl.runtime import SimCore
from sitl.scenario import Scenario
from sitl.vehicle import load_true_vehicle
from sitl.wire import SimWire

#: the flight modes a record names by index (``FlightRecord.mode``; -1: any other)
MODES = ("LAUNCH", "RECOVER", "HOLD", "MISSION")


@dataclass
class FlightRecord:
    """Per-step series of one closed-loop run: one row per control step, the truth, the
    reference, the command as applied (held over the step) and what the allocation did."""

    t: np.ndarray  # (N,) simulated time, s
    x: np.ndarray  # (N, 15) true state [p, v, q, omega, Omega1, Omega2]
    eta: np.ndarray  # (N, 3) true Euler angles (ZYX) of x's quaternion
    p_d: np.ndarray  # (N, 3) reference position (the true one while there is no reference)
    psi_d: np.ndarray  # (N,) reference yaw (0 while there is none)
    command: np.ndarray  # (N, 4) Omega1, Omega2, delta_cx, delta_cy as applied
    t_z: np.ndarray  # (N,) commanded (allocated) thrust, N
    tau: np.ndarray  # (N, 3) moments the allocation achieved, N m
    saturated: np.ndarray  # (N,) 0/1: the allocation saturated
    singular: np.ndarray  # (N,) 0/1: the guard tripped
    phase: np.ndarray  # (N,) the simulator's launch phase (sitl.launch.Phase; 3 = flying)
    mode: np.ndarray  # (N,) index into MODES (-1: other)
    events: list[tuple[float, str]] = field(default_factory=list)  # (t, STATUSTEXT)
    t_deploy_s: float = math.nan  # the deployment command (launch worlds)
    t_recovered_s: float = math.nan  # the recovery's hand-over (launch worlds)
    wall_s: float = 0.0

    @property
    def p(self) -> np.ndarray:
        return self.x[:, 0:3]

    @property
    def v(self) -> np.ndarray:
        return self.x[:, 3:6]

    @property
    def psi(self) -> np.ndarray:
        return self.eta[:, 2]

    @property
    def u(self) -> np.ndarray:
        return self.command

    def state_matrix(self) -> np.ndarray:
        """(N, 13) [p, v, eta, command] for exact comparisons between runs (the layout of the
        campaigns' batched ``FlightResult.record``)."""
        return np.column_stack([self.p, self.v, self.eta, self.command])


def make_cores(scenario: Scenario, plan: FlightPlan, controller: ControlLaw | Gains,
               vehicle_true: VehicleParams, vehicle_nominal: VehicleParams
               ) -> tuple[SimCore, AutopilotCore]:
    """The two cores of a scenario file (its world and its flight plan, with the launch sequence
    when the plan starts in the tube), as the two processes build them; the simulator steps at
    the controller's rate. ``controller``: a ControlLaw (autopilot.control.registry.select) or
    paper-law Gains (the paper law at the gains' rate). The flight logic is ``ap.flight``."""
    flight = FlightManager(trajectory=plan_trajectory(plan), airborne_start=plan.airborne_start,
                           launch=LaunchSequence(vehicle_nominal) if plan.launch_start else None)
    ap = AutopilotCore(vehicle_nominal, controller, flight, plan.home.geodetic_rad())
    sim = SimCore(scenario, vehicle_true, dt_s=1.0 / ap.controller.rate_hz)
    return sim, ap


def fly(sim: SimCore, ap: AutopilotCore, duration_s: float, *, wire: bool = False,
        fused: bool = True, stop: Callable[[SimCore, AutopilotCore], bool] | None = None,
        progress: Callable[[float, float], None] | None = None) -> FlightRecord:
    """The lockstep loop (module doc) for ``duration_s`` of simulated time, or until ``stop``
    says so after a row; ``progress(t, duration_s)`` about 20 times along the way.

    ``fused`` (with ``wire``): the simulator's side of the common step (the answer applied, the
    step, the next step's frames) in one compiled call, ``sitl.lockstep.FusedStep``, wherever
    ``sitl.lockstep.fused_why_not`` says it serves the world, the simulator is off the ground
    and no ``stop`` is given (``stop`` sees the core after every row: those flights, the steps
    the kernel declines and the last row take the Python route, ``fused=False`` everywhere).
    The record and the cores after the flight are the Python route's bit for bit
    (tests/twins/test_fly_fused.py); the core is written back before ``progress`` is called."""
    seq = ap.launch
    if seq is not None and not wire:
        raise ValueError("a gun-launched start flies over the wire (wire=True): the launch "
                         "sequence needs the quaternion, the accelerations and controls[4]")
    fm = ap.flight
    sim_wire = SimWire(sim.vehicle, sim.home) if wire else None  # the simulator's frames
    to_ap, to_sim = StreamParser(), StreamParser()
    fs = None  # the fused step, when it serves this flight
    if (sim_wire is not None and fused and stop is None
            and fused_why_not(sim, sim_wire) is None):
        fs = FusedStep(sim, sim_wire)
        if not fs.bind(to_sim):
            fs = None
    n = int(round(duration_s / sim.dt_s)) + 1
    rows, events = [], []
    append = rows.append
    mode_index = {m: i for i, m in enumerate(MODES)}
    every = max(1, n // 20)
    frames = None  # the current step's frames when the fused step wrote them
    loaded = False  # the fused step's arrays hold the simulator (the core is stale)
    wall0 = time.perf_counter()
    try:
        for k in range(n):
            if sim_wire is not None:
                if frames is None:
                    frames = sim_wire.step_frames(sim)
                reply = ap.handle_bytes(to_ap, frames)[1]
                frames = None
                if fs is not None:
                    # resting on the ground the kernel declines every step (a step that ends
                    # on it); bytes held in the parser are the Python route's to scan
                    if k + 1 < n and (loaded or not (sim.on_ground or to_sim.buffered)):
                        if not loaded:
                            fs.load()
                            ks, x = sim.k, fs.F[0:15].tolist()  # the row's state
                        frames = fs.advance(reply)
                        loaded = frames is not None
                        if loaded:  # stepped: the row from the arrays, the core stale
                            xu = fs.F[0:_U4].tolist()  # the state after, the command applied
                            _row(append, ks * sim.dt_s, x, xu[_U:_U4], ap, seq, FLYING,
                                 mode_index)
                            ev = fm.pop_events()
                            if ev:
                                events.extend((e.t_s, e.text) for e in ev)
                            ks, x = ks + 1, xu[0:_U]
                            if progress is not None and k % every == 0:
                                fs.commit()
                                loaded = False  # progress may change the core: load again
                                progress(sim.t_s, duration_s)
                            continue
                    elif loaded:  # the last row: the Python route answers it
                        fs.commit()
                        loaded = False
                cmd = sim_wire.answer(to_sim, reply)[1]
                if cmd is not None:
                    sim.u, sim.deploy = cmd, sim_wire.deploy
            else:
                sim.u = ap.control(sim.measurement())
            _row(append, sim.t_s, sim.x, sim.u, ap, seq, sim.phase, mode_index)
            ev = fm.pop_events()
            if ev:  # most rows have none: no generator built for them
                events.extend((e.t_s, e.text) for e in ev)
            if stop is not None and stop(sim, ap):
                break
            if k + 1 < n:
                sim.step()
            if progress is not None and (k % every == 0 or k == n - 1):
                progress(sim.t_s, duration_s)
    finally:
        if loaded:  # the core as the steps left it, however the flight ends
            fs.commit()
    wall = time.perf_counter() - wall0
    # the rows as one float array (fromiter over the flattened rows: ~half np.array(rows)'s
    # cost), the Euler angles from Python floats (numpy scalars cost ~3x as much)
    a = np.fromiter(chain.from_iterable(rows), float, len(rows) * len(rows[0])).reshape(
        len(rows), -1)
    eta = np.array([euler_from_quat(q) for q in a[:, 7:11].tolist()])
    return FlightRecord(
        t=a[:, 0], x=a[:, 1:16], eta=eta, p_d=a[:, 16:19], psi_d=a[:, 19], command=a[:, 20:24],
        t_z=a[:, 24], tau=a[:, 25:28], saturated=a[:, 28], singular=a[:, 29],
        phase=a[:, 30].astype(int), mode=a[:, 31].astype(int), events=events,
        t_deploy_s=seq.t_apogee_s if seq is not None else math.nan,
        t_recovered_s=seq.t_recovered_s if seq is not None else math.nan, wall_s=wall)


_U, _U4 = lk.F_U, lk.F_U + 4  # the command held, in FusedStep.F
FLYING = int(Phase.FLYING)  # SimCore.phase without a launch


def _row(append, t: float, x, u, ap: AutopilotCore, seq: LaunchSequence | None, phase: int,
         mode_index: dict) -> None:
    """One FlightRecord row (the layout :func:`fly` slices) of the step at ``t``: the state
    ``x`` before the step, the command ``u`` just applied, the autopilot's output and
    reference, the launch ``phase`` and the mode."""
    out, ref = ap.output, ap.reference
    lo = seq.output if seq is not None and out is None else None  # the launch law drives
    if lo is not None:
        tz, tau, sat = lo.t_z_N, lo.tau_achieved_Nm, lo.saturation.any
    elif out is not None:
        tz, tau, sat = out.t_z_N, out.tau_achieved_Nm, out.saturation.any
    else:
        tz, tau, sat = 0.0, (0.0, 0.0, 0.0), False
    pd = ref.p[0] if ref is not None else (x[0], x[1], x[2])
    append((t, *x, pd[0], pd[1], pd[2], ref.psi[0] if ref is not None else 0.0,
            *u, tz, *tau, float(bool(sat)), float(out is not None and out.singular),
            phase, mode_index.get(ap.flight.mode.value, -1)))


def run_closed_loop(scenario: Scenario, plan: FlightPlan, controller: ControlLaw | Gains, *,
                    duration_s: float | None = None,
                    vehicle_true: VehicleParams | None = None,
                    vehicle_nominal: VehicleParams | None = None, wire: bool = False,
                    fused: bool = True,
                    stop: Callable[[SimCore, AutopilotCore], bool] | None = None,
                    progress: Callable[[float, float], None] | None = None) -> FlightRecord:
    """Fly ``scenario`` (the world) and ``plan`` (the autopilot's flight plan, usually of the same
    scenario file) with ``controller`` for ``duration_s`` (default: the scenario's); the
    vehicles default to the packaged true and nominal ones (``fused``: :func:`fly`'s)."""
    vt = load_true_vehicle() if vehicle_true is None else vehicle_true
    vn = load_nominal_vehicle() if vehicle_nominal is None else vehicle_nominal
    sim, ap = make_cores(scenario, plan, controller, vt, vn)
    dur = scenario.duration_s if duration_s is None else duration_s
    return fly(sim, ap, dur, wire=wire, fused=fused, stop=stop, progress=progress)


def record_metrics(rec: FlightRecord, after_s: float = 10.0) -> dict:
    """tracking_metrics of a record (the same keys as glmav-gcs review), plus
    ``singular_fraction``."""
    m = tracking_metrics(rec.t, rec.p, rec.p_d, rec.psi, rec.psi_d, rec.eta, rec.saturated,
                         after_s=after_s)
    m["singular_fraction"] = float(np.mean(rec.singular))
    return m
