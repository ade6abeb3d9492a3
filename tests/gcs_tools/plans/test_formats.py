"""Real mission files: QGC surveys and corridor scans (their stored items flown in order),
camera items, DO_JUMP loops, fences and rally points, ``QGC WPL 110`` with takeoff-here; each
golden file validated, uploaded to the vehicle's mission protocol, downloaded in its own format
and compared item by item (and byte for byte where the file is in the project's own layout)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from numpy.testing import assert_allclose

from autopilot.commander.config import FlightConfig
from autopilot.commander.modes import FlightManager
from autopilot.control.gains import load_gains
from autopilot.mavlink.params import ParamSet
from autopilot.mavlink.surface import GcsSurface
from gcs_tools.plans.files import (
    PlanError,
    fence_to_mavlink,
    items_to_mavlink,
    load_plan_file,
    rally_to_mavlink,
)
from gcs_tools.vehicle.mission import plan_text, waypoints_text
from glmav.frames import geodetic_to_ned, ned_to_geodetic
from glmav.params import load_vehicle
from tests.gcs_surface import Link, M, of_type

GOLDEN = Path(__file__).resolve().parents[2] / "golden"  # tests/golden
FIELDS = ("seq", "frame", "command", "autocontinue", "param1", "param2", "param3", "param4",
          "x", "y", "z")


def surface_at(home_deg):
    """A vehicle (FlightManager + GcsSurface) whose home is ``home_deg`` (deg, deg, m)."""
    home = (math.radians(home_deg[0]), math.radians(home_deg[1]), home_deg[2])
    fm = FlightManager(FlightConfig())
    params = ParamSet(load_gains("robust"), fm.config, load_vehicle(nominal=True))
    return GcsSurface(fm, params, home, sysid=1, compid=1), fm, home


def send_list(link, s, msgs, mtype):
    """Upload ``msgs`` of ``mtype`` through the mission protocol: the final MISSION_ACK and
    the STATUSTEXTs."""
    out = link.send(s, M.MAVLink_mission_count_message(1, 1, len(msgs), mtype))
    chunks = []
    for m in msgs:
        req = of_type(out, "MISSION_REQUEST_INT")
        if not req:
            break
        assert req[-1].seq == m.seq and req[-1].mission_type == mtype
        out = link.send(s, m)
        chunks += [t.text for t in of_type(out, "STATUSTEXT")]
    ack = of_type(out, "MISSION_ACK")
    assert len(ack) == 1 and ack[0].mission_type == mtype
    return ack[0].type, ["".join(chunks)]  # long texts come in 50-char chunks


def download(link, s, mtype):
    n = of_type(link.send(s, M.MAVLink_mission_request_list_message(1, 1, mtype)),
                "MISSION_COUNT")[0].count
    return [of_type(link.send(s, M.MAVLink_mission_request_int_message(1, 1, k, mtype)),
                    "MISSION_ITEM_INT")[0] for k in range(n)]


def fields(m):
    return tuple(getattr(m, f) for f in FIELDS)


def same(a, b):
    """Item fields equal (NaN equal to NaN)."""
    return all(x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y))
               for x, y in zip(fields(a), fields(b), strict=True))


# --- the files, by hand -------------------------------------------------------------------------

def test_survey_is_flown_from_the_items_qgc_stored():
    doc = json.loads((GOLDEN / "survey_camera.plan").read_text())
    plan = load_plan_file(GOLDEN / "survey_camera.plan")
    stored = doc["mission"]["items"][4]["TransectStyleComplexItem"]["Items"]
    names = [it.command for it in plan.items]
    assert names == ["NAV_TAKEOFF", "DO_CHANGE_SPEED", "SET_CAMERA_MODE",
                     "DO_GIMBAL_MANAGER_PITCHYAW", "NAV_WAYPOINT", "DO_SET_CAM_TRIGG_DIST",
                     *["NAV_WAYPOINT"] * 5, "DO_SET_CAM_TRIGG_DIST", "IMAGE_START_CAPTURE",
                     "NAV_RETURN_TO_LAUNCH"]
    # the survey's 8 stored items, in order, with their own numbers (not regenerated)
    for it, raw in zip(plan.items[4:12], stored, strict=True):
        p = raw["params"]
        if it.has_position:
            assert_allclose((math.degrees(it.lat_rad), math.degrees(it.lon_rad), it.alt_m),
                            p[4:7], rtol=1e-15)
        else:
            assert it.params[:3] == tuple(float(v) for v in p[:3])
    assert plan.home == (46.5191, 6.5668, 375.0)
    assert [(f.kind, f.inclusion, f.radius_m) for f in plan.fence] == [
        ("polygon", False, 0.0), ("circle", True, 60.0)]
    assert [(r.alt_m) for r in plan.rally] == [15.0, 20.0]
    # the first lane point: 10 m west of home, 10 m up (NED about the plan's home)
    home = (math.radians(46.5191), math.radians(6.5668), 375.0)
    assert_allclose(plan.items[4].step(home).p_ned_m, (0.0, -10.0, -10.0), atol=0.01)


def test_corridor_and_loop():
    cor = load_plan_file(GOLDEN / "corridor_scan.plan").items
    assert [it.command for it in cor] == ["NAV_TAKEOFF", "NAV_WAYPOINT", "DO_SET_CAM_TRIGG_DIST",
                                          *["NAV_WAYPOINT"] * 4, "DO_SET_CAM_TRIGG_DIST",
                                          "NAV_WAYPOINT", "NAV_LAND"]
    loop = load_plan_file(GOLDEN / "loop_jump.plan").items
    jump = loop[4]
    # QGC's param1 is the target's doJumpId (2): the item index 1; repeat 2 times
    assert jump.command == "DO_JUMP" and jump.step().jump_to == 1 and jump.step().repeat == 2
    assert loop[2].command == "NAV_LOITER_TIME" and loop[2].hold_s == 2.0
    assert loop[3].command == "NAV_DELAY" and loop[3].hold_s == 1.0
    assert loop[5].here and math.isnan(loop[5].step((0.8, 0.1, 400.0)).p_ned_m[0])


def test_waypoints_home_line_here_and_amsl():
    plan = load_plan_file(GOLDEN / "takeoff_here.waypoints")
    assert plan.home == (37.3891, -5.9845, 12.0)  # line 0: the home, not an item
    assert [it.command for it in plan.items] == ["NAV_TAKEOFF", "DO_CHANGE_SPEED",
                                                 "NAV_WAYPOINT", "NAV_WAYPOINT",
                                                 "IMAGE_START_CAPTURE", "NAV_LAND"]
    home = (math.radians(37.3891), math.radians(-5.9845), 12.0)
    to = plan.items[0].step(home)
    assert to.command == "TAKEOFF" and math.isnan(to.p_ned_m[0]) and to.p_ned_m[2] == -8.0
    amsl = plan.items[3].step(home)  # frame 0: 22 m AMSL = 10 m above a 12 m home
    assert_allclose(amsl.p_ned_m, (10.0, 10.0, -10.0), atol=0.01)
    assert amsl.hold_s == 2.0
    assert_allclose(amsl.yaw_rad, math.pi / 2, rtol=1e-12)
    assert plan.items[1].step().speed_m_s == 2.0


WPL_ERRORS = [
    ("0\t1\t0\t16\t0\t0\t0\t0\t37\t-5\t12\t1\n1\t0\t10\t16\t0\t0\t0\t0\t37\t-5\t5\t1\n", 3,
     "frame", "GLOBAL_TERRAIN_ALT (10) needs terrain data and this vehicle has none"),
    ("0\t1\t0\t16\t0\t0\t0\t0\t37\t-5\t12\t1\n1\t0\t3\t31\t0\t0\t0\t0\t37\t-5\t5\t1\n", 3,
     "command", "MAV_CMD 31 (MAV_CMD_NAV_LOITER_TO_ALT) not supported"),
    ("0\t1\t0\t16\t0\t0\t0\t0\t37\t-5\t12\t1\n1\t0\t3\t16\t0\t0\t0\t0\t37\t-5\t5\n", 3,
     "row", "expected 12 fields, got 11"),
    ("0\t1\t0\t16\t0\t0\t0\t0\t37\t-5\t12\t1\n2\t0\t3\t16\t0\t0\t0\t0\t37\t-5\t5\t1\n", 3,
     "seq", "expected 1, got 2"),
    ("0\t1\t0\t16\t0\t0\t0\t0\t37\t-5\t12\t1\n1\t0\t2\t177\t9\t1\t0\t0\t0\t0\t0\t1\n", 3,
     "param1", "jump target 8 beyond the last item (0)"),
    ("0\t1\t0\t16\t0\t0\t0\t0\t37\t-5\t12\t1\n1\t0\t2\t93\t-1\t10\t0\t0\t0\t0\t0\t1\n", 3,
     "param1", "a time-of-day delay (-1) is not supported"),
]


@pytest.mark.parametrize("body, line, field, problem", WPL_ERRORS)
def test_waypoints_errors_name_file_line_field(tmp_path, body, line, field, problem):
    path = tmp_path / "m.waypoints"
    path.write_text("QGC WPL 110\n" + body)
    with pytest.raises(PlanError) as exc:
        load_plan_file(path)
    assert str(exc.value).startswith(f"{path}:{line}: {field}: {problem}")


def _survey_with(tmp_path, north_m):
    """The golden survey with its first lane point moved ``north_m`` north of home."""
    doc = json.loads((GOLDEN / "survey_camera.plan").read_text())
    pt = doc["mission"]["items"][4]["TransectStyleComplexItem"]["Items"][0]["params"]
    pt[4] = round(46.5191 + math.degrees(north_m / 6371000.0), 7)
    path = tmp_path / "s.plan"
    path.write_text(json.dumps(doc, indent=4))
    return path


def test_a_plan_leaving_its_own_fence_is_refused_with_the_distance(tmp_path):
    # the inclusion circle: 60 m about (12 m N, 0); the point 100 m N, 10 m W is
    # hypot(88, 10) - 60 = 28.57 m outside it
    with pytest.raises(PlanError) as exc:
        load_plan_file(_survey_with(tmp_path, 100.0))
    msg = str(exc.value)
    assert "item 4 goes 28.6 m outside the inclusion circle 1 (line" in msg
    assert msg.startswith(f"{tmp_path / 's.plan'}:")


# --- through the vehicle's mission protocol -----------------------------------------------------

def roundtrip(path, tmp_path):
    """Upload every list of ``path`` to a vehicle at the file's home, download them in the
    file's format, read that back: (sent lists, the downloaded file, re-read lists)."""
    plan = load_plan_file(path)
    s, fm, home = surface_at(plan.home)
    link = Link()
    sent = {0: items_to_mavlink(plan.items, 1, 1), 1: fence_to_mavlink(plan.fence, 1, 1),
            2: rally_to_mavlink(plan.rally, 1, 1)}
    for mtype in (1, 0, 2):
        code, texts = send_list(link, s, sent[mtype], mtype)
        assert code == M.MAV_MISSION_ACCEPTED, texts
    got = {t: download(link, s, t) for t in (0, 1, 2)}
    out = tmp_path / ("back" + path.suffix)
    if path.suffix == ".waypoints":
        out.write_text(waypoints_text(got[0], home))
    else:
        out.write_text(plan_text(got[0], home, got[1], got[2]))
    again = load_plan_file(out)
    back = {0: items_to_mavlink(again.items, 1, 1), 1: fence_to_mavlink(again.fence, 1, 1),
            2: rally_to_mavlink(again.rally, 1, 1)}
    return sent, got, back, out, fm


