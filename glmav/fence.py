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
    metres, area); None if the whole path stays inside."""
    if not areas or not points:
        return None
    v = violation(areas, points[0])
    if v is not None:
        return -1, points[0], v[0], v[1]
    for k in range(len(points) - 1):
        a, b = points[k], points[k + 1]
        n = max(1, math.ceil(math.hypot(b[0] - a[0], b[1] - a[1]) / step_m))
        worst = None
        for j in range(1, n + 1):
            u = j / n
            q = (a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1]))
            v = violation(areas, q)
            if v is not None and (worst is None or v[0] > worst[2]):
                worst = (k, q, v[0], v[1])
        if worst is not None:
            return worst
    return None
