"""Mission files -> a validated :class:`Plan` (mission items in SI, fence, rally points, home)
-> MISSION_ITEM_INT messages of each mission type.

Sources (:func:`load_plan_file` picks by suffix; :func:`load_plan` gives the mission items):

- QGroundControl ``.plan`` (JSON): ``mission.items``; each ``SimpleItem`` gives ``command``,
  ``frame``, ``params`` (7 values, ``null`` = NaN as QGC writes it), ``doJumpId`` and
  ``autoContinue``; a DO_JUMP's param1 is the ``doJumpId`` of its target (as QGC writes it),
  converted to the item index. A ``ComplexItem`` (``survey``, ``CorridorScan``,
  ``StructureScan``) is flown from the SimpleItems QGC stored in it
  (``TransectStyleComplexItem.Items``, or ``Items``), in order, not regenerated; one that stores
  none is refused. ``geoFence`` (``circles``, ``polygons``, inclusion or exclusion) and
  ``rallyPoints`` are read for their mission types, ``plannedHomePosition`` as the home.
- ``QGC WPL 110`` (``.waypoints``, Mission Planner / MAVProxy): tab-separated ``seq current
  frame command p1 p2 p3 p4 lat lon alt autocontinue``; line 0 is the home (not an item), the
  items are the lines after it (a DO_JUMP's param1 is a file seq: item = seq - 1). Frames 0
  (GLOBAL, AMSL), 3 (relative) and 2 (items without a position); 10 (terrain) is refused: this
  vehicle has no terrain data. A takeoff or waypoint at lat = lon = 0 flies "here".
- CSV with a header line; blank lines and lines starting with ``#`` are ignored. Columns (any
  order; unknown columns are errors):

  ===================== ======== ==================================================================
  ``x_m,y_m,z_m``       one set  LOCAL_NED position (m, NED: z down, origin = home)
  ``lat_deg,lon_deg,``  required GLOBAL_RELATIVE_ALT position (deg; ``alt_m`` above home, up)
  ``alt_m``
  ``command``           optional ``WAYPOINT`` (default), ``TAKEOFF``, ``LAND`` (``NAV_`` prefix ok)
  ``yaw_deg``           optional heading; empty or ``nan`` = unchanged (MAVLink param4 NaN)
  ``hold_s``            optional hold time at a waypoint, default 0
  ``acceptance_radius_m`` opt.   waypoint acceptance radius, default 0 = the autopilot's default
  ``seq``               optional checked only: unique and increasing; items are numbered 0..N-1
  ===================== ======== ==================================================================

  The same columns as a YAML list of mappings: :mod:`gcs_tools.plans.yaml_missions`
  (``.yaml``/``.yml``).

  There is no time column: timed references are the reference generator's business, not a
  mission's (a mission says where, ``hold_s`` says how long).

Validation (everything is checked before anything is sent; the first problem raises
:class:`PlanError` with one line ``FILE:LINE: field: problem``, LINE being the item's line): each
item by :func:`glmav.mission.make_mavlink_item` / :func:`glmav.mission.make_item` (supported
commands and frames, positions, altitude, parameters: the rules are in :mod:`glmav.mission`); per
mission: at least one item, :func:`glmav.mission.mission_problem`, no duplicate sequence numbers
(``doJumpId`` or ``seq``); the fence as the vehicle checks it (:func:`glmav.fence.areas_from_items`)
and the mission's path inside it (:func:`check_fence`: the distance and the fence in the message).
"""

from __future__ import annotations

import csv
import json
import json.decoder
import json.scanner
import math
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.plans.table import (
    CSV_COLUMNS,
    PlanError,
    items_from_table,
    make_item,
    validate_mission,
)
from gcs_tools.plans.yaml_missions import parse_yaml
from glmav import fence as glmav_fence
from glmav.fence import FenceError, areas_from_items, path_violation
from glmav.frames import geodetic_to_ned, ned_to_geodetic
from glmav.mission import (
    COMMANDS,
    FRAMES,
    GLOBAL_SCALE,
    LOCAL_SCALE,
    ItemError,
    MissionItem,
    make_mavlink_item,
)

__all__ = ["CSV_COLUMNS", "PlanError", "make_item", "Plan", "FenceShape", "RallyPoint",
           "load_plan", "load_plan_file", "items_to_mavlink", "fence_to_mavlink",
           "rally_to_mavlink", "check_fence", "GLOBAL_SCALE", "LOCAL_SCALE", "MissionItem"]