@pytest.mark.parametrize("name", ["survey_camera.plan", "corridor_scan.plan", "loop_jump.plan",
                                  "takeoff_here.waypoints"])
def test_golden_upload_download_item_by_item(tmp_path, name):
    sent, got, back, out, fm = roundtrip(GOLDEN / name, tmp_path)
    for mtype in (0, 1, 2):
        assert len(got[mtype]) == len(sent[mtype]) == len(back[mtype])
        for a, b, c in zip(sent[mtype], got[mtype], back[mtype], strict=True):
            assert same(a, b), (mtype, fields(a), fields(b))
            assert same(a, c), (mtype, fields(a), fields(c))
    assert len(fm.mission) == len(sent[0])
    if name.endswith(".waypoints"):  # the project's own layout: the same text
        assert out.read_text() == (GOLDEN / name).read_text()


def test_download_of_the_survey_uploads_unchanged_again(tmp_path):
    """The downloaded .plan is a fixed point: downloading what it uploads gives the same text."""
    _, _, _, first, _ = roundtrip(GOLDEN / "survey_camera.plan", tmp_path)
    d2 = tmp_path / "2"
    d2.mkdir()
    _, _, _, second, _ = roundtrip(first, d2)
    assert second.read_text() == first.read_text()


def _fence_item(seq, cmd, p1, lat, lon, frame=M.MAV_FRAME_GLOBAL):
    return M.MAVLink_mission_item_int_message(1, 1, seq, frame, cmd, 0, 1, p1, 0, 0, 0,
                                              int(lat * 1e7), int(lon * 1e7), 0.0, 1)


