"""MAVSDK Mission and MissionRaw against glmav-sitl + glmav-autopilot
(tests/processes/test_mavsdk.Rig: a free vehicle instance, waits in vehicle time): upload,
start from the ground with a plain
waypoint first (PX4 climbs first, MIS_TKO_LAND_REQ 0), progress, pause (MAVSDK: DO_SET_MODE
HOLD) and continue (start_mission again), return to launch after the mission, download; the raw
plugin with camera items, a geofence (mission type FENCE) and rally points (RALLY)."""

from __future__ import annotations

import math

import pytest

mavsdk = pytest.importorskip("mavsdk")

from mavsdk.plugins.mission import Mission, MissionItem, MissionPlan  # noqa: E402
from mavsdk.plugins.mission_raw import MissionItem as RawItem  # noqa: E402
from mavsdk.plugins.mission_raw import MissionRaw  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode  # noqa: E402

from tests.processes.test_mavsdk import Rig  # noqa: E402

pytestmark = [pytest.mark.processes, pytest.mark.slow]
HOME = (47.397742, 8.545594)  # scenarios/ground.toml
M_PER_DEG = 111_195.0  # metres per degree of latitude on the project's sphere


def at(n, e):
    """(lat, lon) deg of a point ``n`` m north, ``e`` m east of home."""
    return (HOME[0] + n / M_PER_DEG,
            HOME[1] + e / (M_PER_DEG * math.cos(math.radians(HOME[0]))))


def item(n, e, alt, **kw):
    lat, lon = at(n, e)
    args = dict(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=alt, speed_m_s=2.0,
                is_fly_through=False, gimbal_pitch_deg=math.nan, gimbal_yaw_deg=math.nan,
                camera_action=MissionItem.CameraAction.NONE, loiter_time_s=math.nan,
                camera_photo_interval_s=1.0, acceptance_radius_m=0.3, yaw_deg=math.nan,
                camera_photo_distance_m=math.nan, vehicle_action=MissionItem.VehicleAction.NONE)
    args.update(kw)
    return MissionItem(**args)


@pytest.fixture(scope="module")
def rig():
    r = Rig()
    r.mission = Mission(r.system)
    r.raw = MissionRaw(r.system)
    try:
        r.until(lambda: r.clock.t > 2.0, 30.0, "vehicle clock")
        yield r
    finally:
        r.mission.destroy()
        r.raw.destroy()
        r.close()


def test_mission_upload_start_from_ground_pause_continue_rtl(rig):
    items = [item(4.0, 0.0, 4.0), item(4.0, 4.0, 4.0, loiter_time_s=1.0,
                                       camera_action=MissionItem.CameraAction.TAKE_PHOTO),
             item(0.0, 4.0, 4.0)]
    rig.mission.set_return_to_launch_after_mission(True)
    rig.mission.upload_mission(MissionPlan(items))
    got = rig.mission.download_mission()
    assert [(round(i.latitude_deg, 7), round(i.longitude_deg, 7)) for i in got.mission_items] \
        == [(round(i.latitude_deg, 7), round(i.longitude_deg, 7)) for i in items]
    rig.action.arm()
    rig.mission.start_mission()  # on the ground, first item a waypoint: climbs first
    rig.until(lambda: rig.telemetry.flight_mode() == FlightMode.MISSION, 5.0, "mission mode")
    rig.until(lambda: rig.ned()[2] < -3.7 and math.hypot(*rig.ned()[:2]) < 0.3, 20.0,
              "climb at home to the first waypoint's 4 m")
    rig.until(lambda: rig.mission.mission_progress().current >= 1, 30.0, "item 0 reached")
    # pause on the way to item 1: it stops and holds
    rig.mission.pause_mission()
    rig.until(lambda: rig.telemetry.flight_mode() == FlightMode.HOLD, 5.0, "paused (HOLD)")
    rig.settle(3.0)
    p0 = rig.ned()
    rig.settle(2.0)
    assert math.dist(p0, rig.ned()) < 0.1  # holding
    rig.mission.start_mission()  # continue from the current item
    rig.until(rig.mission.is_mission_finished, 60.0, "mission finished")
    prog = rig.mission.mission_progress()
    assert prog.current == prog.total
    # return to launch after the mission (MAVSDK appends NAV_RETURN_TO_LAUNCH): lands at home
    rig.until(lambda: not rig.telemetry.armed(), 150.0, "RTL landed and disarmed")
    assert math.hypot(*rig.ned()[:2]) < 0.3


def raw(seq, cmd, frame=6, p=(0.0, 0.0, 0.0, math.nan), x=0, y=0, z=0.0, mtype=0):
    return RawItem(seq, frame, cmd, 1 if seq == 0 else 0, 1, *p, x, y, z, mtype)


def test_mission_raw_camera_items_fence_rally(rig):
    lat, lon = at(3.0, 0.0)
    x, y = int(round(lat * 1e7)), int(round(lon * 1e7))
    items = [raw(0, 16, x=x, y=y, z=3.0),  # a plain waypoint first
             raw(1, 530, frame=2, p=(0, 0, 0, 0)), raw(2, 2000, frame=2, p=(0, 0, 1, 0)),
             raw(3, 16, x=int(round(HOME[0] * 1e7)), y=int(round(HOME[1] * 1e7)), z=3.0),
             raw(4, 21, x=int(round(HOME[0] * 1e7)), y=int(round(HOME[1] * 1e7)), z=0.0)]
    corners = [at(-20, -20), at(20, -20), at(20, 20), at(-20, 20)]
    fence = [raw(k, 5001, frame=5, p=(4, 0, 0, 0), x=int(round(a * 1e7)),
                 y=int(round(b * 1e7)), mtype=1) for k, (a, b) in enumerate(corners)]
    rally = [raw(0, 5100, frame=6, x=x, y=y, z=10.0, mtype=2)]
    rig.raw.upload_geofence(fence)
    rig.raw.upload_rally_points(rally)
    down = rig.raw.download_geofence()
    assert [(m.command, m.x, m.y, m.param1) for m in down] == [
        (m.command, m.x, m.y, m.param1) for m in fence]
    assert [(m.x, m.y, m.z) for m in rig.raw.download_rallypoints()] == [(x, y, 10.0)]
    # a mission leaving the fence is refused (20 m square; a point 30 m north)
    far = at(30.0, 0.0)
    with pytest.raises(mavsdk.MavsdkError):
        rig.raw.upload_mission([raw(0, 16, x=int(round(far[0] * 1e7)),
                                    y=int(round(far[1] * 1e7)), z=3.0)])
    rig.raw.upload_mission(items)
    rig.action.arm()
    rig.raw.start_mission()
    rig.until(lambda: rig.raw.mission_progress().current == 5, 90.0, "all 5 items")
    rig.until(lambda: not rig.telemetry.armed(), 30.0, "landed and disarmed")
    assert math.hypot(*rig.ned()[:2]) < 0.3
