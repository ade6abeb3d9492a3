"""A plan's geofence as the vehicle will check it: its shapes as :mod:`glmav.fence` areas
(:func:`fence_areas`) and the mission's path inside them (:func:`check_fence`), each problem a
PlanError at the line of its shape or item."""

from __future__ import annotations

import math

from gcs_tools.plans.plan import Plan
from gcs_tools.plans.table import PlanError
from gcs_tools.plans.to_mavlink import fence_to_mavlink
from glmav.fence import FenceError, areas_from_items, path_violation
from glmav.frames import geodetic_to_ned
from glmav.mission import GLOBAL_SCALE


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
