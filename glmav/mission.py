"""Mission items: the one item type, its limits and its validation (no file format, no wire).

A :class:`MissionItem` is a mission item as a ground station writes and sends it, in SI. Every
item is built by :func:`make_item`, the project's one mission-item validation, used by the mission
files (``gcs_tools.plans.files``, which turns an :class:`ItemError` into ``FILE:LINE: field:
problem``) and by the vehicle's mission protocol (``autopilot.mavlink.mission``, which turns it
into a MISSION_ACK result code from :attr:`ItemError.field`).

Rules: supported commands NAV_WAYPOINT (16), NAV_LAND (21), NAV_TAKEOFF (22); frames LOCAL_NED (1)
and GLOBAL_RELATIVE_ALT (3); positions present and finite; latitude within +-90 deg, longitude
within +-180 deg; altitude above home within [0, 500] m, a takeoff above 0; yaw finite or NaN
(MAVLink allows NaN for all three commands); hold time and acceptance radius finite and >= 0, and
0 for takeoff/land (they have no such parameter); at most :data:`MAX_ITEMS` items in a mission.

The vehicle flies the same item resolved to local NED about home: :meth:`MissionItem.step` gives
that :class:`MissionStep`, the one place an item's frame is resolved for execution (a global
NAV_LAND at lat = lon = 0 lands at the current position: NaN N, E).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from pymavlink.dialects.v20 import common as mavlink

from glmav.frames import geodetic_to_ned
from glmav.signals import Vec3

FRAMES = {"LOCAL_NED": mavlink.MAV_FRAME_LOCAL_NED,
          "GLOBAL_RELATIVE_ALT": mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT}
COMMANDS = {"NAV_WAYPOINT": mavlink.MAV_CMD_NAV_WAYPOINT, "NAV_LAND": mavlink.MAV_CMD_NAV_LAND,
            "NAV_TAKEOFF": mavlink.MAV_CMD_NAV_TAKEOFF}
MAX_ITEMS = 500
ALT_MIN_M, ALT_MAX_M = 0.0, 500.0
LOCAL_SCALE = 1e4  # MISSION_ITEM_INT x, y for local frames: metres * 1e4
GLOBAL_SCALE = 1e7  # MISSION_ITEM_INT x, y for global frames: degrees * 1e7


class ItemError(ValueError):
    """An invalid mission item: which ``field`` (a file column name, e.g. ``x_m``, ``hold_s``)
    and the ``problem`` in words."""

    def __init__(self, field: str, problem: str) -> None:
        self.field, self.problem = field, problem
        super().__init__(f"{field}: {problem}")


class MissionStep(NamedTuple):
    """One mission item as the vehicle flies it (:meth:`MissionItem.step`): command "WAYPOINT" |
    "TAKEOFF" | "LAND", NED target about home (NaN N/E = the current position; TAKEOFF uses only
    D), yaw (NaN = keep), hold time, acceptance radius (0 = the autopilot's default)."""

    command: str
    p_ned_m: Vec3
    yaw_rad: float = math.nan
    hold_s: float = 0.0
    acceptance_radius_m: float = 0.0


@dataclass(frozen=True)
class MissionItem:
    """One mission item in SI. Local items have x/y/z (NED m), global ones lat/lon (rad) and
    alt (m above home, up); the other three are None. yaw NaN = keep the current heading."""

    seq: int
    frame: str  # "LOCAL_NED" | "GLOBAL_RELATIVE_ALT"
    command: str  # "NAV_WAYPOINT" | "NAV_TAKEOFF" | "NAV_LAND"
    x_m: float | None
    y_m: float | None
    z_m: float | None
    lat_rad: float | None
    lon_rad: float | None
    alt_m: float | None
    yaw_rad: float
    hold_s: float
    acceptance_radius_m: float
    autocontinue: bool = True
    line: int = 0  # where it was defined in its file (0: not from a file)

    @property
    def altitude_m(self) -> float:
        """Height above home (up), whatever the frame."""
        return -self.z_m if self.frame == "LOCAL_NED" else self.alt_m

    def step(self, home=None) -> MissionStep:
        """The item as flown: NED about ``home = (lat_rad, lon_rad, alt_m_amsl)`` (needed for a
        global item only)."""
        if self.frame == "LOCAL_NED":
            ned = (self.x_m, self.y_m, self.z_m)
        elif self.command == "NAV_LAND" and self.lat_rad == 0.0 and self.lon_rad == 0.0:
            ned = (math.nan, math.nan, -self.alt_m)
        else:
            if home is None:
                raise ValueError("a global mission item needs home")
            ned = tuple(float(c) for c in geodetic_to_ned(self.lat_rad, self.lon_rad,
                                                          home[2] + self.alt_m, home))
        return MissionStep(self.command.removeprefix("NAV_"), ned, self.yaw_rad, self.hold_s,
                           self.acceptance_radius_m)


def _finite(name, v) -> float:
    if v is None:
        raise ItemError(name, "missing")
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ItemError(name, f"not a number: {v!r}")
    if math.isnan(v):
        raise ItemError(name, "NaN not allowed here")
    if math.isinf(v):
        raise ItemError(name, f"must be finite, got {v}")
    return float(v)


def make_item(seq: int, frame: str, command: str, pos, yaw_deg, hold_s, acceptance_radius_m,
              autocontinue: bool = True, line: int = 0) -> MissionItem:
    """Validate one item's fields (module doc) and build it; ``pos`` is (x_m, y_m, z_m) NED for
    LOCAL_NED, (lat_deg, lon_deg, alt_m above home) for GLOBAL_RELATIVE_ALT. ItemError if bad."""
    if command not in COMMANDS:
        raise ItemError("command", f"unsupported {command}")
    if frame not in FRAMES:
        raise ItemError("frame", f"unsupported {frame}")
    names = ("x_m", "y_m", "z_m") if frame == "LOCAL_NED" else ("lat_deg", "lon_deg", "alt_m")
    a, b, c = (_finite(n, v) for n, v in zip(names, pos, strict=True))
    if frame == "GLOBAL_RELATIVE_ALT":
        if not -90.0 <= a <= 90.0:
            raise ItemError("lat_deg", f"outside [-90, 90]: {a}")
        if not -180.0 <= b <= 180.0:
            raise ItemError("lon_deg", f"outside [-180, 180]: {b}")
    altitude = -c if frame == "LOCAL_NED" else c
    if not ALT_MIN_M <= altitude <= ALT_MAX_M:
        raise ItemError(names[2], f"altitude {altitude:g} m above home is outside "
                                  f"[{ALT_MIN_M:g}, {ALT_MAX_M:g}] m")
    if command == "NAV_TAKEOFF" and not altitude > 0.0:
        raise ItemError(names[2], "takeoff altitude must be above home")
    if yaw_deg is None:
        yaw_deg = math.nan
    if not isinstance(yaw_deg, (int, float)) or math.isinf(yaw_deg):
        raise ItemError("yaw_deg", f"must be finite or NaN, got {yaw_deg!r}")
    extra = {}
    for name, v in (("hold_s", hold_s), ("acceptance_radius_m", acceptance_radius_m)):
        v = _finite(name, v)
        if v < 0.0:
            raise ItemError(name, f"must be >= 0, got {v:g}")
        if v != 0.0 and command != "NAV_WAYPOINT":
            raise ItemError(name, f"{command} has no such parameter (must be 0)")
        extra[name] = v
    local = frame == "LOCAL_NED"
    return MissionItem(
        seq=seq, frame=frame, command=command,
        x_m=a if local else None, y_m=b if local else None, z_m=c if local else None,
        lat_rad=None if local else math.radians(a), lon_rad=None if local else math.radians(b),
        alt_m=None if local else c, yaw_rad=math.radians(float(yaw_deg)),
        hold_s=extra["hold_s"], acceptance_radius_m=extra["acceptance_radius_m"],
        autocontinue=bool(autocontinue), line=line)
