"""Geofence areas (PX4 semantics), pure geometry in local NED about home.

An :class:`FenceArea` is a polygon or a circle, inclusion or exclusion, as a ground station
uploads them (mission type FENCE: MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION/EXCLUSION,
NAV_FENCE_CIRCLE_INCLUSION/EXCLUSION) or draws them (a QGroundControl plan's ``geoFence``). As in
PX4 (Geofence::checkPolygons), a point is inside the fence when it is inside at least one
inclusion area (if there is any) and outside every exclusion area; altitudes are not part of an
area (the vehicle's cylinder, FENCE_RADIUS_M / FENCE_MAX_ALT_M, caps them).

:func:`violation` says by how much and where a point breaks the fence, :func:`path_violation`
the first breach along straight legs (sampled every ``step_m``), both for the messages that
refuse a mission at upload.
"""

from __future__ import annotations

import math
from typing import NamedTuple

Vec2 = tuple[float, float]


class FenceArea(NamedTuple):
    """``kind`` "polygon" (``vertices`` (N, E) m, >= 3) or "circle" (``center`` (N, E),
    ``radius_m`` > 0); ``inclusion``; ``index``: its number in the upload or file, for
    messages."""

    kind: str
    inclusion: bool
    vertices: tuple = ()
    center: Vec2 = (0.0, 0.0)
    radius_m: float = 0.0
    index: int = 0

    @property
    def label(self) -> str:
        return f"{'inclusion' if self.inclusion else 'exclusion'} {self.kind} {self.index}"


def _seg_dist(p: Vec2, a: Vec2, b: Vec2) -> float:
    ax, ay = b[0] - a[0], b[1] - a[1]
    den = ax * ax + ay * ay
    u = 0.0 if den == 0.0 else max(0.0, min(1.0, ((p[0] - a[0]) * ax + (p[1] - a[1]) * ay) / den))
    return math.hypot(p[0] - a[0] - u * ax, p[1] - a[1] - u * ay)


def _in_polygon(p: Vec2, vs) -> bool:
    """Even-odd ray crossing (points on an edge count as inside)."""
    inside = False
    n = len(vs)
    for k in range(n):
        a, b = vs[k], vs[(k + 1) % n]
        if _seg_dist(p, a, b) < 1e-9:
            return True
        if (a[1] > p[1]) != (b[1] > p[1]):
            n_cross = a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
            if p[0] < n_cross:
                inside = not inside
    return inside


def signed_distance(area: FenceArea, p: Vec2) -> float:
    """Distance from ``p`` (N, E) to the area's boundary: > 0 outside, < 0 inside (m)."""
    if area.kind == "circle":
        return math.hypot(p[0] - area.center[0], p[1] - area.center[1]) - area.radius_m
    vs = area.vertices
    d = min(_seg_dist(p, vs[k], vs[(k + 1) % len(vs)]) for k in range(len(vs)))
    return -d if _in_polygon(p, vs) else d


def violation(areas, p) -> tuple[float, FenceArea] | None:
    """How ``p`` (NED or (N, E)) breaks the fence: (metres to get back, the area) for the
    nearest inclusion area when outside all of them, or the exclusion area it is deepest in;
    None if it is inside the fence."""
    q = (p[0], p[1])
    inc = [a for a in areas if a.inclusion]
    if inc:
        best = min(((signed_distance(a, q), a) for a in inc), key=lambda x: x[0])
        if best[0] > 0.0:
            return best
    worst = None
    for a in areas:
        if not a.inclusion:
            d = -signed_distance(a, q)
            if d > 0.0 and (worst is None or d > worst[0]):
                worst = (d, a)
    return worst


def contains(areas, p) -> bool:
    return violation(areas, p) is None


def path_violation(areas, points, step_m: float = 0.5):
    """The first breach along the straight legs through ``points`` ((N, E, ...) each):
    (leg index k = from points[k] to points[k + 1] (-1: the first point itself), the point,
    metres, area), the deepest point of that leg to ``step_m / 100``; None if the whole path
    stays inside."""
    if not areas or not points:
        return None
    v = violation(areas, points[0])
    if v is not None:
        return -1, points[0], v[0], v[1]
    for k in range(len(points) - 1):
        a, b = points[k], points[k + 1]
        n = max(1, math.ceil(math.hypot(b[0] - a[0], b[1] - a[1]) / step_m))
        worst = _worst_on(areas, k, a, b, [j / n for j in range(1, n + 1)])
        if worst is not None:  # refine about the worst sample (to step_m / 100)
            u0 = worst[4]
            fine = [min(1.0, max(0.0, u0 + (j - 100) / (100 * n))) for j in range(201)]
            return _worst_on(areas, k, a, b, fine)[:4]
    return None


