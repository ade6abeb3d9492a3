"""The launch sequence: from the tube to the hand-over to the selected controller.

A gun-launched vehicle starts armed in the tube with its motors stopped. :class:`LaunchSequence`
runs from the first control step until the vehicle is recovered, then the FlightManager hands
over to the normal modes (HOLD at the recovery point, or an uploaded mission). Phases
(:class:`LaunchPhase`, each with one STATUSTEXT when it starts):

- ``TUBE``: waiting for the shot. **Launch detected** when the axial specific force (along the
  shaft towards the tail, -f_z in FRD: ~300 g in the tube against 1 g at rest) exceeds
  ``launch_accel_m_s2`` on ``launch_samples`` consecutive control steps.
- ``BALLISTIC``: rotors folded, motors stopped. **Apogee** when the estimate's vertical velocity
  (NED v_z) is no longer negative (climbing has ended), at least ``min_ballistic_s`` after the
  launch; **apogee (timer)** ``apogee_timeout_s`` after the launch if the velocity never says
  so. At the apogee the sequence **commands the deployment**: HIL_ACTUATOR_CONTROLS
  ``controls[4] = 1`` from then on (:attr:`LaunchSequence.deploy`, encoded by
  ``autopilot.runtime``; the simulator's channel ``sitl.launch.DEPLOY_CHANNEL``).
- ``RECOVER``: the recovery law (:class:`autopilot.control.recovery.RecoveryController`, valid at
  any attitude, the rotor-speed ramp from the deployment command) brakes the vehicle to rest.
  **Recovered** when :func:`autopilot.control.recovery.stabilised` (tilt < 5 deg, speed
  < 0.5 m/s, body rate < 0.5 rad/s) has held for ``settle_s``; then the hand-over
  (:mod:`autopilot.control.handover`, any law of the ControlLaw contract):
- ``HANDOVER``: the recovery law keeps flying for ``HandoverConfig.warmup_s`` while a
  complementary filter (started in ``RECOVER`` once the shaft is within
  ``HandoverConfig.filter_tilt_rad`` of the vertical) converges on the live measurements;
  then ``DONE``: the point to hold
  (:attr:`LaunchSequence.recovery_point`) and the selected law's start
  (:meth:`LaunchSequence.take_start_measurement`) are the filtered ones, and for
  ``HandoverConfig.blend_s`` the command ramps from the recovery law's to the selected law's
  (:meth:`LaunchSequence.blend`, called by the autopilot's control step while
  :meth:`LaunchSequence.blending`); with ``HandoverConfig.keep_filter`` the filter stays the
  autopilot's position and attitude from then on (:meth:`LaunchSequence.estimate`).

The recovery law needs the attitude as a quaternion: :func:`recovery_measurement` adapts the
autopilot's measurement and the HIL_STATE_QUATERNION quaternion (body FRD -> NED, w first, no
conversion). Pure: simulated time from the measurement, no I/O.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from autopilot.commander.events import INFO, NOTICE, Event, event
from autopilot.control import handover
from autopilot.control.handover import HandoverConfig
from autopilot.control.recovery import (
    STABLE_RATE_MAX_RAD_S,
    STABLE_SPEED_MAX_M_S,
    STABLE_TILT_MAX_RAD,
    RecoveryController,
    RecoveryGains,
    RecoveryMeasurement,
    RecoveryOutput,
    RecoveryReference,
    RecoveryState,
    stabilised,
)
from glmav.config import require_positive
from glmav.params import VehicleParams
from glmav.signals import ActuatorCommand, Measurement, Vec3

__all__ = ["LaunchConfig", "LaunchPhase", "LaunchSequence", "recovery_measurement"]

STOPPED = ActuatorCommand(0.0, 0.0, 0.0, 0.0)


class LaunchPhase(enum.Enum):
    TUBE = "tube"
    BALLISTIC = "ballistic"
    RECOVER = "recover"
    HANDOVER = "handover"  # the recovery law flies, the measurement filter converges
    DONE = "done"


@dataclass(frozen=True)
class LaunchConfig:
    """Thresholds of the launch sequence (module doc)."""

    launch_accel_m_s2: float = 50.0  # ~5 g along the shaft: far above 1 g, far below the kick
    launch_samples: int = 3  # consecutive control steps above it
    min_ballistic_s: float = 0.5  # no apogee before this after the launch
    apogee_timeout_s: float = 8.0  # the timer fallback, after the launch
    settle_s: float = 0.2  # stabilised for this long -> recovered
    tilt_max_rad: float = STABLE_TILT_MAX_RAD
    speed_max_m_s: float = STABLE_SPEED_MAX_M_S
    rate_max_rad_s: float = STABLE_RATE_MAX_RAD_S

    def validate(self) -> None:
        require_positive(self, "launch_accel_m_s2", "min_ballistic_s", "apogee_timeout_s",
                         "tilt_max_rad", "speed_max_m_s", "rate_max_rad_s")
        if self.launch_samples < 1:
            raise ValueError(f"launch_samples must be >= 1, got {self.launch_samples!r}")
        if self.settle_s < 0.0:
            raise ValueError(f"settle_s must be >= 0, got {self.settle_s!r}")
        if self.apogee_timeout_s <= self.min_ballistic_s:
            raise ValueError("apogee_timeout_s must exceed min_ballistic_s")


def recovery_measurement(meas: Measurement, q_wxyz: tuple[float, float, float, float]
                         ) -> RecoveryMeasurement:
    """The recovery law's measurement: position, velocity and rates of ``meas``, the attitude
    as the quaternion ``q_wxyz`` (HIL_STATE_QUATERNION's, body FRD -> NED)."""
    return RecoveryMeasurement(meas.t_s, meas.p_ned_m, meas.v_ned_m_s,
                               (float(q_wxyz[0]), float(q_wxyz[1]), float(q_wxyz[2]),
                                float(q_wxyz[3])), meas.omega_frd_rad_s)


class LaunchSequence:
    """Launch detection, apogee, deployment command and recovery (module doc).

    :meth:`control` is called once per control step while :attr:`active`; it returns the
    actuator command (stopped until the deployment, then the recovery law's). Events are
    drained with :meth:`pop_events`; :attr:`deploy` is the controls[4] flag."""

    def __init__(self, vehicle: VehicleParams, config: LaunchConfig | None = None,
                 gains: RecoveryGains | None = None,
                 handover_config: HandoverConfig | None = None) -> None:
        self.config = LaunchConfig() if config is None else config
        self.config.validate()
        self.handover = HandoverConfig() if handover_config is None else handover_config
        self.handover.validate()
        self.recovery = RecoveryController(vehicle, gains)
        self.phase = LaunchPhase.TUBE
        self.deploy = False
        self.t_launch_s = self.t_apogee_s = self.t_recovered_s = math.nan
        self.apogee_by_timer = False
        self.recovery_point: tuple[Vec3, float] | None = None  # (p NED, yaw) at the hand-over
        self.output: RecoveryOutput | None = None  # the recovery law's last output
        self._events: list[Event] = []
        self._above = 0
        self._rstate: RecoveryState | None = None
        self._stable_since: float | None = None
        self._filter: handover.FilterState | None = None
        self._start: Measurement | None = None  # the selected law's start (filtered)
        self.t_handover_s = math.nan  # end of the warm-up: the selected law starts
        self.t_blend0_s = math.nan  # the first blended step

    @property
    def active(self) -> bool:
        return self.phase is not LaunchPhase.DONE

    def pop_events(self) -> list[Event]:
        out, self._events = self._events, []
        return out

    def _note(self, t: float, text: str, severity: int = INFO) -> None:
        self._events.append(event(t, severity, text))

    def control(self, meas: Measurement, q_wxyz: tuple[float, float, float, float],
                accel_frd_m_s2: Vec3) -> ActuatorCommand:
        """One control step: phase transitions, then the command (module doc)."""
        c, t = self.config, meas.t_s
        if self.phase is LaunchPhase.TUBE:
            self._above = self._above + 1 if -accel_frd_m_s2[2] > c.launch_accel_m_s2 else 0
            if self._above >= c.launch_samples:
                self.phase, self.t_launch_s = LaunchPhase.BALLISTIC, t
                self._note(t, f"Launch detected ({-accel_frd_m_s2[2] / 9.80665:.0f} g)")
            return STOPPED
        if self.phase is LaunchPhase.BALLISTIC:
            since = t - self.t_launch_s
            by_velocity = since >= c.min_ballistic_s and meas.v_ned_m_s[2] >= 0.0
            if not (by_velocity or since >= c.apogee_timeout_s):
                return STOPPED
            self.apogee_by_timer = not by_velocity
            self.t_apogee_s = t
            self._note(t, f"Apogee{' (timer)' if self.apogee_by_timer else ''} at "
                          f"{-meas.p_ned_m[2]:.0f} m")
            self.deploy = True
            self._note(t, "Deploy commanded")
            self.phase = LaunchPhase.RECOVER
            self._rstate = self.recovery.initial_state(recovery_measurement(meas, q_wxyz))
        rm = recovery_measurement(meas, q_wxyz)
        self._rstate, self.output = self.recovery.update(self._rstate, rm, RecoveryReference())
        self._track(meas, rm)
        if self.phase is LaunchPhase.HANDOVER:
            if t - self.t_recovered_s >= self.handover.warmup_s - 1e-9:
                self._hand_over(meas)
            return self.output.command
        if stabilised(rm, c.tilt_max_rad, c.speed_max_m_s, c.rate_max_rad_s):
            if self._stable_since is None:
                self._stable_since = t
            if t - self._stable_since >= c.settle_s - 1e-9:
                self.phase, self.t_recovered_s = LaunchPhase.HANDOVER, t
                self._note(t, f"Recovered {t - self.t_apogee_s:.1f} s after deploy", NOTICE)
                if self.handover.warmup_s <= 0.0:
                    self._hand_over(meas)
        else:
            self._stable_since = None
        return self.output.command

    def _track(self, meas: Measurement, rm: RecoveryMeasurement) -> None:
        """The hand-over's filter through the recovery: started once the shaft is within
        ``HandoverConfig.filter_tilt_rad`` of the vertical (Euler angles well defined), stepped
        from then on, dropped if the vehicle tilts past it again (HANDOVER: always stepped)."""
        q = rm.q_wxyz
        upright = 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2])  # cos of the tilt
        if self.phase is LaunchPhase.RECOVER and upright < math.cos(self.handover.filter_tilt_rad):
            self._filter = None
        elif self._filter is None:
            self._filter = handover.filter_start(meas)
        else:
            self._filter = handover.complementary_step(self._filter, meas,
                                                       self.handover.filter_tau_s)

    def _hand_over(self, meas: Measurement) -> None:
        """End of the warm-up: hold the filtered point, start the law from the filtered
        measurement (module doc)."""
        start = handover.filtered_measurement(self._filter, meas)
        self.phase, self.t_handover_s = LaunchPhase.DONE, meas.t_s
        self._start = start
        self.recovery_point = (start.p_ned_m, start.eta_rad[2])

    def estimate(self, meas: Measurement) -> Measurement:
        """After the hand-over with ``HandoverConfig.keep_filter``: the filter stepped on
        ``meas`` and its p, eta (v, omega as measured); otherwise ``meas``."""
        if self.phase is not LaunchPhase.DONE or not self.handover.keep_filter:
            return meas
        self._filter = handover.complementary_step(self._filter, meas,
                                                   self.handover.filter_tau_s)
        return handover.filtered_measurement(self._filter, meas)

    def take_start_measurement(self, meas: Measurement) -> Measurement:
        """Where the selected law starts: the filtered measurement the first time after the
        hand-over, ``meas`` afterwards (a later restart of the law is no hand-over)."""
        start, self._start = self._start, None
        return meas if start is None else start

    def blending(self, t_s: float) -> bool:
        """After the hand-over, until the blend is over."""
        if self.phase is not LaunchPhase.DONE:
            return False
        t0 = self.t_blend0_s
        return math.isnan(t0) or t_s < t0 + self.handover.blend_s

    def blend(self, meas: Measurement, q_wxyz: tuple[float, float, float, float],
              law_command: ActuatorCommand) -> ActuatorCommand:
        """One blended step: the recovery law on ``meas``, then (1 - s) u_recovery + s u_law
        (:func:`autopilot.control.handover.blend_weight`; s = 0 at the first call)."""
        if math.isnan(self.t_blend0_s):
            self.t_blend0_s = meas.t_s
        rm = recovery_measurement(meas, q_wxyz)
        self._rstate, self.output = self.recovery.update(self._rstate, rm, RecoveryReference())
        s = handover.blend_weight(meas.t_s, self.t_blend0_s, self.handover.blend_s)
        return handover.blend_commands(self.output.command, law_command, s)
