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
  < 0.5 m/s, body rate < 0.5 rad/s) has held for ``settle_s``; then ``DONE``: the hand-over.

The recovery law needs the attitude as a quaternion: :func:`recovery_measurement` adapts the
autopilot's measurement and the HIL_STATE_QUATERNION quaternion (body FRD -> NED, w first, no
conversion). Pure: simulated time from the measurement, no I/O.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from autopilot.commander.events import INFO, NOTICE, Event, event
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
from glmav import frames
from glmav.config import require_positive
from glmav.params import VehicleParams
from glmav.signals import ActuatorCommand, Measurement, Vec3

__all__ = ["LaunchConfig", "LaunchPhase", "LaunchSequence", "recovery_measurement"]

STOPPED = ActuatorCommand(0.0, 0.0, 0.0, 0.0)


class LaunchPhase(enum.Enum):
    TUBE = "tube"
    BALLISTIC = "ballistic"
    RECOVER = "recover"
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
                 gains: RecoveryGains | None = None) -> None:
        self.config = LaunchConfig() if config is None else config
        self.config.validate()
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
        if stabilised(rm, c.tilt_max_rad, c.speed_max_m_s, c.rate_max_rad_s):
            if self._stable_since is None:
                self._stable_since = t
            if t - self._stable_since >= c.settle_s - 1e-9:
                self.phase, self.t_recovered_s = LaunchPhase.DONE, t
                self.recovery_point = (meas.p_ned_m, frames.euler_from_quat(rm.q_wxyz)[2])
                self._note(t, f"Recovered {t - self.t_apogee_s:.1f} s after deploy", NOTICE)
        else:
            self._stable_since = None
        return self.output.command
