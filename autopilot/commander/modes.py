"""Flight modes: the FlightManager (a ``autopilot.runtime.FlightLogic``), pure and socket-free.

Simulated time comes from the measurement (``meas.t_s``) and from the ``t_s`` arguments of the
ground-station calls, which must be the same clock (the simulator's boot time). No wall clock.

Modes (PX4 names and custom_mode encoding live in ``autopilot.mavlink.commands``):

========== =====================================================================================
HOLD       PX4 AUTO_LOITER: hold the position where the mode was entered (through the Prefilter,
           starting from the current reference, so it brakes smoothly). Armed on the ground,
           HOLD *idles*: reference None, motors stopped, until TAKEOFF (or OFFBOARD/MISSION);
           after ``disarm_preflight_s`` idling it auto-disarms (PX4 COM_DISARM_PRFLT).
TAKEOFF    climb vertically at ``climb_speed_m_s`` to an altitude above home, then HOLD there.
LAND       descend at ``land_speed_m_s`` at the current N, E; landed when below
           ``land_alt_m`` with |v| < ``land_v_m_s`` for ``land_t_s``
           -> ON_GROUND -> auto-disarm (in every mode, PX4 COM_DISARM_LAND).
OFFBOARD   SET_POSITION_TARGET_LOCAL_NED setpoints through the Prefilter: position (per axis;
           an ignored axis holds the filter's position) + velocity/accel feed-forward, yaw or
           yaw rate. Entered only with a setpoint younger than ``offboard_loss_s``; loss of
           the stream for longer -> HOLD, then LAND after ``offboard_land_s``.
MISSION    items one after the other, each leg a rest-to-rest min-snap curve
           (autopilot.navigation.minsnap.waypoint_trajectory). An item is reached when that leg has
           ended and the vehicle is within the acceptance radius (TAKEOFF: altitude error), and
           after its
           hold time -> event with ``reached_seq``. NAV_TAKEOFF climbs at the current N, E;
           NAV_LAND flies to its N, E (NaN = current) then lands as LAND. Started on the ground
           the current item must be a NAV_TAKEOFF. After the last item (not a LAND) -> HOLD.
           ``set_mission_current`` jumps (brake, then a new leg; autopilot.navigation.mission).
TRAJECTORY the paper's airborne scenario: armed from the start, tracking the
           trajectory in simulated time.
========== =====================================================================================

Failsafes: GCS heartbeat lost for ``gcs_timeout_s`` (0 = off, the default; armed in the air only,
after a first heartbeat) -> HOLD, then LAND after ``gcs_land_after_s``; singularity guard or
sim-link loss -> LAND (a guard trip near the ground while landing is the touchdown - the thrust
target is below the ground - not a failsafe). Geofence: a cylinder about home, horizontal radius
``fence_radius_m`` and altitude above home at most ``fence_max_alt_m``; setpoints, repositions,
takeoffs and mission items outside it are refused (the TRAJECTORY scenario is not fenced).

Every transition appends an :class:`Event` (severity as MAV_SEVERITY, text <= 50 chars); the GCS
layer drains them with :meth:`FlightManager.pop_events` and sends STATUSTEXT.
"""

from __future__ import annotations

import math

from autopilot.commander.types import (
    CRITICAL,
    EMERGENCY,
    INFO,
    NOTICE,
    WARNING,
    Event,
    FlightConfig,
    Landed,
    Mode,
    Result,
    hold_state,
    load_flight_config,
    refused,
    state_from_reference,
)
from autopilot.navigation.mission import LegLimits, MissionExecutor
from autopilot.navigation.prefilter import Prefilter
from autopilot.navigation.reference import Trajectory
from glmav.mission import MissionStep
from glmav.signals import Measurement, Reference, Vec3

__all__ = ["EMERGENCY", "CRITICAL", "WARNING", "NOTICE", "INFO", "Event", "FlightConfig",
           "FlightManager", "Landed", "Mode", "Result", "load_flight_config"]


