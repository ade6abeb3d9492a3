"""FlightManager: arming checks, takeoff/hold, land detection, offboard rules and failsafes,
missions with reached events, geofence, the airborne TRAJECTORY scenario."""

from __future__ import annotations

import math

import pytest
from numpy.testing import assert_allclose

from autopilot.commander.config import FlightConfig
from autopilot.commander.landed import Landed
from autopilot.commander.modes import FlightManager, Mode
from autopilot.navigation.reference import Hover, paper_trajectory
from glmav.mission import MissionStep
from tests.gcs_surface import fly, meas, step


def grounded(config=None):
    fm = FlightManager(config or FlightConfig())
    step(fm, meas(0.0))
    return fm


@pytest.mark.parametrize("case, m, prep, reason", [
    ("no measurement", None, None, "no measurement"),
    ("nan", meas(0.0, (math.nan, 0.0, 0.0)), None, "measurement not finite"),
    ("link", meas(0.0), "link", "sim link unhealthy"),
    ("singular", meas(0.0), "singular", "controller singular"),
    ("airborne", meas(0.0, (0.0, 0.0, -5.0)), None, "not on the ground"),
])
def test_prearm_refusals(case, m, prep, reason):
    fm = FlightManager()
    if m is not None:
        step(fm, m)
    if prep == "link":
        fm.set_link_healthy(False, 0.0)
    if prep == "singular":
        fm.singular = True
    res = fm.arm(0.0)
    assert (res.ok, res.reason, fm.armed()) == (False, reason, False)
    assert fm.arm(0.0, force=True).ok and fm.armed()  # force skips the checks


def test_takeoff_then_hold_at_altitude():
    fm = grounded()
    assert fm.arm(0.0).ok and fm.mode == Mode.HOLD
    assert step(fm, meas(0.02)) is None  # armed idle on the ground: motors stopped
    assert fm.takeoff(0.02, 4.0).ok and fm.landed == Landed.TAKEOFF
    t, p, refs, _ = fly(fm, 0.04, 12.0)
    assert fm.mode == Mode.HOLD and fm.landed == Landed.IN_AIR
    assert_allclose(refs[-1].p[0], (0.0, 0.0, -4.0), atol=0.02)  # accept 0.5 m, then settles
    assert_allclose(refs[-1].p[1], (0.0, 0.0, 0.0), atol=0.02)
    speeds = [abs(r.p[1][2]) for r in refs if r is not None]
    assert max(speeds) <= fm.config.climb_speed_m_s + 1e-9
    texts = [e.text for e in fm.pop_events()]
    assert "Takeoff complete" in texts and texts[-1] == "Mode HOLD"


def test_land_detects_and_disarms():
    fm = grounded()
    fm.arm(0.0)
    fm.takeoff(0.0, 2.0)
    t, p, _, _ = fly(fm, 0.02, 8.0)
    assert fm.land(t).ok and fm.landed == Landed.LANDING
    t, p, refs, _ = fly(fm, t + 0.02, t + 12.0)
    descent = [r.p[1][2] for r in refs if r is not None]
    assert max(descent) <= fm.config.land_speed_m_s + 1e-9
    assert not fm.armed() and fm.landed == Landed.ON_GROUND and fm.mode == Mode.HOLD
    texts = [e.text for e in fm.pop_events()]
    assert "Landing detected" in texts and "Disarmed: landed" in texts


def test_preflight_auto_disarm():
    fm = grounded()
    fm.arm(0.0)
    fly(fm, 0.02, fm.config.disarm_preflt_s - 0.1)
    assert fm.armed()
    fly(fm, fm.config.disarm_preflt_s, fm.config.disarm_preflt_s + 0.1)
    assert not fm.armed()


def airborne_hold(alt=5.0):
    fm = grounded()
    fm.arm(0.0)
    fm.takeoff(0.0, alt)
    t, p, _, _ = fly(fm, 0.02, 12.0)
    fm.pop_events()
    return fm, t, p