PV_IN, PV_EX = M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, \
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
C_IN = M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION


@pytest.mark.parametrize("items, code, text", [
    ([_fence_item(0, PV_IN, 2, 46.5, 6.5), _fence_item(1, PV_IN, 2, 46.5, 6.6)],
     M.MAV_MISSION_INVALID_PARAM1, "vertex count must be an integer >= 3"),
    ([_fence_item(0, PV_IN, 3, 46.5, 6.5), _fence_item(1, PV_IN, 3, 46.6, 6.5),
      _fence_item(2, PV_EX, 3, 46.6, 6.6)], M.MAV_MISSION_INVALID_PARAM1,
     "needs 3 consecutive vertices"),
    ([_fence_item(0, C_IN, 0, 46.5, 6.5)], M.MAV_MISSION_INVALID_PARAM1,
     "circle radius must be > 0"),
    ([_fence_item(0, M.MAV_CMD_NAV_WAYPOINT, 0, 46.5, 6.5)], M.MAV_MISSION_UNSUPPORTED,
     "not a fence item"),
    ([_fence_item(0, C_IN, 10, 46.5, 6.5, frame=M.MAV_FRAME_LOCAL_NED)],
     M.MAV_MISSION_UNSUPPORTED_FRAME, "use a global frame"),
    ([_fence_item(0, C_IN, 10, 95.0, 6.5)], M.MAV_MISSION_INVALID_PARAM5_X, "outside [-90, 90]"),
])
def test_fence_upload_errors_as_px4(items, code, text):
    s, fm, _ = surface_at((46.5191, 6.5668, 375.0))
    got, texts = send_list(Link(), s, items, 1)
    assert got == code and any(text in t for t in texts), texts
    assert fm.fence.areas == ()