def _worst_on(areas, k, a, b, us):
    worst = None
    for u in us:
        q = (a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1]))
        v = violation(areas, q)
        if v is not None and (worst is None or v[0] > worst[2]):
            worst = (k, q, v[0], v[1], u)
    return worst


# --- the wire form (mission type FENCE) --------------------------------------------------------

POLYGON_INCLUSION, POLYGON_EXCLUSION = 5001, 5002  # MAV_CMD_NAV_FENCE_POLYGON_VERTEX_*
CIRCLE_INCLUSION, CIRCLE_EXCLUSION = 5003, 5004  # MAV_CMD_NAV_FENCE_CIRCLE_*
RETURN_POINT = 5000  # MAV_CMD_NAV_FENCE_RETURN_POINT: accepted, not used by a multicopter
FENCE_COMMANDS = {POLYGON_INCLUSION: ("polygon", True), POLYGON_EXCLUSION: ("polygon", False),
                  CIRCLE_INCLUSION: ("circle", True), CIRCLE_EXCLUSION: ("circle", False)}


class FenceError(ValueError):
    """A bad fence item: its ``index``, the ``field`` (``command``, ``param1``, ``lat_deg``,
    ``lon_deg``) and the ``problem``."""

    def __init__(self, index: int, field: str, problem: str) -> None:
        self.index, self.field, self.problem = index, field, problem
        super().__init__(f"fence item {index}: {field}: {problem}")


def areas_from_items(rows, to_ne) -> tuple[FenceArea, ...]:
    """Fence areas from the items of a FENCE upload, ``rows`` = (command, param1, lat_deg,
    lon_deg) each, ``to_ne(lat_deg, lon_deg) -> (N, E)`` the local frame. As PX4 checks them: a
    polygon is ``param1`` (>= 3) consecutive vertices of one command that all give the same
    count; a circle has ``param1`` = radius > 0; latitude and longitude in range."""
    areas, k, rows = [], 0, list(rows)
    while k < len(rows):
        cmd, p1, lat, lon = rows[k]
        if cmd == RETURN_POINT:
            k += 1
            continue
        if cmd not in FENCE_COMMANDS:
            raise FenceError(k, "command", f"MAV_CMD {cmd} is not a fence item (5000-5004)")
        for j in range(k, len(rows)):
            _check_latlon(j, rows[j][2], rows[j][3])
            if FENCE_COMMANDS[cmd][0] == "circle" or j - k + 1 >= max(int(p1), 1):
                break
        kind, inclusion = FENCE_COMMANDS[cmd]
        if not math.isfinite(p1):
            raise FenceError(k, "param1", "must be finite")
        if kind == "circle":
            if not p1 > 0.0:
                raise FenceError(k, "param1", f"circle radius must be > 0 m, got {p1:g}")
            areas.append(FenceArea("circle", inclusion, center=to_ne(lat, lon), radius_m=p1,
                                   index=len(areas)))
            k += 1
            continue
        n = int(p1)
        if n != p1 or n < 3:
            raise FenceError(k, "param1", f"polygon vertex count must be an integer >= 3, "
                                          f"got {p1:g}")
        group = rows[k:k + n]
        if len(group) < n or any(r[0] != cmd or r[1] != p1 for r in group):
            bad = next((k + j for j, r in enumerate(group) if r[0] != cmd or r[1] != p1),
                       k + len(group))
            raise FenceError(min(bad, len(rows) - 1), "param1",
                             f"polygon from item {k} needs {n} consecutive vertices with "
                             f"the same command and count")
        areas.append(FenceArea("polygon", inclusion,
                               vertices=tuple(to_ne(r[2], r[3]) for r in group),
                               index=len(areas)))
        k += n
    return tuple(areas)


def _check_latlon(k: int, lat: float, lon: float) -> None:
    if not (math.isfinite(lat) and -90.0 <= lat <= 90.0):
        raise FenceError(k, "lat_deg", f"outside [-90, 90]: {lat}")
    if not (math.isfinite(lon) and -180.0 <= lon <= 180.0):
        raise FenceError(k, "lon_deg", f"outside [-180, 180]: {lon}")
