"""The scenario's reference as a trajectory for the flight logic.

The paper's setting (airborne after the launch, armed, tracking one trajectory from time 0) is
``autopilot.commander.modes.FlightManager`` in TRAJECTORY mode, built with
:func:`scenario_trajectory`.
"""

from __future__ import annotations

from autopilot.navigation.reference import Trajectory, build_trajectory


def scenario_trajectory(scenario) -> Trajectory:
    """The trajectory named by a scenario's [reference] table (sitl.scenario.ReferenceConfig)."""
    ref = scenario.reference
    shape = {k: getattr(ref, k) for k in ("radius_m", "period_s", "speed_m_s", "altitude_m")
             if getattr(ref, k) is not None}
    return build_trajectory(ref.kind, ref.origin_ned_m, ref.yaw_rad, **shape)
