"""Mission items with file positions: :class:`PlanError` (``FILE:LINE: field: problem``), the
per-item validation of :mod:`glmav.mission` at a file line (:func:`make_item` from named values,
:func:`mavlink_item` from MAVLink numbers), the per-mission checks every format shares, and the
items of a table of text cells - the rows that the CSV reader (:mod:`gcs_tools.plans.csv_missions`)
and the YAML reader (:mod:`gcs_tools.plans.yaml_missions`) produce, so that the two formats accept
and refuse the same missions.
"""

from __future__ import annotations

import math

from glmav import mission
from glmav.mission import TABLE_COMMANDS, ItemError, MissionItem

CSV_COLUMNS = ("seq", "command", "x_m", "y_m", "z_m", "lat_deg", "lon_deg", "alt_m", "yaw_deg",
               "hold_s", "acceptance_radius_m")


class PlanError(ValueError):
    """An invalid mission file: ``FILE:LINE: field: problem`` (one line)."""

    def __init__(self, file, line: int, field: str, problem: str) -> None:
        self.file, self.line, self.field, self.problem = str(file), int(line), field, problem
        super().__init__(f"{self.file}:{self.line}: {field}: {problem}")


def make_item(file, line: int, seq: int, frame: str, command: str, pos, yaw_deg,
              hold_s, acceptance_radius_m, autocontinue: bool = True) -> MissionItem:
    """glmav.mission.make_item for an item on ``line`` of ``file``: its ItemError as PlanError."""
    try:
        return mission.make_item(seq, frame, command, pos, yaw_deg, hold_s, acceptance_radius_m,
                                 autocontinue, line)
    except ItemError as exc:
        raise PlanError(file, line, exc.field, exc.problem) from None


def mavlink_item(file, line: int, seq: int, frame, command, params,
                 autocontinue) -> MissionItem:
    """glmav.mission.make_mavlink_item for an item on ``line`` of ``file`` (MAVLink frame and
    command numbers, 7 params): its ItemError as PlanError."""
    try:
        return mission.make_mavlink_item(seq, frame, command, params, autocontinue, line)
    except ItemError as exc:
        raise PlanError(file, line, exc.field, exc.problem) from None


def validate_mission(file, items: list[MissionItem], seq_ids: list[tuple[int, int]]) -> None:
    """Mission-level checks: not empty, glmav.mission.mission_problem (count, local and global
    positions not mixed, jump targets), unique ``(sequence id, line)`` pairs."""
    if not items:
        raise PlanError(file, 1, "items", "mission is empty")
    bad = mission.mission_problem(items)
    if bad is not None:
        k, field, problem = bad
        raise PlanError(file, items[min(k, len(items) - 1)].line, field, problem)
    first: dict[int, int] = {}
    for sid, line in seq_ids:
        if sid in first:
            raise PlanError(file, line, "seq", f"duplicate sequence number {sid} "
                                               f"(first on line {first[sid]})")
        first[sid] = line


def _cell(file, line, name, text: str, *, nan_ok: bool = False):
    text = text.strip()
    if text == "":
        return math.nan if nan_ok else None
    try:
        v = float(text)
    except ValueError:
        raise PlanError(file, line, name, f"not a number: {text!r}") from None
    if math.isnan(v) and not nan_ok:
        raise PlanError(file, line, name, "NaN not allowed here")
    return v


def items_from_table(file, hline: int, header: list[str],
                     table: list[tuple[int, dict[str, str]]]) -> list[MissionItem]:
    """Items of a table of text cells (CSV rows, YAML mappings), validated: ``header`` the
    columns (each one of CSV_COLUMNS: the readers check that, at the line of the bad name),
    ``table`` (line, {column: text}) per item."""
    local, glob = ("x_m", "y_m", "z_m"), ("lat_deg", "lon_deg", "alt_m")
    has_l, has_g = any(c in header for c in local), any(c in header for c in glob)
    if has_l == has_g or not all(c in header for c in (local if has_l else glob)):
        raise PlanError(file, hline, "header", "need exactly one of x_m,y_m,z_m (LOCAL_NED) "
                                               "or lat_deg,lon_deg,alt_m (GLOBAL_RELATIVE_ALT)")
    frame, cols = ("LOCAL_NED", local) if has_l else ("GLOBAL_RELATIVE_ALT", glob)
    items, ids = [], []
    for line, row in table:
        cmd = row.get("command", "").strip().upper() or "WAYPOINT"
        cmd = cmd if cmd.startswith("NAV_") else "NAV_" + cmd
        if cmd not in TABLE_COMMANDS:
            raise PlanError(file, line, "command", f"unsupported {row['command'].strip()!r} "
                                                   "(WAYPOINT, TAKEOFF, LAND)")
        pos = [_cell(file, line, c, row.get(c, "")) for c in cols]
        yaw = _cell(file, line, "yaw_deg", row.get("yaw_deg", ""), nan_ok=True)
        hold = _cell(file, line, "hold_s", row.get("hold_s", "")) if "hold_s" in row else 0.0
        acc = (_cell(file, line, "acceptance_radius_m", row["acceptance_radius_m"])
               if "acceptance_radius_m" in row else 0.0)
        items.append(make_item(file, line, len(items), frame, cmd, pos, yaw, hold, acc))
        if "seq" in row:
            s = _cell(file, line, "seq", row["seq"])
            if s is None or s != int(s) or s < 0:
                raise PlanError(file, line, "seq", f"must be an integer >= 0, got {row['seq']!r}")
            seen = dict(ids)
            if int(s) in seen:
                raise PlanError(file, line, "seq", f"duplicate sequence number {int(s)} "
                                                   f"(first on line {seen[int(s)]})")
            if ids and int(s) < ids[-1][0]:
                raise PlanError(file, line, "seq", f"not increasing ({int(s)} after {ids[-1][0]})")
            ids.append((int(s), line))
    validate_mission(file, items, ids)
    return items
