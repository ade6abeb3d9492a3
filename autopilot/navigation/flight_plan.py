"""The flight plan a vehicle starts with: start mode, reference trajectory, home.

Autopilot configuration, read from the plan part of a scenario file (``glmav.scenario_file``;
the world part is the simulator's) by :func:`load_flight_plan`, strictly through
``glmav.config``: unknown, missing or mistyped keys are ``ConfigError`` naming the file and the
key; the world's tables are skipped, any other top-level name is an unknown key.

Tables (SI, units in the key names)::

    name, description
    [home]      lat_deg, lon_deg, alt_m (AMSL), mag_field_ned_gauss (glmav.scenario_file.HomeConfig)
    [start]     mode = "airborne" (armed, tracking the reference from t = 0: the paper's setting
                after the launch) | "ground" (disarmed, waiting for commands) | "launch" (armed
                in the launch tube, motors stopped: autopilot.commander.launch flies the shot,
                the deployment and the recovery, then HOLD)
    [reference] kind (a trajectory name: "paper", "hover", "circle", ... validated by
                autopilot.navigation.reference), origin_ned_m, yaw_rad, and optional radius_m,
                period_s, speed_m_s, altitude_m

The paper's setting is ``autopilot.commander.modes.FlightManager`` in TRAJECTORY mode, built with
``airborne_start=plan.airborne_start`` and :func:`plan_trajectory`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from autopilot.navigation.reference import Trajectory, build_trajectory
from glmav.scenario_file import WORLD_KEYS, HomeConfig, load_part

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class StartConfig:
    mode: Literal["airborne", "ground", "launch"]


@dataclass(frozen=True)
class ReferenceConfig:
    kind: str
    origin_ned_m: Vec3 = (0.0, 0.0, 0.0)
    yaw_rad: float = 0.0
    radius_m: float | None = None
    period_s: float | None = None
    speed_m_s: float | None = None
    altitude_m: float | None = None

    def validate(self) -> None:
        if not self.kind.strip():
            raise ValueError("key 'kind': must name a trajectory")
        for name in ("radius_m", "period_s"):
            v = getattr(self, name)
            if v is not None and not v > 0.0:
                raise ValueError(f"key {name!r}: must be > 0, got {v!r}")


@dataclass(frozen=True)
class FlightPlan:
    name: str
    description: str
    home: HomeConfig
    start: StartConfig
    reference: ReferenceConfig

    @property
    def airborne_start(self) -> bool:
        """Armed and tracking the reference from the first step."""
        return self.start.mode == "airborne"

    @property
    def start_ned_m(self) -> Vec3:
        """Where the vehicle is at the simulator's first fix, NED about home: on the ground or
        in the launch tube (0, 0, 0); an airborne start at its reference's anchor (the paper's
        p0). The local origin is put where the fix says this point is
        (autopilot.navigation.origin)."""
        if self.airborne_start:
            return tuple(float(c) for c in self.reference.origin_ned_m)
        return (0.0, 0.0, 0.0)

    @property
    def launch_start(self) -> bool:
        """Armed in the launch tube: the launch sequence runs first."""
        return self.start.mode == "launch"


def load_flight_plan(name_or_path: str | Path) -> FlightPlan:
    """The flight plan of a packaged scenario by name ("scenario1" .. "scenario4", "ground",
    "hover", ...) or of a scenario file by path (glmav.scenario_file.scenario_path)."""
    return load_part(FlightPlan, name_or_path, WORLD_KEYS)


def plan_trajectory(plan: FlightPlan) -> Trajectory:
    """The trajectory named by the plan's [reference] table."""
    ref = plan.reference
    shape = {k: getattr(ref, k) for k in ("radius_m", "period_s", "speed_m_s", "altitude_m")
             if getattr(ref, k) is not None}
    return build_trajectory(ref.kind, ref.origin_ned_m, ref.yaw_rad, **shape)
