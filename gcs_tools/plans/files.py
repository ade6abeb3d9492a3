"""Mission files -> a validated list of :class:`MissionItem` (SI) -> MISSION_ITEM_INT messages.

Sources (:func:`load_plan` picks by suffix):

- QGroundControl ``.plan`` (JSON): ``mission.items``; each ``SimpleItem`` gives ``command``,
  ``frame``, ``params`` (7 values, ``null`` = NaN as QGC writes it), ``doJumpId`` and
  ``autoContinue``. ``ComplexItem`` (survey, corridor scan, structure scan) is rejected.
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
item by :func:`glmav.mission.make_item` (supported commands and frames, positions, altitude,
yaw, hold time and acceptance radius: the rules are in :mod:`glmav.mission`); per mission here:
one frame, at least one item and at most ``MAX_ITEMS`` (500), no duplicate sequence numbers
(``doJumpId`` or ``seq``).
"""

from __future__ import annotations

import csv
import json
import json.decoder
import json.scanner
import math
import sys
from dataclasses import asdict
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
from glmav.frames import geodetic_to_ned, ned_to_geodetic
from glmav.mission import COMMANDS, FRAMES, GLOBAL_SCALE, LOCAL_SCALE, MissionItem

_INT32 = 2**31 - 1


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


def _frame_name(file, line, v) -> str:
    for name, num in FRAMES.items():
        if v == num:
            return name
    entry = mavlink.enums["MAV_FRAME"].get(v) if isinstance(v, int) else None
    what = f"MAV_FRAME {v} ({entry.name})" if entry is not None else f"frame {v!r}"
    raise PlanError(file, line, "frame", f"{what} not supported (use 3 GLOBAL_RELATIVE_ALT "
                                         "or 1 LOCAL_NED)")


def _command_name(file, line, v) -> str:
    for name, num in COMMANDS.items():
        if v == num and not isinstance(v, bool):
            return name
    entry = mavlink.enums["MAV_CMD"].get(v) if isinstance(v, int) else None
    what = f"MAV_CMD {v} ({entry.name})" if entry is not None else f"command {v!r}"
    raise PlanError(file, line, "command", f"{what} not supported (16 NAV_WAYPOINT, "
                                           "21 NAV_LAND, 22 NAV_TAKEOFF)")


def parse_qgc_plan(path) -> list[MissionItem]:
    """Items of a QGroundControl ``.plan`` file, validated (see module doc)."""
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
    items, ids = [], []
    for obj in raw:
        line = getattr(obj, "line", mission.line)
        if not isinstance(obj, dict):
            raise PlanError(file, line, "item", "not a JSON object")
        kind = obj.get("type")
        if kind == "ComplexItem":
            raise PlanError(file, line, "type", f"ComplexItem {obj.get('complexItemType', '')!r}"
                                                " is not supported (only SimpleItem)")
        if kind != "SimpleItem":
            raise PlanError(file, line, "type", f"expected SimpleItem, got {kind!r}")
        for key in ("command", "frame", "params"):
            if key not in obj:
                raise PlanError(file, line, key, "missing")
        command = _command_name(file, line, obj["command"])
        frame = _frame_name(file, line, obj["frame"])
        params = obj["params"]
        if not isinstance(params, list) or len(params) != 7:
            raise PlanError(file, line, "params", "expected a list of 7 values")
        nan = [math.nan if v is None else v for v in params]
        waypoint = command == "NAV_WAYPOINT"
        items.append(make_item(file, line, len(items), frame, command, params[4:7], nan[3],
                               params[0] if waypoint else 0.0, params[1] if waypoint else 0.0,
                               obj.get("autoContinue", True)))
        if "doJumpId" in obj:
            ids.append((obj["doJumpId"], line))
    validate_mission(file, items, ids)
    return items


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