def test_offboard_rules_and_setpoint_loss():
    fm, t, p = airborne_hold()
    res = fm.set_mode(Mode.OFFBOARD, t)
    assert not res.ok and not res.bad_param and fm.mode == Mode.HOLD
    assert fm.offboard_setpoint(t, (1.0, 0.0, -5.0), None, None, 0.0, None).ok
    assert fm.set_mode(Mode.OFFBOARD, t).ok and fm.mode == Mode.OFFBOARD
    # stream for 8 s -> reaches the setpoint
    for k in range(400):
        tk = t + 0.02 * k
        fm.offboard_setpoint(tk, (1.0, 0.0, -5.0), None, None, 0.0, None)
        ref = step(fm, meas(tk, p))
        p = ref.p[0]
    assert_allclose(p, (1.0, 0.0, -5.0), atol=0.02)
    t_last = t + 0.02 * 399
    t2, p, _, _ = fly(fm, t_last + 0.02, t_last + fm.config.offboard_loss_s + 0.1, p0=p)
    assert fm.mode == Mode.HOLD
    fly(fm, t2 + 0.02, t_last + fm.config.offboard_loss_s + fm.config.offboard_land_s + 0.2,
        p0=p)
    assert fm.mode == Mode.LAND
    texts = [e.text for e in fm.pop_events()]
    assert "Failsafe: offboard lost, holding" in texts and "Failsafe: landing" in texts


def test_offboard_velocity_and_yaw_rate_feedforward():
    fm, t, p = airborne_hold()
    fm.offboard_setpoint(t, None, (0.5, 0.0, 0.0), None, None, 0.2)
    fm.set_mode(Mode.OFFBOARD, t)
    for k in range(500):
        tk = t + 0.02 * k
        fm.offboard_setpoint(tk, None, (0.5, 0.0, 0.0), None, None, 0.2)
        ref = step(fm, meas(tk, p))
        p = ref.p[0]
    assert_allclose(ref.p[1], (0.5, 0.0, 0.0), atol=1e-3)
    assert_allclose(ref.psi[1], 0.2, atol=1e-3)


@pytest.mark.parametrize("p, ok", [((0.0, 0.0, -10.0), True), ((199.0, 0.0, -10.0), True),
                                   ((150.0, 150.0, -10.0), False), ((0.0, 0.0, -151.0), False),
                                   ((math.inf, 0.0, -1.0), False)])
def test_geofence_setpoints(p, ok):
    fm = grounded()
    res = fm.offboard_setpoint(0.0, p, None, None, None, None)
    assert res.ok == ok and fm.in_fence(p) == ok
    assert res.bad_param == (not ok)


def test_gcs_heartbeat_failsafe():
    fm, t, p = airborne_hold()
    fm.set_config(FlightConfig(gcs_timeout_s=2.0, gcs_land_after_s=3.0))
    fm.gcs_heartbeat(t)
    fly(fm, t, t + 1.9, p0=p)
    assert fm.mode == Mode.HOLD and not fm.pop_events()
    fly(fm, t + 1.9, t + 2.1, p0=p)
    assert [e.text for e in fm.pop_events()] == ["Failsafe: GCS link lost, holding"]
    fly(fm, t + 2.1, t + 5.2, p0=p)
    assert fm.mode == Mode.LAND


def test_singularity_and_link_loss_land():
    class Out:
        singular = True

    fm, t, p = airborne_hold()
    fm.after_control(meas(t, p), Out())
    assert fm.mode == Mode.LAND
    fm2, t, p = airborne_hold()
    fm2.set_link_healthy(False, t)
    assert fm2.mode == Mode.LAND