M = mavlink
_INT32 = 2**31 - 1
COMPLEX_KINDS = ("survey", "CorridorScan", "StructureScan")


@dataclass(frozen=True)
class FenceShape:
    """A geofence area as drawn: ``kind`` "polygon" (``points`` = vertices) or "circle"
    (``points`` = (center,), ``radius_m``), (lat_deg, lon_deg) each; ``line`` in its file."""

    kind: str
    inclusion: bool
    points: tuple
    radius_m: float = 0.0
    line: int = 0


@dataclass(frozen=True)
class RallyPoint:
    """A rally point: degrees, altitude above home (m)."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    line: int = 0


@dataclass
class Plan:
    """A mission file's content: items, fence, rally points, home = (lat_deg, lon_deg, alt_m
    AMSL) or None (CSV, YAML)."""

    items: list[MissionItem]
    fence: list[FenceShape] = field(default_factory=list)
    rally: list[RallyPoint] = field(default_factory=list)
    home: tuple[float, float, float] | None = None
    file: str = ""


# --- QGroundControl .plan ----------------------------------------------------------------------


class _LineDict(dict):
    """A JSON object that remembers the line of its opening brace."""

    line = 1


def _json_with_lines(text: str):
    """json.loads, but every object is a _LineDict carrying its line number."""
    dec = json.JSONDecoder()
    base = json.decoder.JSONObject

    def parse_object(s_and_end, *args, **kwargs):
        s, end = s_and_end
        obj, new_end = base(s_and_end, *args, **kwargs)
        d = _LineDict(obj)
        d.line = s.count("\n", 0, end) + 1
        return d, new_end

    dec.parse_object = parse_object
    dec.scan_once = json.scanner.py_make_scanner(dec)
    return dec.decode(text)


def _item(file, line: int, seq: int, frame, command, params, autocontinue) -> MissionItem:
    try:
        return make_mavlink_item(seq, frame, command, params, autocontinue, line)
    except ItemError as exc:
        raise PlanError(file, line, exc.field, exc.problem) from None


def _simple_items(file, raw, parent_line: int) -> list[tuple[dict, int]]:
    """The SimpleItems of ``mission.items`` in flight order: complex items expanded into the
    items QGC stored in them."""
    out = []
    for obj in raw:
        line = getattr(obj, "line", parent_line)
        if not isinstance(obj, dict):
            raise PlanError(file, line, "item", "not a JSON object")
        kind = obj.get("type")
        if kind == "ComplexItem":
            name = obj.get("complexItemType", "")
            inner = obj.get("TransectStyleComplexItem", {})
            stored = inner.get("Items") if isinstance(inner, dict) else None
            stored = obj.get("Items") if stored is None else stored
            if name not in COMPLEX_KINDS:
                raise PlanError(file, line, "complexItemType",
                                f"{name!r} not supported ({', '.join(COMPLEX_KINDS)})")
            if not isinstance(stored, list) or not stored:
                raise PlanError(file, line, "type", f"ComplexItem {name!r} stores no flight "
                                                    "items (TransectStyleComplexItem.Items): "
                                                    "save the plan again with QGroundControl")
            for sub in stored:
                if isinstance(sub, dict) and sub.get("type") == "ComplexItem":
                    raise PlanError(file, getattr(sub, "line", line), "type",
                                    "a ComplexItem inside a ComplexItem")
            out += _simple_items(file, stored, line)
            continue
        if kind != "SimpleItem":
            raise PlanError(file, line, "type", f"expected SimpleItem or ComplexItem, got "
                                                f"{kind!r}")
        out.append((obj, line))
    return out


def _coord(file, line, where, v, n=2) -> tuple:
    if not isinstance(v, list) or len(v) < n or not all(
            isinstance(c, (int, float)) and not isinstance(c, bool) for c in v[:n]):
        raise PlanError(file, line, where, f"expected [lat, lon{', alt' if n == 3 else ''}]")
    return tuple(float(c) for c in v[:n])


def _geofence(file, top) -> list[FenceShape]:
    gf = top.get("geoFence")
    if gf is None:
        return []
    if not isinstance(gf, dict):
        raise PlanError(file, top.line, "geoFence", "not a JSON object")
    shapes = []
    for obj in gf.get("polygons", []):
        line = getattr(obj, "line", gf.line)
        poly = obj.get("polygon") if isinstance(obj, dict) else None
        if not isinstance(poly, list):
            raise PlanError(file, line, "geoFence.polygons", "expected {polygon: [[lat, lon], "
                                                             "...], inclusion}")
        pts = tuple(_coord(file, line, "polygon", v) for v in poly)
        if len(pts) < 3:
            raise PlanError(file, line, "polygon", f"needs at least 3 vertices, got {len(pts)}")
        shapes.append(FenceShape("polygon", bool(obj.get("inclusion", True)), pts, line=line))
    for obj in gf.get("circles", []):
        line = getattr(obj, "line", gf.line)
        c = obj.get("circle") if isinstance(obj, dict) else None
        if not isinstance(c, dict):
            raise PlanError(file, line, "geoFence.circles", "expected {circle: {center, "
                                                            "radius}, inclusion}")
        r = c.get("radius")
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not r > 0:
            raise PlanError(file, line, "radius", f"must be > 0 m, got {r!r}")
        shapes.append(FenceShape("circle", bool(obj.get("inclusion", True)),
                                 (_coord(file, line, "center", c.get("center")),), float(r),
                                 line))
    return shapes


def _rally(file, top) -> list[RallyPoint]:
    rp = top.get("rallyPoints")
    if rp is None:
        return []
    pts = rp.get("points", []) if isinstance(rp, dict) else None
    if not isinstance(pts, list):
        raise PlanError(file, getattr(rp, "line", top.line), "rallyPoints", "expected points")
    out = []
    for v in pts:
        lat, lon, alt = _coord(file, rp.line, "rallyPoints.points", v, 3)
        if not (-90 <= lat <= 90 and -180 <= lon <= 180 and 0 <= alt <= 500):
            raise PlanError(file, rp.line, "rallyPoints.points", f"bad point {v}")
        out.append(RallyPoint(lat, lon, alt, rp.line))
    return out


def parse_qgc_plan_file(path) -> Plan:
    """A QGroundControl ``.plan`` file, validated (see module doc)."""
    file = Path(path)
    try:
        top = _json_with_lines(file.read_text())
    except json.JSONDecodeError as exc:
        raise PlanError(file, exc.lineno, "json", exc.msg) from None
    if not isinstance(top, dict) or top.get("fileType", "Plan") != "Plan":
        raise PlanError(file, 1, "fileType", "not a QGroundControl plan (fileType 'Plan')")
    mission = top.get("mission")
    if not isinstance(mission, dict):
        raise PlanError(file, top.line, "mission", "missing")
    raw = mission.get("items")
    if not isinstance(raw, list):
        raise PlanError(file, mission.line, "mission.items", "missing or not a list")
    simple = _simple_items(file, raw, mission.line)
    ids: list[tuple[int, int]] = []
    index_of: dict = {}
    for k, (obj, line) in enumerate(simple):
        if "doJumpId" in obj:
            ids.append((obj["doJumpId"], line))
            index_of.setdefault(obj["doJumpId"], k)
    items = []
    for k, (obj, line) in enumerate(simple):
        for key in ("command", "frame", "params"):
            if key not in obj:
                raise PlanError(file, line, key, "missing")
        params = obj["params"]
        if not isinstance(params, list) or len(params) != 7:
            raise PlanError(file, line, "params", "expected a list of 7 values")
        if obj["command"] == M.MAV_CMD_DO_JUMP:
            target = params[0]
            if target not in index_of:
                raise PlanError(file, line, "param1", f"DO_JUMP target doJumpId {target!r} "
                                                      "is not an item of this plan")
            params = [index_of[target], *params[1:]]
        items.append(_item(file, line, k, obj["frame"], obj["command"], params,
                           obj.get("autoContinue", True)))
    validate_mission(file, items, ids)
    home = mission.get("plannedHomePosition")
    home = None if home is None else _coord(file, mission.line, "plannedHomePosition", home, 3)
    plan = Plan(items, _geofence(file, top), _rally(file, top), home, str(file))
    check_fence(plan)
    return plan


# --- QGC WPL 110 (.waypoints) --------------------------------------------------------------------


WPL_HEADER = "QGC WPL 110"


def parse_waypoints(path) -> Plan:
    """A ``QGC WPL 110`` file (module doc): line 0 = home, the rest items."""
    file = Path(path)
    lines = file.read_text().splitlines()
    if not lines or not lines[0].strip().startswith("QGC WPL"):
        raise PlanError(file, 1, "header", f"not a waypoint file (expected {WPL_HEADER!r})")
    if lines[0].split()[2:3] != ["110"]:
        raise PlanError(file, 1, "header", f"version {lines[0].strip()!r} not supported "
                                           f"({WPL_HEADER})")
    rows = []
    for n, text in enumerate(lines[1:], start=2):
        if not text.strip():
            continue
        cells = text.split("\t") if "\t" in text else text.split()
        if len(cells) != 12:
            raise PlanError(file, n, "row", f"expected 12 fields, got {len(cells)}")
        try:
            seq, cur, frame, cmd = (int(c) for c in cells[:4])
            vals = [float(c) for c in cells[4:11]]
            auto = int(cells[11])
        except ValueError as exc:
            raise PlanError(file, n, "row", f"not a number: {exc}") from None
        rows.append((n, seq, cur, frame, cmd, vals, auto))
    if not rows:
        raise PlanError(file, 1, "items", "no home line")
    n0, seq0, _, _, _, hv, _ = rows[0]
    if seq0 != 0:
        raise PlanError(file, n0, "seq", f"the first line is the home (seq 0), got seq {seq0}")
    home = (hv[4], hv[5], hv[6])
    items = []
    for k, (n, seq, _cur, frame, cmd, vals, auto) in enumerate(rows[1:]):
        if seq != k + 1:
            raise PlanError(file, n, "seq", f"expected {k + 1}, got {seq}")
        if cmd == M.MAV_CMD_DO_JUMP:
            vals = [vals[0] - 1, *vals[1:]]  # file seq (home = 0) -> item index
        items.append(_item(file, n, k, frame, cmd, vals, bool(auto)))
    validate_mission(file, items, [])
    return Plan(items, home=home, file=str(file))


# --- CSV ---------------------------------------------------------------------------------------


def read_csv_table(file: Path, columns) -> tuple[int, list[str], list[tuple[int, dict]]]:
    """A CSV file with a header as (header line, header, [(line, {column: text})]): blank lines
    and ``#`` comments skipped; an empty file, a column not in ``columns``, a duplicate column
    or a row of the wrong width is a PlanError."""
    rows = [(k + 1, line) for k, line in enumerate(file.read_text().splitlines())
            if line.strip() and not line.lstrip().startswith("#")]
    if not rows:
        raise PlanError(file, 1, "header", "empty file")
    hline, htext = rows[0]
    header = [h.strip() for h in next(csv.reader([htext]))]
    if len(set(header)) != len(header):
        raise PlanError(file, hline, "header", "duplicate column")
    for h in header:
        if h not in columns:
            raise PlanError(file, hline, h or "header", f"unknown column (known: "
                                                        f"{', '.join(columns)})")
    table = []
    for line, text in rows[1:]:
        cells = next(csv.reader([text]))
        if len(cells) != len(header):
            raise PlanError(file, line, "row", f"expected {len(header)} fields, got {len(cells)}")
        table.append((line, dict(zip(header, cells, strict=True))))
    return hline, header, table


def parse_csv(path) -> list[MissionItem]:
    """Items of a mission CSV file, validated (columns in the module doc)."""
    file = Path(path)
    return items_from_table(file, *read_csv_table(file, CSV_COLUMNS))


def load_plan_file(path) -> Plan:
    """Parse and validate a mission file by its suffix: ``.plan`` (or ``.json``), ``.waypoints``,
    ``.csv``, ``.yaml``."""
    p = Path(path)
    if not p.is_file():
        raise PlanError(p, 0, "file", "not found")
    suffix = p.suffix.lower()
    if suffix in (".plan", ".json"):
        return parse_qgc_plan_file(p)
    if suffix == ".waypoints":
        return parse_waypoints(p)
    if suffix == ".csv":
        return Plan(parse_csv(p), file=str(p))
    if suffix in (".yaml", ".yml"):
        return Plan(parse_yaml(p), file=str(p))
    raise PlanError(p, 0, "file", f"unknown mission file type {suffix!r} "
                                  "(use .plan, .waypoints, .csv or .yaml)")


def load_plan(path) -> list[MissionItem]:
    """The validated mission items of a mission file (:func:`load_plan_file`)."""
    return load_plan_file(path).items


def _json_value(v):
    if isinstance(v, float) and math.isnan(v):
        return None
    if isinstance(v, tuple):
        return [_json_value(c) for c in v]
    return v


def items_to_json(items: list[MissionItem]) -> list[dict]:
    """Items as JSON-ready dicts (NaN -> None), e.g. for golden files."""
    return [{k: _json_value(v) for k, v in asdict(it).items()} for it in items]


# --- the fence ---------------------------------------------------------------------------------


def _origin(plan: Plan):
    """The local frame of a plan's checks: its home, else its first fence point."""
    if plan.home is not None:
        return math.radians(plan.home[0]), math.radians(plan.home[1]), plan.home[2]
    lat, lon = plan.fence[0].points[0]
    return math.radians(lat), math.radians(lon), 0.0