def load_plan(path) -> list[MissionItem]:
    """Parse and validate a mission file by its suffix: ``.plan`` (or ``.json``) / ``.csv``."""
    p = Path(path)
    if not p.is_file():
        raise PlanError(p, 0, "file", "not found")
    suffix = p.suffix.lower()
    if suffix in (".plan", ".json"):
        return parse_qgc_plan(p)
    if suffix == ".csv":
        return parse_csv(p)
    if suffix in (".yaml", ".yml"):
        return parse_yaml(p)
    raise PlanError(p, 0, "file", f"unknown mission file type {suffix!r} "
                                  "(use .plan, .csv or .yaml)")


def items_to_json(items: list[MissionItem]) -> list[dict]:
    """Items as JSON-ready dicts (NaN -> None), e.g. for golden files."""
    return [{k: (None if isinstance(v, float) and math.isnan(v) else v)
             for k, v in asdict(it).items()} for it in items]


# --- to MAVLink --------------------------------------------------------------------------------


def _int32(v: float, what: str) -> int:
    r = int(round(v))
    if not -_INT32 <= r <= _INT32:
        raise ValueError(f"{what} out of int32 range: {v}")
    return r


def items_to_mavlink(items, target_system: int, target_component: int, home=None, *,
                     frame: str | None = None) -> list:
    """MISSION_ITEM_INT messages (pymavlink) of ``items``, seq 0..N-1, first one current.

    LOCAL_NED: x, y = metres * 1e4 (int), z = metres (NED, down); GLOBAL_RELATIVE_ALT: x, y =
    degrees * 1e7, z = metres above home (up). param1 = hold_s, param2 = acceptance radius
    (waypoints), param4 = yaw in degrees (NaN = unchanged). ``frame`` converts every item to
    that frame about ``home = (lat_rad, lon_rad, alt_m_amsl)``, the local origin; ``home`` is
    only needed for a conversion. Raises ValueError on a conversion without home.
    """
    out = []
    for k, it in enumerate(items):
        f = frame or it.frame
        if f not in FRAMES:
            raise ValueError(f"unknown frame {f!r}")
        if f != it.frame and home is None:
            raise ValueError(f"converting {it.frame} to {f} needs home")
        if f == "LOCAL_NED":
            if it.frame == "LOCAL_NED":
                ned = (it.x_m, it.y_m, it.z_m)
            else:
                ned = tuple(geodetic_to_ned(it.lat_rad, it.lon_rad, home[2] + it.alt_m, home))
            x, y, z = _int32(ned[0] * LOCAL_SCALE, "x"), _int32(ned[1] * LOCAL_SCALE, "y"), ned[2]
        else:
            if it.frame == "GLOBAL_RELATIVE_ALT":
                lat, lon, alt = it.lat_rad, it.lon_rad, it.alt_m
            else:
                lat, lon, amsl = ned_to_geodetic((it.x_m, it.y_m, it.z_m), home)
                alt = amsl - home[2]
            x = _int32(math.degrees(lat) * GLOBAL_SCALE, "lat")
            y = _int32(math.degrees(lon) * GLOBAL_SCALE, "lon")
            z = alt
        waypoint = it.command == "NAV_WAYPOINT"
        out.append(mavlink.MAVLink_mission_item_int_message(
            target_system, target_component, k, FRAMES[f], COMMANDS[it.command],
            1 if k == 0 else 0, int(it.autocontinue),
            it.hold_s if waypoint else 0.0, it.acceptance_radius_m if waypoint else 0.0, 0.0,
            math.degrees(it.yaw_rad), x, y, float(z), mavlink.MAV_MISSION_TYPE_MISSION))
    return out


def main(argv=None) -> int:
    """``python -m gcs_tools.plans.files FILE...``: validate mission files; 2 on the first error."""
    args = sys.argv[1:] if argv is None else list(argv)
    if not args:
        print("usage: python -m gcs_tools.plans.files FILE...", file=sys.stderr)
        return 2
    for a in args:
        try:
            items = load_plan(a)
        except PlanError as exc:
            print(exc, file=sys.stderr)
            return 2
        print(f"{a}: {len(items)} items, frame {items[0].frame}, OK")
    return 0


if __name__ == "__main__":
    sys.exit(main())
