"""Flight logic: which reference the controller tracks and whether the motors run.

``TrajectoryFlight`` is the paper's setting: after the launch the vehicle is airborne, armed, and
tracks one trajectory from time 0 (the scenario's reference). The ground-station surface builds
richer flight logic (modes, missions, offboard, failsafes) on the same ``FlightLogic`` contract
(``autopilot.runtime.FlightLogic``).
"""

from __future__ import annotations

from autopilot.reference import Trajectory, build_trajectory
from glmav.signals import Measurement, Reference


class TrajectoryFlight:
    """Armed from the start (airborne scenarios) and tracking ``trajectory`` in simulated time.

    Safe state after a sim-link loss: hold the last measured position and heading."""

    def __init__(self, trajectory: Trajectory, armed: bool = True):
        self.trajectory = trajectory
        self._armed = armed
        self._last: Measurement | None = None
        self._hold: Reference | None = None

    def armed(self) -> bool:
        return self._armed

    def reference(self, meas: Measurement) -> Reference | None:
        if self._hold is not None:
            return self._hold
        return self.trajectory.sample(meas.t_s)

    def after_control(self, meas, out) -> None:
        self._last = meas

    def on_sim_link_lost(self) -> None:
        if self._last is not None and self._hold is None:
            self._hold = Reference.hold(self._last.p_ned_m, self._last.eta_rad[2])

    def on_sim_link_restored(self) -> None:
        return None  # keep holding: the trajectory's time has moved on


def scenario_trajectory(scenario) -> Trajectory:
    """The trajectory named by a scenario's [reference] table (sitl.scenario.ReferenceConfig)."""
    ref = scenario.reference
    shape = {k: getattr(ref, k) for k in ("radius_m", "period_s", "speed_m_s", "altitude_m")
             if getattr(ref, k) is not None}
    return build_trajectory(ref.kind, ref.origin_ned_m, ref.yaw_rad, **shape)