def test_vehicle_refuses_a_mission_that_leaves_its_fence_with_the_distance():
    plan = load_plan_file(GOLDEN / "survey_camera.plan")
    s, fm, home = surface_at(plan.home)
    link = Link()
    assert send_list(link, s, fence_to_mavlink(plan.fence, 1, 1), 1)[0] == M.MAV_MISSION_ACCEPTED
    assert len(fm.fence.areas) == 2
    # the same mission, its first lane point 100 m north: 28.57 m outside the inclusion circle
    msgs = items_to_mavlink(plan.items, 1, 1)
    lat = math.degrees(home[0] + 100.0 / 6371000.0)
    m = msgs[4]
    msgs[4] = M.MAVLink_mission_item_int_message(1, 1, 4, m.frame, m.command, 0, 1, m.param1,
                                                 m.param2, m.param3, m.param4,
                                                 int(round(lat * 1e7)), m.y, m.z, 0)
    code, texts = send_list(link, s, msgs, 0)
    assert code == M.MAV_MISSION_DENIED
    assert any("item 4" in t and "28.6 m outside fence inclusion circle 1" in t for t in texts)
    assert fm.mission == []  # nothing stored
    # a leg that crosses the exclusion square (40..50 N, 20..30 E) between two good points
    ne = [(45.0, 10.0), (45.0, 40.0)]
    legs = []
    for k, (n, e) in enumerate(ne):
        lat, lon, _ = (float(v) for v in _to_geo((n, e), home))
        legs.append(M.MAVLink_mission_item_int_message(
            1, 1, k, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0,
            0, math.nan, int(round(lat * 1e7)), int(round(lon * 1e7)), 10.0, 0))
    code, texts = send_list(link, s, legs, 0)
    assert code == M.MAV_MISSION_DENIED
    # deepest inside the square on that leg: 5 m from its N edges
    assert any("leg 0->1: 5.0 m inside fence exclusion polygon 0" in t for t in texts), texts


def _to_geo(ne, home):
    lat, lon, alt = ned_to_geodetic((ne[0], ne[1], 0.0), home)
    return math.degrees(lat), math.degrees(lon), alt


def test_rally_points_are_kept_about_home():
    plan = load_plan_file(GOLDEN / "survey_camera.plan")
    s, fm, home = surface_at(plan.home)
    code, _ = send_list(Link(), s, rally_to_mavlink(plan.rally, 1, 1), 2)
    assert code == M.MAV_MISSION_ACCEPTED
    r = plan.rally[0]
    n, e, _d = geodetic_to_ned(math.radians(r.lat_deg), math.radians(r.lon_deg), home[2], home)
    assert_allclose(s.mission.rally_ned[0], (n, e, -15.0), atol=1e-9)
    assert_allclose(s.mission.rally_ned[0][:2], (-10.0, 0.0), atol=0.01)  # as drawn
    # a clear of everything (MAV_MISSION_TYPE_ALL) empties the three lists
    link = Link()
    ack = of_type(link.send(s, M.MAVLink_mission_clear_all_message(1, 1, 255)), "MISSION_ACK")
    assert ack[0].type == M.MAV_MISSION_ACCEPTED and download(link, s, 2) == []