def test_mission_walk_reached_events():
    fm = grounded()
    steps = [MissionStep("TAKEOFF", (0.0, 0.0, -3.0)),
             MissionStep("WAYPOINT", (4.0, 0.0, -3.0), math.radians(90.0), 1.0),
             MissionStep("WAYPOINT", (4.0, 3.0, -4.0), math.nan, 0.0, 0.3),
             MissionStep("LAND", (0.0, 0.0, 0.0))]
    assert fm.set_mission(steps, 0.0).ok
    assert fm.arm(0.0).ok and fm.set_mode(Mode.MISSION, 0.0).ok
    t, p, refs, _ = fly(fm, 0.02, 60.0)
    ev = fm.pop_events()
    reached = [e.reached_seq for e in ev if e.reached_seq is not None]
    assert reached == [0, 1, 2, 3] and not fm.armed() and fm.mission_done
    times = [e.t_s for e in ev if e.reached_seq is not None]
    assert times[2] - times[1] > 1.0  # the 1 s hold at item 1 comes before the next leg
    assert_allclose(p, (0.0, 0.0, p[2]), atol=1e-6)
    assert p[2] > -fm.config.land_alt_m
    yaws = [r.psi[0] for r in refs if r is not None]
    assert_allclose(max(yaws), math.pi / 2, atol=1e-6)


def test_mission_on_ground_needs_takeoff():
    # PX4 (MIS_TKO_LAND_REQ 0): a first waypoint is fine, the vehicle climbs to it first;
    # a mission with nothing to climb to before its landing is refused
    fm = grounded()
    fm.set_mission([MissionStep("LAND", (1.0, 0.0, 0.0))], 0.0)
    fm.arm(0.0)
    res = fm.set_mode(Mode.MISSION, 0.0)
    assert not res.ok and "take off" in res.reason
    fm.set_mission([MissionStep("WAYPOINT", (1.0, 0.0, -2.0))], 0.0)
    assert fm.set_mode(Mode.MISSION, 0.0).ok
    assert not fm.set_mission([MissionStep("WAYPOINT", (500.0, 0.0, -2.0))], 0.0).ok


def test_trajectory_mode_is_the_paper_scenario():
    traj = paper_trajectory()
    fm = FlightManager(trajectory=traj, airborne_start=True)
    assert fm.armed() and fm.mode == Mode.TRAJECTORY and fm.landed == Landed.IN_AIR
    for t in (0.0, 12.5, 33.0):
        assert step(fm, meas(t, (0.0, 0.0, -100.0))) == traj.sample(t)
    assert fm.set_mode(Mode.HOLD, 33.0).ok
    ref = step(fm, meas(33.02, (0.0, 0.0, -100.0)))
    r0 = traj.sample(33.0)  # HOLD continues from the reference: p + v dt, same velocity
    expected = [a + 0.02 * b for a, b in zip(r0.p[0], r0.p[1], strict=True)]
    assert_allclose(ref.p[0], expected, atol=1e-3)
    assert_allclose(ref.p[1], r0.p[1], atol=0.05)


def test_disarm_in_air_needs_force():
    fm = FlightManager(trajectory=Hover((0.0, 0.0, -10.0)), airborne_start=True)
    step(fm, meas(0.0, (0.0, 0.0, -10.0)))
    assert not fm.disarm(0.0).ok and fm.armed()
    assert fm.disarm(0.0, force=True).ok and not fm.armed()