def fence_areas(plan: Plan, home) -> tuple:
    """The plan's fence as glmav.fence areas about ``home`` (rad, rad, m), checked as the
    vehicle checks an upload (PlanError at the shape's line)."""
    def to_ne(lat, lon):
        ned = geodetic_to_ned(math.radians(lat), math.radians(lon), home[2], home)
        return float(ned[0]), float(ned[1])
    msgs = fence_to_mavlink(plan.fence, 0, 0)
    rows = [(m.command, m.param1, m.x / GLOBAL_SCALE, m.y / GLOBAL_SCALE) for m in msgs]
    try:
        return areas_from_items(rows, to_ne)
    except FenceError as exc:
        line = _fence_item_lines(plan.fence)[exc.index]
        raise PlanError(plan.file, line, exc.field, exc.problem) from None


def _fence_item_lines(shapes) -> list[int]:
    return [s.line for s in shapes for _ in (s.points if s.kind == "polygon" else (0,))]


def check_fence(plan: Plan) -> None:
    """Refuse a plan whose mission would leave its own geofence: PlanError at the line of the
    item that is outside, or that ends the leg that crosses out, with the distance and the
    fence area (its kind, number and line)."""
    if not plan.fence:
        return
    home = _origin(plan)
    areas = fence_areas(plan, home)
    pts, owners = [], []
    for it in plan.items:
        if not it.has_position or it.command == "NAV_TAKEOFF":
            continue
        step = it.step(home)
        if not (math.isfinite(step.p_ned_m[0]) and math.isfinite(step.p_ned_m[1])):
            continue
        pts.append(step.p_ned_m)
        owners.append(it)
    bad = path_violation(areas, pts)
    if bad is None:
        return
    k, q, dist, area = bad
    shape = plan.fence[area.index]
    where = "outside" if area.inclusion else "inside"
    if k < 0:
        it, what = owners[0], f"item {owners[0].seq}"
    else:
        it, what = owners[k + 1], f"leg from item {owners[k].seq} to item {owners[k + 1].seq}"
    raise PlanError(plan.file, it.line, "geoFence",
                    f"{what} goes {dist:.1f} m {where} the {area.label} (line {shape.line})")


