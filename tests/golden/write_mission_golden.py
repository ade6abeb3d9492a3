"""Writes the mission-format golden files of tests/gcs_tools/plans/test_formats.py (run from the
repository root: ``python tests/golden/write_mission_golden.py``). Positions are NED offsets
about each file's home, rounded to 1e-7 deg as QGC and Mission Planner write them."""

from __future__ import annotations

import json
import math
from pathlib import Path

from glmav.frames import ned_to_geodetic

OUT = Path(__file__).parent
LAUSANNE = (46.5191, 6.5668, 375.0)  # the survey and corridor homes (not PX4's Zurich)
SEVILLA = (37.3891, -5.9845, 12.0)  # the .waypoints home


def ll(home, n, e):
    lat, lon, _ = ned_to_geodetic((n, e, 0.0), (math.radians(home[0]), math.radians(home[1]),
                                               home[2]))
    return round(math.degrees(lat), 7), round(math.degrees(lon), 7)


def si(jid, command, frame, params, auto=True):
    return {"autoContinue": auto, "command": command, "doJumpId": jid, "frame": frame,
            "params": params, "type": "SimpleItem"}


def wp(home, jid, n, e, alt, hold=0):
    return si(jid, 16, 3, [hold, 0, 0, None, *ll(home, n, e), alt])


def plan(home, items, fence=None, rally=()):
    return {"fileType": "Plan", "geoFence": fence or {"circles": [], "polygons": [],
                                                      "version": 2},
            "groundStation": "QGroundControl",
            "mission": {"cruiseSpeed": 15, "firmwareType": 12, "globalPlanAltitudeMode": 1,
                        "hoverSpeed": 3, "items": items,
                        "plannedHomePosition": list(home), "vehicleType": 2, "version": 2},
            "rallyPoints": {"points": [[*ll(home, n, e), a] for n, e, a in rally],
                            "version": 2},
            "version": 1}


def survey():
    h = LAUSANNE
    lanes = [(0, -10), (24, -10), (24, 0), (0, 0), (0, 10), (24, 10)]
    inner = [wp(h, 4, *lanes[0], 10), si(5, 206, 2, [8, 0, 1, 0, 0, 0, 0])]
    jid = 6
    for n, e in lanes[1:]:
        inner.append(wp(h, jid, n, e, 10))
        jid += 1
    inner.append(si(jid, 206, 2, [0, 0, 1, 0, 0, 0, 0]))
    poly = [list(ll(h, n, e)) for n, e in ((-2, -12), (26, -12), (26, 12), (-2, 12))]
    complex_item = {
        "TransectStyleComplexItem": {
            "CameraCalc": {"AdjustedFootprintFrontal": 8, "AdjustedFootprintSide": 10,
                           "CameraName": "Manual (no camera specs)", "DistanceToSurface": 10,
                           "DistanceToSurfaceRelative": True, "version": 1},
            "CameraShots": 12, "CameraTriggerInTurnAround": True, "FollowTerrain": False,
            "HoverAndCapture": False, "Items": inner, "Refly90Degrees": False,
            "TurnAroundDistance": 0, "VisualTransectPoints": [list(ll(h, *p)) for p in lanes],
            "version": 1},
        "angle": 0, "complexItemType": "survey", "entryLocation": 0,
        "flyAlternateTransects": False, "polygon": poly, "splitConcavePolygons": False,
        "type": "ComplexItem", "version": 5}
    items = [si(1, 22, 3, [0, 0, 0, None, *ll(h, 0, 0), 10]),
             si(2, 178, 2, [1, 3, -1, 0, 0, 0, 0]),
             si(3, 530, 2, [0, 0, 0, 0, 0, 0, 0]),
             si(4, 1000, 2, [-90, 0, 0, 0, 0, 0, 0]),
             complex_item,
             si(jid + 1, 2000, 2, [0, 0, 1, 0, 0, 0, 0]),
             si(jid + 2, 20, 2, [0, 0, 0, 0, 0, 0, 0])]
    # renumber the doJumpIds in flight order, as QGC does when it saves
    k = 1
    for it in items:
        for sub in (it["TransectStyleComplexItem"]["Items"] if it["type"] == "ComplexItem"
                    else [it]):
            sub["doJumpId"] = k
            k += 1
    fence = {"circles": [{"circle": {"center": list(ll(h, 12, 0)), "radius": 60},
                          "inclusion": True, "version": 1}],
             "polygons": [{"inclusion": False, "polygon": [list(ll(h, n, e)) for n, e in (
                 (40, 20), (50, 20), (50, 30), (40, 30))], "version": 1}],
             "version": 2}
    return plan(h, items, fence, rally=[(-10, 0, 15), (30, -20, 20)])