def test_mission_jump_brakes_then_flies_to_the_new_item():
    """set_mission_current mid-leg: the reference velocity stays continuous (brake within the
    acceleration limit, no step), then a new leg reaches the jumped-to item."""
    fm = grounded()
    steps = [MissionStep("TAKEOFF", (0.0, 0.0, -3.0)),
             MissionStep("WAYPOINT", (10.0, 0.0, -3.0)),
             MissionStep("WAYPOINT", (10.0, 10.0, -3.0)),
             MissionStep("WAYPOINT", (0.0, 3.0, -3.0))]
    fm.set_mission(steps, 0.0)
    assert fm.arm(0.0).ok and fm.set_mode(Mode.MISSION, 0.0).ok
    t, p, refs0, _ = fly(fm, 0.02, 5.0)
    while fm.mission_current == 0:
        t, p, more, _ = fly(fm, t + 0.02, t + 0.5, p0=p)
        refs0 += more
    t, p, more, _ = fly(fm, t + 0.02, t + 8.0, p0=p)  # mid-leg toward item 1
    refs0 += more
    assert fm.mission_current == 1 and abs(refs0[-1].p[1][0]) > 0.3  # moving
    assert fm.set_mission_current(3, t).ok and fm.mission_current == 3
    t, p, refs, _ = fly(fm, t + 0.02, t + 25.0, p0=p)
    reached = [e.reached_seq for e in fm.pop_events() if e.reached_seq is not None]
    assert reached == [0, 3] and fm.mission_done and fm.mode == Mode.HOLD
    assert_allclose(p, (0.0, 3.0, -3.0), atol=0.02)
    seq = [r for r in refs0[-1:] + refs if r is not None]
    dv = max(math.dist(a.p[1], b.p[1]) for a, b in zip(seq, seq[1:], strict=False))
    assert dv <= fm.config.max_accel_m_s2 * 0.02 * 1.05  # no velocity step at the jump
    assert max(r.p[0][0] for r in seq) < 10.0  # item 1 was abandoned on the way


def test_mission_current_outside_a_run():
    fm = grounded()
    fm.set_mission([MissionStep("TAKEOFF", (0.0, 0.0, -2.0)),
                    MissionStep("WAYPOINT", (1.0, 0.0, -2.0))], 0.0)
    res = fm.set_mission_current(2, 0.0)
    assert not res.ok and res.bad_param and fm.mission_current == 0
    fm.missions.done = True
    assert fm.set_mission_current(1, 0.0).ok
    assert (fm.mission_current, fm.mission_done, fm.mode) == (1, False, Mode.HOLD)


class _Singular:
    singular = True


@pytest.mark.parametrize("mission", [False, True])
def test_touchdown_guard_trip_is_not_a_failsafe(mission):
    """Landing pushes the target below ground, so T_z falls through the guard's floor at
    touchdown: near the ground while landing that is no failsafe (no event, mode kept); the
    land detector then disarms as usual."""
    fm, t, p = airborne_hold(2.0)
    if mission:
        fm.set_mission([MissionStep("LAND", (math.nan, math.nan, 0.0))], t)
        assert fm.set_mode(Mode.MISSION, t).ok
    else:
        assert fm.land(t).ok
    mode = fm.mode
    while -p[2] > 0.1:
        t, p, _, _ = fly(fm, t + 0.02, t + 0.2, p0=p)
        assert fm.mode == mode
    fm.pop_events()
    fm.after_control(meas(t, p), _Singular())
    assert fm.mode == mode and fm.pop_events() == []
    for k in range(1, 80):  # at rest on the ground
        step(fm, meas(t + 0.02 * k, (p[0], p[1], 0.0)))
    texts = [e.text for e in fm.pop_events()]
    assert not fm.armed() and "Disarmed: landed" in texts
    assert any(e == "Mission item 0 reached" for e in texts) == mission


def test_guard_trip_high_while_landing_is_reported_and_keeps_landing():
    fm, t, p = airborne_hold(5.0)
    fm.land(t)
    fm.pop_events()
    fm.after_control(meas(t, p), _Singular())
    assert fm.mode == Mode.LAND
    assert [e.text for e in fm.pop_events()] == ["Failsafe: controller singular"]


def test_sim_restart_on_the_ground_disarms_and_link_restore_is_reported():
    fm, t, p = airborne_hold(3.0)
    fm.set_link_healthy(False, t)
    assert fm.mode == Mode.LAND and fm.armed()
    fm.set_link_healthy(True, t + 1.0)
    fm.on_sim_restarted(meas(t + 1.0))  # the new world: on the ground at home
    texts = [e.text for e in fm.pop_events()]
    assert texts[-3:] == ["Sim link restored", "Sim restarted", "Disarmed: sim restarted"]
    assert not fm.armed() and fm.last_reference is None and fm.prearm_check().ok