# --- to MAVLink --------------------------------------------------------------------------------


def _int32(v: float, what: str) -> int:
    r = int(round(v))
    if not -_INT32 <= r <= _INT32:
        raise ValueError(f"{what} out of int32 range: {v}")
    return r


def _positional_xyz(it: MissionItem, f: str, home):
    if f == "LOCAL_NED":
        if it.frame == "LOCAL_NED":
            ned = (it.x_m, it.y_m, it.z_m)
        else:
            ned = tuple(geodetic_to_ned(it.lat_rad, it.lon_rad,
                                        home[2] + it.altitude_above(home[2]), home))
        return _int32(ned[0] * LOCAL_SCALE, "x"), _int32(ned[1] * LOCAL_SCALE, "y"), ned[2]
    if it.frame == "LOCAL_NED":
        lat, lon, amsl = ned_to_geodetic((it.x_m, it.y_m, it.z_m), home)
        alt = amsl if f == "GLOBAL" else amsl - home[2]
    else:
        lat, lon = it.lat_rad, it.lon_rad
        alt = it.alt_m if f == it.frame else (it.alt_m - home[2] if it.frame == "GLOBAL"
                                              else it.alt_m + home[2])
    x = _int32(math.degrees(lat) * GLOBAL_SCALE, "lat")
    y = _int32(math.degrees(lon) * GLOBAL_SCALE, "lon")
    return x, y, alt