def corridor():
    h = LAUSANNE
    path = [(0, 0), (20, 5), (40, 0)]
    inner = [wp(h, 0, -3 + n, e, 12) for n, e in path] + \
            [wp(h, 0, 3 + n, e, 12) for n, e in reversed(path)]
    inner.insert(1, si(0, 206, 2, [6, 0, 1, 0, 0, 0, 0]))
    inner.insert(len(inner) - 1, si(0, 206, 2, [0, 0, 1, 0, 0, 0, 0]))
    complex_item = {
        "CorridorWidth": 6, "EntryPoint": 0, "TransectStyleComplexItem": {
            "CameraCalc": {"CameraName": "Manual (no camera specs)", "DistanceToSurface": 12,
                           "DistanceToSurfaceRelative": True, "version": 1},
            "CameraShots": 20, "CameraTriggerInTurnAround": True, "FollowTerrain": False,
            "HoverAndCapture": False, "Items": inner, "Refly90Degrees": False,
            "TurnAroundDistance": 0, "VisualTransectPoints": [], "version": 1},
        "complexItemType": "CorridorScan", "polyline": [list(ll(h, *p)) for p in path],
        "type": "ComplexItem", "version": 2}
    items = [si(0, 22, 3, [0, 0, 0, None, *ll(h, 0, 0), 12]), complex_item,
             si(0, 21, 3, [0, 0, 0, None, *ll(h, 0, 0), 0])]
    k = 1
    for it in items:
        for sub in (it["TransectStyleComplexItem"]["Items"] if it["type"] == "ComplexItem"
                    else [it]):
            sub["doJumpId"] = k
            k += 1
    return plan(h, items)


def loop():
    h = LAUSANNE
    items = [si(1, 22, 3, [0, 0, 0, None, *ll(h, 0, 0), 5]),
             wp(h, 2, 6, 0, 5, hold=1),
             si(3, 19, 3, [2, 0, 0, 0, *ll(h, 6, 6), 5]),
             si(4, 93, 2, [1, -1, -1, -1, 0, 0, 0]),
             si(5, 177, 2, [2, 2, 0, 0, 0, 0, 0]),  # to doJumpId 2, twice
             si(6, 21, 3, [0, 0, 0, None, 0, 0, 0])]
    return plan(h, items)


WPL = [  # seq current frame command p1 p2 p3 p4 lat lon alt autocontinue
    (0, 1, 0, 16, 0, 0, 0, 0, *SEVILLA, 1),  # home, AMSL
    (1, 0, 3, 22, 0, 0, 0, 0, 0, 0, 8, 1),  # takeoff here
    (2, 0, 3, 178, 1, 2, -1, 0, 0, 0, 0, 1),
    (3, 0, 3, 16, 0, 0, 0, 0, *ll(SEVILLA, 10, 0), 8, 1),
    (4, 0, 0, 16, 2, 0, 0, 90, *ll(SEVILLA, 10, 10), 22, 1),  # AMSL 22 m = 10 m above home
    (5, 0, 3, 2000, 0, 0, 1, 0, 0, 0, 0, 1),
    (6, 0, 3, 21, 0, 0, 0, 0, 0, 0, 0, 1),  # land here
]


def waypoints_text():
    """The layout glmav-gcs download writes: the home to 1e-7 deg and 1 mm."""
    def f(v):
        return str(v) if isinstance(v, int) else repr(v)
    lat, lon, alt = SEVILLA
    home = "\t".join(["0", "1", "0", "16", "0", "0", "0", "0", f"{lat:.7f}", f"{lon:.7f}",
                      f"{alt:.3f}", "1"])
    return "QGC WPL 110\n" + home + "\n" + "".join("\t".join(f(v) for v in row) + "\n"
                                                  for row in WPL[1:])


def main() -> None:
    for name, doc in (("survey_camera.plan", survey()), ("corridor_scan.plan", corridor()),
                      ("loop_jump.plan", loop())):
        (OUT / name).write_text(json.dumps(doc, indent=4, sort_keys=True) + "\n")
    (OUT / "takeoff_here.waypoints").write_text(waypoints_text())


if __name__ == "__main__":
    main()