class FlightManager:
    """Modes, arming, failsafes and missions over the FlightLogic contract (see module doc).

    ``FlightManager(config, trajectory=None, airborne_start=False)``: with a trajectory and
    ``airborne_start`` the vehicle starts armed, in the air, in TRAJECTORY; otherwise disarmed in
    HOLD (on the ground once a measurement says so).
    """

    def __init__(self, config: FlightConfig | None = None, *, trajectory: Trajectory | None = None,
                 airborne_start: bool = False) -> None:
        self.trajectory = trajectory
        self.airborne_start = bool(airborne_start and trajectory is not None)
        self.events: list[Event] = []
        self._pf_kind = "main"
        self.missions = MissionExecutor(LegLimits(0.0, 0.0, 0.0, 0.0))
        self._mission_host = _MissionHost(self)
        self.set_config(FlightConfig() if config is None else config)
        self._armed = self.airborne_start
        self.mode = Mode.TRAJECTORY if self.airborne_start else Mode.HOLD
        self.landed = Landed.IN_AIR if self.airborne_start else Landed.UNDEFINED
        self.meas: Measurement | None = None
        self.last_reference: Reference | None = None
        self.link_healthy = True
        self.singular = False
        self._pf_state = None
        self._pf_t: float | None = None
        self._target = None  # (p, psi, ff_v, ff_a) for the prefilter modes
        self._sp: tuple | None = None  # last offboard setpoint (t, p, v, a, yaw, yaw_rate)
        self._land_deadline: float | None = None
        self._gcs_t: float | None = None
        self._gcs_failsafe = False
        self._detect_since: float | None = None
        self._idle_since: float | None = None

    # --- configuration and small queries ------------------------------------------------------
    def set_config(self, config: FlightConfig) -> None:
        config.validate()
        self.config = c = config
        kw = dict(max_accel_m_s2=c.max_accel_m_s2, bandwidth_rad_s=c.bandwidth_rad_s,
                  max_yaw_rate_rad_s=c.yaw_rate_rad_s,
                  max_yaw_accel_rad_s2=c.yaw_acc_rad_s2)
        self._pf_main = Prefilter(c.max_speed_m_s, **kw)
        self._pf_climb = Prefilter(c.climb_speed_m_s, **kw)
        self._pf_land = Prefilter(c.land_speed_m_s, **kw)
        self._pf = self._prefilters()[self._pf_kind]
        self.missions.limits = LegLimits(c.wp_speed_m_s, c.max_accel_m_s2, c.yaw_rate_rad_s,
                                         c.accept_radius_m)

    def _prefilters(self) -> dict[str, Prefilter]:
        return {"main": self._pf_main, "climb": self._pf_climb, "land": self._pf_land}

    def _event(self, t: float, severity: int, text: str, reached: int | None = None) -> None:
        self.events.append(Event(float(t), severity, text[:50], reached))

    def pop_events(self) -> list[Event]:
        out, self.events = self.events, []
        return out

    def armed(self) -> bool:
        return self._armed

    def in_fence(self, p_ned) -> bool:
        """Inside the geofence cylinder (finite, radius about home, altitude cap)."""
        if not all(math.isfinite(c) for c in p_ned):
            return False
        return (math.hypot(p_ned[0], p_ned[1]) <= self.config.fence_radius_m
                and -p_ned[2] <= self.config.fence_max_alt_m)

    def _now(self, t_s: float | None) -> float:
        if t_s is not None and math.isfinite(t_s):
            return float(t_s)
        return self.meas.t_s if self.meas is not None else 0.0

    def _near_ground(self) -> bool:
        return self.meas is not None and -self.meas.p_ned_m[2] < self.config.land_alt_m

    # --- ground-station inputs ----------------------------------------------------------------
    def gcs_heartbeat(self, t_s: float) -> None:
        self._gcs_t = float(t_s)

    def on_sim_link_lost(self) -> None:
        """FlightLogic hook (autopilot.runtime): the sim link went silent or dropped."""
        self.set_link_healthy(False)

    def on_sim_link_restored(self) -> None:
        self.set_link_healthy(True)

    def on_sim_restarted(self, meas: Measurement) -> None:
        """FlightLogic hook: a new simulated world. The old reference is meaningless: on the
        ground -> disarmed, in the air -> LAND from the new measurement."""
        self.meas = meas
        self.last_reference = None
        self._pf_state = None
        t = meas.t_s
        self._event(t, WARNING, "Sim restarted")
        if not self._armed:
            return
        if self._near_ground():
            self.disarm(t, force=True, reason="sim restarted")
        else:
            self._enter(Mode.LAND, t)

    def set_link_healthy(self, healthy: bool, t_s: float | None = None) -> None:
        """Sim-link state from the server; a loss while armed in the air -> LAND."""
        was = self.link_healthy
        self.link_healthy = bool(healthy)
        if healthy and not was:
            self._event(self._now(t_s), NOTICE, "Sim link restored")
        if was and not healthy:
            self._event(self._now(t_s), CRITICAL, "Failsafe: sim link lost")
            if self._armed and self.landed != Landed.ON_GROUND and self.mode != Mode.LAND:
                self._enter(Mode.LAND, self._now(t_s))

    def prearm_check(self) -> Result:
        m = self.meas
        if m is None:
            return refused("no measurement")
        if not all(math.isfinite(v) for v in (m.t_s, *m.p_ned_m, *m.v_ned_m_s, *m.eta_rad,
                                              *m.omega_frd_rad_s)):
            return refused("measurement not finite")
        if self.singular:
            return refused("controller singular")
        if not self.link_healthy:
            return refused("sim link unhealthy")
        if not (self.airborne_start or self._near_ground()):
            return refused("not on the ground")
        return Result(True)

    def arm(self, t_s: float | None = None, force: bool = False) -> Result:
        t = self._now(t_s)
        if self._armed:
            return Result(True, "already armed")
        if not force:
            chk = self.prearm_check()
            if not chk.ok:
                self._event(t, CRITICAL, f"Arming denied: {chk.reason}")
                return chk
            if self.mode == Mode.LAND:
                return self._deny(t, "Arming denied: LAND mode")
            if self.mode == Mode.OFFBOARD and not self._setpoint_fresh(t):
                return self._deny(t, "Arming denied: no offboard setpoint")
        self._armed = True
        self._idle_since = t
        self._detect_since = None
        self._event(t, INFO, "Armed" + (" (forced)" if force else ""))
        if self.mode == Mode.MISSION:
            self._mission_begin(t)
        elif self.mode in (Mode.OFFBOARD, Mode.HOLD):
            self._enter(self.mode, t, announce=False)
        return Result(True)

    def disarm(self, t_s: float | None = None, force: bool = False, reason: str = "") -> Result:
        t = self._now(t_s)
        if not self._armed:
            return Result(True, "already disarmed")
        if not force and self.landed not in (Landed.ON_GROUND, Landed.UNDEFINED):
            return self._deny(t, "Disarming denied: not landed")
        self._armed = False
        self._land_deadline = None
        self._event(t, INFO, "Disarmed" + (f": {reason}" if reason else ""))
        if self.mode in (Mode.LAND, Mode.TAKEOFF, Mode.MISSION) or self.mode == Mode.TRAJECTORY:
            self.mode = Mode.HOLD
        return Result(True)

    def _deny(self, t: float, text: str, bad_param: bool = False) -> Result:
        self._event(t, CRITICAL, text)
        return Result(False, text, bad_param)

    def _setpoint_fresh(self, t: float) -> bool:
        return self._sp is not None and t - self._sp[0] <= self.config.offboard_loss_s

    def set_mode(self, mode: Mode, t_s: float | None = None) -> Result:
        """A user mode change (DO_SET_MODE); clears pending failsafe timers."""
        t = self._now(t_s)
        if mode == Mode.OFFBOARD and not self._setpoint_fresh(t):
            return self._deny(t, "OFFBOARD rejected: no setpoint")
        if mode == Mode.MISSION:
            chk = self._mission_ok()
            if not chk.ok:
                return self._deny(t, f"MISSION rejected: {chk.reason}")
        if mode == Mode.TRAJECTORY and (self.trajectory is None or self.landed == Landed.ON_GROUND):
            return self._deny(t, "TRAJECTORY rejected: none or on ground")
        if mode == Mode.TAKEOFF:
            return self.takeoff(t, None)
        if mode == Mode.LAND:
            return self.land(t)
        self._land_deadline = None
        self._enter(mode, t)
        return Result(True)

    def takeoff(self, t_s: float | None, altitude_m: float | None) -> Result:
        """TAKEOFF to ``altitude_m`` above home (None/NaN: config.takeoff_alt_m); needs armed."""
        t = self._now(t_s)
        alt = self.config.takeoff_alt_m if altitude_m is None or math.isnan(altitude_m) \
            else float(altitude_m)
        if not (math.isfinite(alt) and alt > 0.0) or alt > self.config.fence_max_alt_m:
            return self._deny(t, f"Takeoff denied: altitude {alt:g} m", bad_param=True)
        if not self._armed or self.meas is None:
            return self._deny(t, "Takeoff denied: disarmed")
        p = self.meas.p_ned_m
        self._land_deadline = None
        self._enter(Mode.TAKEOFF, t, target=((p[0], p[1], -alt), self.meas.eta_rad[2]))
        return Result(True)

    def land(self, t_s: float | None = None) -> Result:
        t = self._now(t_s)
        if not self._armed:
            return self._deny(t, "Land denied: disarmed")
        self._land_deadline = None
        self._enter(Mode.LAND, t)
        return Result(True)

    def reposition(self, t_s: float | None, p_ned, yaw_rad: float | None) -> Result:
        """DO_REPOSITION: HOLD at ``p_ned`` (NaN components: current) with ``yaw_rad``."""
        t = self._now(t_s)
        if not self._armed or self.meas is None or self.landed == Landed.ON_GROUND:
            return self._deny(t, "Reposition denied: not flying")
        p = tuple(float(c) if math.isfinite(c) else float(m)
                  for c, m in zip(p_ned, self.meas.p_ned_m, strict=True))
        if not self.in_fence(p):
            return self._deny(t, "Reposition denied: outside geofence", bad_param=True)
        yaw = self.meas.eta_rad[2] if yaw_rad is None or not math.isfinite(yaw_rad) else yaw_rad
        self._land_deadline = None
        self._enter(Mode.HOLD, t, target=(p, float(yaw)))
        return Result(True)

    def offboard_setpoint(self, t_s: float, p=None, v=None, a=None, yaw: float | None = None,
                          yaw_rate: float | None = None) -> Result:
        """One setpoint (NED m, m/s, m/s^2, rad, rad/s); None = ignored (per axis: NaN)."""
        vals = [c for g in (p, v, a) if g is not None for c in g if not math.isnan(c)]
        vals += [x for x in (yaw, yaw_rate) if x is not None]
        if not all(math.isfinite(x) for x in vals) or not math.isfinite(t_s):
            return Result(False, "setpoint not finite", True)
        if p is not None:
            probe = tuple(0.0 if math.isnan(c) else c for c in p)
            if not self.in_fence(probe):
                return Result(False, "setpoint outside geofence", True)
        self._sp = (float(t_s), p, v, a, yaw, yaw_rate)
        return Result(True)

    # --- missions (executed by autopilot.navigation.mission.MissionExecutor) -----------------
    @property
    def mission(self) -> list[MissionStep]:
        return self.missions.mission

    @property
    def mission_current(self) -> int:
        return self.missions.current

    @property
    def mission_done(self) -> bool:
        return self.missions.done

    def set_mission(self, steps: list[MissionStep], t_s: float | None = None) -> Result:
        t = self._now(t_s)
        for k, s in enumerate(steps):
            probe = tuple(0.0 if math.isnan(c) else c for c in s.p_ned_m)
            if not self.in_fence(probe):
                return self._deny(t, f"Mission item {k} outside geofence", bad_param=True)
        self.missions.load(steps)
        if self.mode == Mode.MISSION:
            self._enter(Mode.HOLD, t)
            self._event(t, WARNING, "Mission changed: holding")
        return Result(True)

    def clear_mission(self, t_s: float | None = None) -> None:
        self.set_mission([], t_s)

    def _mission_ok(self) -> Result:
        grounded = self.landed in (Landed.ON_GROUND, Landed.UNDEFINED) or not self._armed
        reason = self.missions.start_refusal(grounded)
        return refused(reason) if reason else Result(True)

    def start_mission(self, t_s: float | None = None, first: int = 0) -> Result:
        """MISSION_START: run the mission from item ``first``."""
        t = self._now(t_s)
        if not self.missions.restart_at(first):
            return self._deny(t, f"Mission start: bad item {first}", bad_param=True)
        return self.set_mode(Mode.MISSION, t)

    def set_mission_current(self, seq: int, t_s: float | None = None) -> Result:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: item ``seq`` becomes the current one.

        In a running mission the vehicle first brakes (the prefilter continues the current
        reference toward its stopping point), then flies a new leg to item ``seq``; otherwise
        the next start in MISSION mode begins there. A finished mission is reset."""
        t = self._now(t_s)
        if not self.missions.select(seq):
            return self._deny(t, f"Mission current: bad item {seq}", bad_param=True)
        self._event(t, INFO, f"Mission current: item {seq}")
        if self.mode != Mode.MISSION or not self._armed or self.meas is None:
            return Result(True)
        if self.landed == Landed.LANDING and not self._near_ground():
            self.landed = Landed.IN_AIR
        self.missions.jump(t, self.last_reference, self.meas, self._mission_host)
        return Result(True)

    def _mission_begin(self, t: float) -> None:
        if self._armed and self.meas is not None:
            self.missions.begin(t, self.last_reference, self.meas, self._mission_host)

    # --- transitions --------------------------------------------------------------------------
    def _start_prefilter(self, t: float, kind: str, target) -> None:
        """Prefilter from the current reference (or the measurement at rest) toward target."""
        self._pf_kind = kind
        self._pf = self._prefilters()[kind]
        if self.last_reference is not None and self._armed:
            self._pf_state = state_from_reference(self.last_reference)
        elif self.meas is not None:
            self._pf_state = self._pf.initial_state(self.meas.p_ned_m, self.meas.eta_rad[2])
        self._pf_t = t
        self._target = (target[0], target[1], None, None)

    def _enter(self, mode: Mode, t: float, target=None, announce: bool = True) -> None:
        """Switch to ``mode`` (no checks); target = (p, psi) for HOLD and TAKEOFF."""
        old = self.mode
        self.mode = mode
        m = self.meas
        if mode == Mode.HOLD:
            tgt = target or hold_state(self.last_reference, m)
            if tgt is not None:
                self._start_prefilter(t, "main", tgt)
        elif mode == Mode.TAKEOFF:
            self._start_prefilter(t, "climb", target)
            if self.landed != Landed.IN_AIR:
                self.landed = Landed.TAKEOFF
        elif mode == Mode.LAND:
            tgt = hold_state(self.last_reference, m)
            if tgt is not None:
                self._start_prefilter(t, "land", ((tgt[0][0], tgt[0][1], 1.0), tgt[1]))
            if self.landed == Landed.ON_GROUND and self._armed:
                self.disarm(t, reason="landed")
            elif self._armed:
                self.landed = Landed.LANDING
        elif mode == Mode.OFFBOARD:
            tgt = hold_state(self.last_reference, m)
            if tgt is not None:
                self._start_prefilter(t, "main", tgt)
        elif mode == Mode.MISSION:
            self._mission_begin(t)
        if announce and (old != mode or target is not None):
            self._event(t, INFO, f"Mode {mode.value}")

    # --- FlightLogic ---------------------------------------------------------------------------
    def reference(self, meas: Measurement) -> Reference | None:
        self.meas = meas
        if not self._armed:
            return None
        mode, t = self.mode, meas.t_s
        if mode == Mode.TRAJECTORY:
            ref = self.trajectory.sample(t)
        elif mode == Mode.MISSION and (leg := self.missions.leg_reference(t)) is not None:
            ref = leg
        elif mode == Mode.HOLD and self.landed in (Landed.ON_GROUND, Landed.UNDEFINED):
            ref = None  # armed idle on the ground: motors stopped until a takeoff
        else:
            ref = self._prefilter_step(t, mode)
        self.last_reference = ref
        return ref

    def _prefilter_step(self, t: float, mode: Mode) -> Reference | None:
        if self._pf_state is None:
            if self.meas is None:
                return None
            self._start_prefilter(t, "main", hold_state(None, self.meas))
        z = self._pf_state.z
        p_sp, psi_sp, ff_v, ff_a = self._target
        if mode == Mode.OFFBOARD and self._sp is not None:
            _, p, v, a, yaw, yaw_rate = self._sp
            p_sp = tuple(z[0][i] if p is None or math.isnan(p[i]) else p[i] for i in range(3))
            ff_v = None if v is None else tuple(0.0 if math.isnan(c) else c for c in v)
            ff_a = None if a is None else tuple(0.0 if math.isnan(c) else c for c in a)
            if yaw is not None:
                psi_sp = yaw
            elif yaw_rate is not None:  # target rate k_p e = yaw_rate (inside the limits)
                psi_sp = z[0][3] + yaw_rate / self._pf.k_p
            else:
                psi_sp = z[0][3]
        dt = t - self._pf_t
        if not dt > 0.0:
            return self._pf.reference(self._pf_state)
        self._pf_t = t
        self._pf_state, ref = self._pf.update(self._pf_state, p_sp, psi_sp, dt, ff_v, ff_a)
        return ref

    def after_control(self, meas: Measurement, out) -> None:
        self.meas = meas
        t = meas.t_s
        c = self.config
        if out is not None and out.singular and not self.singular:
            landing = self.mode == Mode.LAND or (self.mode == Mode.MISSION
                                                  and self.missions.descending)
            # touchdown: the landing target lies below the ground, so the thrust falls through
            # the guard's T_z floor - expected, and the landing already is the safe action
            if not (landing and self._near_ground()):
                self._event(t, CRITICAL, "Failsafe: controller singular")
            if self._armed and not landing and self.landed != Landed.ON_GROUND:
                self._enter(Mode.LAND, t)
        self.singular = bool(out is not None and out.singular)
        self._update_landed(meas)
        if not self._armed:
            return
        if self.mode == Mode.TAKEOFF and abs(meas.p_ned_m[2] - self._target[0][2]) <= \
                c.accept_radius_m:
            self.landed = Landed.IN_AIR
            self._event(t, INFO, "Takeoff complete")
            self._enter(Mode.HOLD, t, target=(self._target[0], self._target[1]), announce=True)
        if self.mode == Mode.MISSION:
            self.missions.progress(meas, self.last_reference, self._mission_host)
        if self.mode == Mode.OFFBOARD and not self._setpoint_fresh(t):
            self._event(t, CRITICAL, "Failsafe: offboard lost, holding")
            self._enter(Mode.HOLD, t)
            self._land_deadline = t + c.offboard_land_s
        if c.gcs_timeout_s > 0.0 and self._gcs_t is not None and self.landed != Landed.ON_GROUND:
            lost = t - self._gcs_t > c.gcs_timeout_s
            if lost and not self._gcs_failsafe and self.mode != Mode.LAND:
                self._event(t, CRITICAL, "Failsafe: GCS link lost, holding")
                self._enter(Mode.HOLD, t)
                self._land_deadline = t + c.gcs_land_after_s
            self._gcs_failsafe = lost
        if self._land_deadline is not None and t >= self._land_deadline:
            self._land_deadline = None
            if self.mode != Mode.LAND:
                self._event(t, CRITICAL, "Failsafe: landing")
                self._enter(Mode.LAND, t)
        idle = self.mode == Mode.HOLD and self.landed == Landed.ON_GROUND
        if not idle:
            self._idle_since = None
        elif self._idle_since is None:
            self._idle_since = t
        elif c.disarm_preflt_s > 0.0 and t - self._idle_since >= c.disarm_preflt_s:
            self.disarm(t, reason="no takeoff")

    def _update_landed(self, meas: Measurement) -> None:
        c = self.config
        t = meas.t_s
        near = -meas.p_ned_m[2] < c.land_alt_m
        slow = math.sqrt(sum(v * v for v in meas.v_ned_m_s)) < c.land_v_m_s
        if not self._armed:
            self.landed = Landed.ON_GROUND if near else Landed.IN_AIR
            self._detect_since = None
            return
        if self.landed in (Landed.ON_GROUND, Landed.UNDEFINED):
            self.landed = Landed.ON_GROUND if near else Landed.IN_AIR
            return
        if self.landed == Landed.IN_AIR and self.mode == Mode.LAND:
            self.landed = Landed.LANDING
        if self.landed == Landed.TAKEOFF:
            return
        if near and slow:
            if self._detect_since is None:
                self._detect_since = t
            elif t - self._detect_since >= c.land_t_s:
                self._detect_since = None
                self.landed = Landed.ON_GROUND
                self._event(t, INFO, "Landing detected")
                if self.mode == Mode.MISSION:
                    self.missions.touched_down(meas, self.last_reference, self._mission_host)
                self.disarm(t, reason="landed")
        else:
            self._detect_since = None


class _MissionHost:
    """The FlightManager as the mission executor sees it (autopilot.navigation.mission)."""

    def __init__(self, fm: FlightManager) -> None:
        self._fm = fm

    def note(self, t_s: float, text: str, reached_seq: int | None = None) -> None:
        self._fm._event(t_s, INFO, text, reached_seq)

    def glide_to(self, t_s: float, kind: str, target: tuple[Vec3, float]) -> None:
        self._fm._start_prefilter(t_s, kind, target)

    def taking_off(self) -> None:
        if self._fm.landed != Landed.IN_AIR:
            self._fm.landed = Landed.TAKEOFF

    def airborne(self) -> None:
        self._fm.landed = Landed.IN_AIR

    def landing(self) -> None:
        self._fm.landed = Landed.LANDING

    def finished(self, t_s: float) -> None:
        if self._fm.armed():
            self._fm._enter(Mode.HOLD, t_s)