def items_to_mavlink(items, target_system: int, target_component: int, home=None, *,
                     frame: str | None = None) -> list:
    """MISSION_ITEM_INT messages (pymavlink) of ``items``, seq 0..N-1, first one current.

    LOCAL_NED: x, y = metres * 1e4 (int), z = metres (NED, down); global frames: x, y =
    degrees * 1e7, z = metres above home (up; AMSL in GLOBAL). param1..4 as the item gives them
    (a waypoint's hold s, acceptance radius m, -, yaw deg; NaN = unchanged). ``frame`` converts
    every positional item to that frame about ``home = (lat_rad, lon_rad, alt_m_amsl)``, the
    local origin; ``home`` is only needed for a conversion. Raises ValueError on a conversion
    without home.
    """
    out = []
    for k, it in enumerate(items):
        f = (frame or it.frame) if it.has_position else it.frame
        if f not in FRAMES:
            raise ValueError(f"unknown frame {f!r}")
        if f != it.frame and home is None:
            raise ValueError(f"converting {it.frame} to {f} needs home")
        if it.has_position:
            x, y, z = _positional_xyz(it, f, home)
        else:
            scale = LOCAL_SCALE if f == "LOCAL_NED" else GLOBAL_SCALE
            x, y = (0 if math.isnan(v) else _int32(v * scale, "xy") for v in it.raw_xyz[:2])
            z = it.raw_xyz[2]
        p1, p2, p3, p4 = it.params
        out.append(M.MAVLink_mission_item_int_message(
            target_system, target_component, k, FRAMES[f], COMMANDS[it.command],
            1 if k == 0 else 0, int(it.autocontinue), p1, p2, p3, p4, x, y, float(z),
            M.MAV_MISSION_TYPE_MISSION))
    return out


