"""``QGC WPL 110`` files (``.waypoints``, Mission Planner / MAVProxy): the reader
(:func:`parse_waypoints`) and the writer (:func:`waypoints_text` of the vehicle's
MISSION_ITEM_INT list).

Tab-separated ``seq current frame command p1 p2 p3 p4 lat lon alt autocontinue``; line 0 is the
home (not an item), the items are the lines after it (a DO_JUMP's param1 is a file seq: item =
seq - 1). Frames 0 (GLOBAL, AMSL), 3 (relative) and 2 (items without a position); 10 (terrain) is
refused: this vehicle has no terrain data. A takeoff or waypoint at lat = lon = 0 flies "here".
The writer gives the home as line 0 (frame 0, AMSL) and REAL32 fields as their shortest text, so
that the reader reads its output back as the same items, frames and numbers.
"""

from __future__ import annotations

import math
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.plans.plan import Plan
from gcs_tools.plans.table import PlanError, mavlink_item, validate_mission
from gcs_tools.plans.to_mavlink import file_frame, file_xy
from glmav.mav.units import f32_text

M = mavlink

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
        items.append(mavlink_item(file, n, k, frame, cmd, vals, bool(auto)))
    validate_mission(file, items, [])
    return Plan(items, home=home, file=str(file))


def waypoints_text(items: list, home) -> str:
    """A ``QGC WPL 110`` file of MISSION_ITEM_INT messages: line 0 the home (frame 0, AMSL),
    then item k as seq k + 1 (a DO_JUMP's param1 a file seq too), tab-separated."""
    lat, lon, alt = home
    lines = [WPL_HEADER, "\t".join(["0", "1", "0", "16", "0", "0", "0", "0",
                                    f"{math.degrees(lat):.7f}", f"{math.degrees(lon):.7f}",
                                    f"{alt:.3f}", "1"])]
    for m in sorted(items, key=lambda m: m.seq):
        frame = file_frame(m)
        x, y = file_xy(m, frame)
        p1 = m.param1 + 1 if m.command == M.MAV_CMD_DO_JUMP else m.param1
        lines.append("\t".join([str(m.seq + 1), "0", str(frame), str(m.command),
                                *(f32_text(p) for p in (p1, m.param2, m.param3, m.param4)),
                                str(x), str(y), f32_text(m.z), str(int(m.autocontinue))]))
    return "\n".join(lines) + "\n"
