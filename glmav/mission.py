"""Mission items: the one item type, its limits and its validation (no file format, no wire).

A :class:`MissionItem` is a mission item as a ground station writes and sends it, in SI. Every
item is built by :func:`make_item` (the table formats: waypoint, takeoff, land with named
columns) or :func:`make_mavlink_item` (any supported command from its MAVLink number, frame and
seven parameters: the ``.plan`` and ``.waypoints`` files and the vehicle's mission protocol). Both
are the project's one mission-item validation: the mission files (``gcs_tools.plans``) turn an
:class:`ItemError` into ``FILE:LINE: field: problem``, the vehicle (``autopilot.mavlink.mission``)
into a MISSION_ACK result code from :attr:`ItemError.field`.

Commands (what PX4 v1.14 flies or accepts on a multicopter without camera or gimbal):

====================== ============================================================================
NAV_WAYPOINT 16        param1 hold s >= 0, param2 acceptance radius m >= 0 (0 = default), param4
                       yaw deg (NaN = keep); lat = lon = 0 in a global frame = here
NAV_LOITER_UNLIM 17    fly there and hold until told otherwise; param4 yaw; 0, 0 = here
NAV_LOITER_TIME 19     fly there and hold param1 s >= 0; 0, 0 = here
NAV_RETURN_TO_LAUNCH 20 return home and land (no position)
NAV_LAND 21            land at lat/lon (0, 0 = here); param4 yaw
NAV_TAKEOFF 22         climb to the altitude (> 0 above home) at the current position; param4 yaw
NAV_DELAY 93           hold where the vehicle is for param1 s >= 0 (-1, time of day: refused,
                       a simulation has no wall clock)
DO_JUMP 177            param1 target item (an index, not itself), param2 repeat count >= 0
DO_CHANGE_SPEED 178    param1 speed type 0-3, param2 m/s in (0, 20] (-1 no change, -2 default)
DO_SET_HOME 179        param1 1 = here, 0 = at the item's position
camera and gimbal      SET_CAMERA_MODE 530, DO_SET_CAM_TRIGG_DIST 206, IMAGE_START_CAPTURE 2000,
                       IMAGE_STOP_CAPTURE 2001, DO_DIGICAM_CONTROL 203, DO_MOUNT_CONTROL 205,
                       DO_GIMBAL_MANAGER_PITCHYAW 1000, VIDEO_START_CAPTURE 2500,
                       VIDEO_STOP_CAPTURE 2501: accepted, passed over in flight with a STATUSTEXT
====================== ============================================================================

Frames: positions in LOCAL_NED (1), GLOBAL (0, altitude AMSL), GLOBAL_RELATIVE_ALT (3);
GLOBAL_TERRAIN_ALT (10) is refused (no terrain data on this vehicle); items without a position
also take MISSION (2). Positions finite; latitude within +-90 deg, longitude within +-180 deg;
altitude above home within [0, 500] m (an AMSL altitude is checked once home is known:
:meth:`MissionItem.step`), a takeoff above 0; parameters finite where they mean something (NaN
only where MAVLink allows it); at most :data:`MAX_ITEMS` items. Per mission
(:func:`mission_problem`): positions all local or all global, jump targets in range.

The vehicle flies the same item resolved to local NED about home: :meth:`MissionItem.step` gives
that :class:`MissionStep`, the one place an item's frame is resolved for execution (lat = lon = 0
in a global frame: NaN N, E = the current position).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from pymavlink.dialects.v20 import common as mavlink

from glmav.frames import geodetic_to_ned
from glmav.signals import Vec3

M = mavlink
FRAMES = {"GLOBAL": M.MAV_FRAME_GLOBAL, "LOCAL_NED": M.MAV_FRAME_LOCAL_NED,
          "MISSION": M.MAV_FRAME_MISSION, "GLOBAL_RELATIVE_ALT": M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
          "GLOBAL_TERRAIN_ALT": M.MAV_FRAME_GLOBAL_TERRAIN_ALT}
# the wire's *_INT frames mean the same (MISSION_ITEM_INT scales x, y anyway)
FRAME_ALIASES = {M.MAV_FRAME_GLOBAL_INT: "GLOBAL",
                 M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: "GLOBAL_RELATIVE_ALT",
                 M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: "GLOBAL_TERRAIN_ALT"}
POSITION_FRAMES = ("LOCAL_NED", "GLOBAL", "GLOBAL_RELATIVE_ALT")
CAMERA_COMMANDS = ("SET_CAMERA_MODE", "DO_SET_CAM_TRIGG_DIST", "IMAGE_START_CAPTURE",
                   "IMAGE_STOP_CAPTURE", "DO_DIGICAM_CONTROL", "DO_MOUNT_CONTROL",
                   "DO_GIMBAL_MANAGER_PITCHYAW", "VIDEO_START_CAPTURE", "VIDEO_STOP_CAPTURE")
NAV_POSITION = ("NAV_WAYPOINT", "NAV_LOITER_UNLIM", "NAV_LOITER_TIME", "NAV_LAND",
                "NAV_TAKEOFF")
COMMANDS = {name: getattr(M, "MAV_CMD_" + name) for name in (
    "NAV_WAYPOINT", "NAV_LOITER_UNLIM", "NAV_LOITER_TIME", "NAV_RETURN_TO_LAUNCH", "NAV_LAND",
    "NAV_TAKEOFF", "NAV_DELAY", "DO_JUMP", "DO_CHANGE_SPEED", "DO_SET_HOME", *CAMERA_COMMANDS)}
TABLE_COMMANDS = ("NAV_WAYPOINT", "NAV_LAND", "NAV_TAKEOFF")  # the CSV / YAML columns
MAX_ITEMS = 500
ALT_MIN_M, ALT_MAX_M = 0.0, 500.0
MAX_SPEED_M_S = 20.0  # the vehicle's speed cap: speed items, DO_CHANGE_SPEED, speed limits
LOCAL_SCALE = 1e4  # MISSION_ITEM_INT x, y for local frames: metres * 1e4
GLOBAL_SCALE = 1e7  # MISSION_ITEM_INT x, y for global frames: degrees * 1e7
NAN4 = (math.nan,) * 4


class ItemError(ValueError):
    """An invalid mission item: which ``field`` (a file column name, e.g. ``x_m``, ``hold_s``,
    or ``param1``..``param4``, ``frame``, ``command``) and the ``problem`` in words."""

    def __init__(self, field: str, problem: str) -> None:
        self.field, self.problem = field, problem
        super().__init__(f"{field}: {problem}")


class MissionStep(NamedTuple):
    """One mission item as the vehicle flies it (:meth:`MissionItem.step`).

    ``command``: "WAYPOINT" | "TAKEOFF" | "LAND" | "LOITER_UNLIM" | "LOITER_TIME" |
    "RETURN_TO_LAUNCH" | "DELAY" | "DO_JUMP" | "DO_CHANGE_SPEED" | "DO_SET_HOME" | "CAMERA";
    NED target about home (NaN N/E = the current position; TAKEOFF uses only D; all NaN for
    items without a position), yaw (NaN = keep), hold time (WAYPOINT, LOITER_TIME, DELAY),
    acceptance radius (0 = the autopilot's default); ``jump_to``/``repeat`` (DO_JUMP),
    ``speed_m_s`` (DO_CHANGE_SPEED, NaN = no change, 0 = back to the default), ``name`` (the
    MAVLink command name, for messages)."""

    command: str
    p_ned_m: Vec3
    yaw_rad: float = math.nan
    hold_s: float = 0.0
    acceptance_radius_m: float = 0.0
    jump_to: int = -1
    repeat: int = 0
    speed_m_s: float = math.nan
    name: str = ""


@dataclass(frozen=True)
class MissionItem:
    """One mission item in SI. Local items have x/y/z (NED m), global ones lat/lon (rad) and
    alt (m above home, up; AMSL in the GLOBAL frame); the other three are None, and all six for
    an item without a position. yaw NaN = keep the current heading. ``params`` are param1..4 as
    sent (MAVLink units), ``raw_xyz`` params 5-7 of an item without a position (kept so that a
    download gives back what was uploaded)."""

    seq: int
    frame: str  # a FRAMES key
    command: str  # a COMMANDS key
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
    params: tuple = NAN4
    raw_xyz: tuple = (0.0, 0.0, 0.0)

    @property
    def has_position(self) -> bool:
        return self.x_m is not None or self.lat_rad is not None

    @property
    def here(self) -> bool:
        """A global item at lat = lon = 0: the vehicle's current position."""
        return self.lat_rad == 0.0 and self.lon_rad == 0.0

    @property
    def altitude_m(self) -> float:
        """Height above home (up) of a local or relative item (None without a position)."""
        if self.frame == "GLOBAL":
            raise ValueError("an AMSL (GLOBAL frame) altitude needs home: use altitude_above")
        return -self.z_m if self.frame == "LOCAL_NED" else self.alt_m

    def altitude_above(self, home_alt_m: float) -> float:
        """Height above a home at ``home_alt_m`` AMSL, whatever the frame."""
        return self.alt_m - home_alt_m if self.frame == "GLOBAL" else self.altitude_m

    def step(self, home=None, home_alt_m: float | None = None) -> MissionStep:
        """The item as flown: NED about ``home = (lat_rad, lon_rad, alt_m_amsl)`` (needed for a
        global item only), the local origin; relative altitudes are above ``home_alt_m`` (m
        AMSL; default ``home[2]``: home at the origin), as PX4 takes them above home. ItemError
        if an altitude is outside the limits above home."""
        name = self.command
        kind = _step_kind(name)
        p = self.params
        extra = {}
        if name == "DO_JUMP":
            extra = {"jump_to": int(p[0]), "repeat": int(p[1])}
        elif name == "DO_CHANGE_SPEED":
            s = p[1]
            extra = {"speed_m_s": 0.0 if s == -2.0 else (s if s > 0.0 else math.nan)}
        if not self.has_position:
            return MissionStep(kind, (math.nan,) * 3, self.yaw_rad, self.hold_s, 0.0, name=name,
                               **extra)
        if self.frame == "LOCAL_NED":
            ned = (self.x_m, self.y_m, self.z_m)
        else:
            if home is None:
                raise ValueError("a global mission item needs home")
            base = home[2] if home_alt_m is None else home_alt_m
            alt = self.altitude_above(base)
            if self.frame == "GLOBAL":
                _check_altitude(name, alt, "alt_m")
            if self.here:
                ned = (math.nan, math.nan, float(home[2] - (base + alt)))
            else:
                ned = tuple(float(c) for c in geodetic_to_ned(self.lat_rad, self.lon_rad,
                                                              base + alt, home))
        return MissionStep(kind, ned, self.yaw_rad, self.hold_s, self.acceptance_radius_m,
                           name=name, **extra)


def _step_kind(command: str) -> str:
    if command in CAMERA_COMMANDS:
        return "CAMERA"
    return command.removeprefix("NAV_")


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


def _check_altitude(command: str, altitude: float, name: str) -> None:
    if not ALT_MIN_M <= altitude <= ALT_MAX_M:
        raise ItemError(name, f"altitude {altitude:g} m above home is outside "
                              f"[{ALT_MIN_M:g}, {ALT_MAX_M:g}] m")
    if command == "NAV_TAKEOFF" and not altitude > 0.0:
        raise ItemError(name, "takeoff altitude must be above home")


def _frame_check(frame: str, positional: bool) -> None:
    if frame not in FRAMES:
        raise ItemError("frame", f"unsupported {frame}")
    if frame == "GLOBAL_TERRAIN_ALT" and positional:
        raise ItemError("frame", "GLOBAL_TERRAIN_ALT (10) needs terrain data and this vehicle "
                                 "has none: use 3 GLOBAL_RELATIVE_ALT")
    if positional and frame not in POSITION_FRAMES:
        raise ItemError("frame", f"{frame} has no position (use 3 GLOBAL_RELATIVE_ALT, "
                                 "0 GLOBAL or 1 LOCAL_NED)")


def _position(command: str, frame: str, pos, names) -> tuple[float, float, float]:
    a, b, c = (_finite(n, v) for n, v in zip(names, pos, strict=True))
    if frame != "LOCAL_NED":
        if not -90.0 <= a <= 90.0:
            raise ItemError(names[0], f"outside [-90, 90]: {a}")
        if not -180.0 <= b <= 180.0:
            raise ItemError(names[1], f"outside [-180, 180]: {b}")
    if frame == "GLOBAL":
        if not -1000.0 <= c <= 10000.0:
            raise ItemError(names[2], f"AMSL altitude {c:g} m is outside [-1000, 10000] m")
    else:
        _check_altitude(command, -c if frame == "LOCAL_NED" else c, names[2])
    return a, b, c


def _build(seq, frame, command, pos, yaw_rad, hold, accept, autocontinue, line, params,
           raw_xyz=(0.0, 0.0, 0.0)) -> MissionItem:
    local = frame == "LOCAL_NED"
    if pos is None:
        a = b = c = None
        loc = glob = False
    else:
        a, b, c = pos
        loc, glob = local, not local
    return MissionItem(
        seq=seq, frame=frame, command=command,
        x_m=a if loc else None, y_m=b if loc else None, z_m=c if loc else None,
        lat_rad=math.radians(a) if glob else None, lon_rad=math.radians(b) if glob else None,
        alt_m=c if glob else None, yaw_rad=yaw_rad, hold_s=hold, acceptance_radius_m=accept,
        autocontinue=bool(autocontinue), line=line, params=tuple(float(x) for x in params),
        raw_xyz=tuple(float(x) for x in raw_xyz))


def make_item(seq: int, frame: str, command: str, pos, yaw_deg, hold_s, acceptance_radius_m,
              autocontinue: bool = True, line: int = 0) -> MissionItem:
    """A waypoint, takeoff or land from named values (the CSV / YAML columns): ``pos`` is
    (x_m, y_m, z_m) NED for LOCAL_NED, (lat_deg, lon_deg, alt_m above home) for
    GLOBAL_RELATIVE_ALT. ItemError if bad."""
    if command not in TABLE_COMMANDS:
        raise ItemError("command", f"unsupported {command}")
    if frame not in ("LOCAL_NED", "GLOBAL_RELATIVE_ALT"):
        raise ItemError("frame", f"unsupported {frame}")
    names = ("x_m", "y_m", "z_m") if frame == "LOCAL_NED" else ("lat_deg", "lon_deg", "alt_m")
    pos = _position(command, frame, pos, names)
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
    params = (extra["hold_s"], extra["acceptance_radius_m"], 0.0, float(yaw_deg))
    return _build(seq, frame, command, pos, math.radians(float(yaw_deg)), extra["hold_s"],
                  extra["acceptance_radius_m"], autocontinue, line, params)


def frame_name(number: int) -> str:
    """The FRAMES name of a MAV_FRAME number (the *_INT aliases included); ItemError if none."""
    for name, num in FRAMES.items():
        if number == num:
            return name
    if number in FRAME_ALIASES:
        return FRAME_ALIASES[number]
    entry = M.enums["MAV_FRAME"].get(number) if isinstance(number, int) else None
    what = f"MAV_FRAME {number} ({entry.name})" if entry is not None else f"frame {number!r}"
    raise ItemError("frame", f"{what} not supported (3 GLOBAL_RELATIVE_ALT, 0 GLOBAL, "
                             "1 LOCAL_NED, 2 MISSION for items without a position)")


def command_name(number: int) -> str:
    """The COMMANDS name of a MAV_CMD number; ItemError naming the command if unsupported."""
    for name, num in COMMANDS.items():
        if number == num and not isinstance(number, bool):
            return name
    entry = M.enums["MAV_CMD"].get(number) if isinstance(number, int) else None
    what = f"MAV_CMD {number} ({entry.name})" if entry is not None else f"command {number!r}"
    raise ItemError("command", f"{what} not supported in a mission (see docs/mavlink.md)")


def _param(params, k: int, *, nan_ok: bool = False, name: str = "") -> float:
    v = params[k]
    if v is None:
        v = math.nan
    name = name or f"param{k + 1}"
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ItemError(name, f"not a number: {v!r}")
    if math.isnan(v):
        if not nan_ok:
            raise ItemError(name, "NaN not allowed here")
        return math.nan
    if math.isinf(v):
        raise ItemError(name, f"must be finite, got {v}")
    return float(v)


def _whole(v: float, name: str, lo: int, hi: int | None = None) -> int:
    if v != int(v) or v < lo or (hi is not None and v > hi):
        rng = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
        raise ItemError(name, f"must be an integer {rng}, got {v:g}")
    return int(v)


def make_mavlink_item(seq: int, frame: int, command: int, params, autocontinue: bool = True,
                      line: int = 0) -> MissionItem:
    """Any supported item from MAV_FRAME and MAV_CMD numbers and its seven parameters
    (``params[4:7]`` in degrees / metres, not scaled; None = NaN as QGC writes it). ItemError
    (module doc) if bad."""
    cmd = command_name(command)
    fname = frame_name(frame)
    p = list(params)
    if len(p) != 7:
        raise ItemError("params", f"expected 7 values, got {len(p)}")
    positional = cmd in NAV_POSITION or (cmd == "DO_SET_HOME" and p[0] == 0)
    _frame_check(fname, positional)
    yaw = hold = accept = 0.0
    yaw = math.nan
    kept = [_param(p, k, nan_ok=True) for k in range(4)]
    if cmd == "NAV_WAYPOINT":
        hold, accept = _param(p, 0, name="hold_s"), _param(p, 1, name="acceptance_radius_m")
        for name, v in (("hold_s", hold), ("acceptance_radius_m", accept)):
            if v < 0.0:
                raise ItemError(name, f"must be >= 0, got {v:g}")
        yaw = _param(p, 3, nan_ok=True)
    elif cmd in ("NAV_LOITER_UNLIM", "NAV_LAND", "NAV_TAKEOFF"):
        yaw = _param(p, 3, nan_ok=True)
    elif cmd in ("NAV_LOITER_TIME", "NAV_DELAY"):
        hold = _param(p, 0)
        if cmd == "NAV_DELAY" and hold == -1.0:
            raise ItemError("param1", "a time-of-day delay (-1) is not supported: the "
                                      "simulation has no wall clock; give seconds")
        if hold < 0.0:
            raise ItemError("param1", f"must be >= 0 s, got {hold:g}")
    elif cmd == "DO_JUMP":
        target = _whole(_param(p, 0), "param1", 0, MAX_ITEMS - 1)
        if target == seq:
            raise ItemError("param1", f"item {seq} jumps to itself")
        _whole(_param(p, 1), "param2", 0)
    elif cmd == "DO_CHANGE_SPEED":
        _whole(_param(p, 0), "param1", 0, 3)
        s = _param(p, 1)
        if s not in (-1.0, -2.0) and not 0.0 < s <= MAX_SPEED_M_S:
            raise ItemError("param2", f"speed {s:g} m/s outside (0, {MAX_SPEED_M_S:g}] "
                                      "(-1 no change, -2 default)")
    elif cmd == "DO_SET_HOME":
        _whole(_param(p, 0), "param1", 0, 1)
    yaw_rad = math.radians(yaw) if math.isfinite(yaw) else math.nan
    if positional:
        names = ("x_m", "y_m", "z_m") if fname == "LOCAL_NED" else ("lat_deg", "lon_deg",
                                                                     "alt_m")
        here = fname != "LOCAL_NED" and p[4] == 0 and p[5] == 0
        if here and cmd in ("NAV_WAYPOINT", "NAV_LOITER_UNLIM", "NAV_LOITER_TIME", "NAV_LAND",
                            "NAV_TAKEOFF"):
            pos = (0.0, 0.0, _position(cmd, fname, (1.0, 1.0, p[6]), names)[2])
        else:
            pos = _position(cmd, fname, p[4:7], names)
        return _build(seq, fname, cmd, pos, yaw_rad, hold, accept, autocontinue, line, kept)
    raw = tuple(math.nan if v is None else v for v in p[4:7])  # unused: NaN allowed
    for k, v in enumerate(raw):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isinf(v):
            raise ItemError(f"param{k + 5}", f"must be a number or NaN, got {v!r}")
    return _build(seq, fname, cmd, None, yaw_rad, hold, accept, autocontinue, line, kept, raw)


def mission_problem(items: list[MissionItem]) -> tuple[int, str, str] | None:
    """The first mission-level problem as (item index, field, problem), None if the mission is
    fine: more than MAX_ITEMS items, local and global positions mixed, a DO_JUMP target beyond
    the last item."""
    if len(items) > MAX_ITEMS:
        return MAX_ITEMS, "items", f"too many mission items ({len(items)} > {MAX_ITEMS})"
    first = next((it for it in items if it.has_position), None)
    for k, it in enumerate(items):
        if it.has_position and (it.frame == "LOCAL_NED") != (first.frame == "LOCAL_NED"):
            where = f" (line {first.line})" if first.line else f" (item {first.seq})"
            return k, "frame", f"{it.frame} mixed with {first.frame}{where}; use one frame"
        if it.command == "DO_JUMP" and int(it.params[0]) >= len(items):
            return k, "param1", (f"jump target {int(it.params[0])} beyond the last item "
                                 f"({len(items) - 1})")
    return None