def fence_to_mavlink(shapes, target_system: int, target_component: int) -> list:
    """MISSION_ITEM_INT messages of mission type FENCE: each polygon as its vertices
    (NAV_FENCE_POLYGON_VERTEX_INCLUSION/EXCLUSION, param1 = vertex count), each circle as one
    NAV_FENCE_CIRCLE_INCLUSION/EXCLUSION (param1 = radius m), frame GLOBAL."""
    rows = []
    for s in shapes:
        if s.kind == "polygon":
            cmd = glmav_fence.POLYGON_INCLUSION if s.inclusion else glmav_fence.POLYGON_EXCLUSION
            rows += [(cmd, float(len(s.points)), lat, lon) for lat, lon in s.points]
        else:
            cmd = glmav_fence.CIRCLE_INCLUSION if s.inclusion else glmav_fence.CIRCLE_EXCLUSION
            rows.append((cmd, s.radius_m, *s.points[0]))
    return [M.MAVLink_mission_item_int_message(
        target_system, target_component, k, M.MAV_FRAME_GLOBAL, cmd, 0, 1, p1, 0.0, 0.0, 0.0,
        _int32(lat * GLOBAL_SCALE, "lat"), _int32(lon * GLOBAL_SCALE, "lon"), 0.0,
        M.MAV_MISSION_TYPE_FENCE) for k, (cmd, p1, lat, lon) in enumerate(rows)]


def rally_to_mavlink(points, target_system: int, target_component: int) -> list:
    """MISSION_ITEM_INT messages of mission type RALLY (NAV_RALLY_POINT, relative altitude)."""
    return [M.MAVLink_mission_item_int_message(
        target_system, target_component, k, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        M.MAV_CMD_NAV_RALLY_POINT, 0, 1, 0.0, 0.0, 0.0, 0.0,
        _int32(p.lat_deg * GLOBAL_SCALE, "lat"), _int32(p.lon_deg * GLOBAL_SCALE, "lon"),
        float(p.alt_m), M.MAV_MISSION_TYPE_RALLY) for k, p in enumerate(points)]


def main(argv=None) -> int:
    """``python -m gcs_tools.plans.files FILE...``: validate mission files; 2 on the first error."""
    args = sys.argv[1:] if argv is None else list(argv)
    if not args:
        print("usage: python -m gcs_tools.plans.files FILE...", file=sys.stderr)
        return 2
    for a in args:
        try:
            plan = load_plan_file(a)
        except PlanError as exc:
            print(exc, file=sys.stderr)
            return 2
        items = plan.items
        frame = next((it.frame for it in items if it.has_position), items[0].frame)
        extra = "".join(f", {n} {what}" for n, what in ((len(plan.fence), "fence areas"),
                                                       (len(plan.rally), "rally points")) if n)
        print(f"{a}: {len(items)} items, frame {frame}{extra}, OK")
    return 0


if __name__ == "__main__":
    sys.exit(main())
