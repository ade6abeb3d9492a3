"""The mission items PX4 flies, through the FlightManager with perfect tracking (the measurement
is the last reference): the climb before a mission started on the ground without a takeoff
(issue 14.1), DO_JUMP repeat counts, camera items passed over, DO_CHANGE_SPEED, NAV_LOITER_TIME,
NAV_LOITER_UNLIM, NAV_DELAY, NAV_RETURN_TO_LAUNCH and the executor's pause/continue."""

from __future__ import annotations

import math

from numpy.testing import assert_allclose

from autopilot.commander.config import FlightConfig
from autopilot.commander.modes import FlightManager, Mode
from autopilot.navigation.mission import LegLimits, MissionExecutor
from glmav.mission import MissionStep
from tests.autopilot.navigation.test_mission_items import Host, _at
from tests.gcs_surface import fly, meas, step

DT = 0.02


def wp(n, e, d, hold=0.0):
    return MissionStep("WAYPOINT", (n, e, d), hold_s=hold)


def run(steps, t1, config=None, p0=(0.0, 0.0, 0.0)):
    """Arm on the ground, start the mission, fly it to t1: (fm, events, refs)."""
    fm = FlightManager(config or FlightConfig())
    step(fm, meas(0.0, p0))
    assert fm.set_mission(list(steps), 0.0).ok
    assert fm.arm(0.0).ok
    assert fm.start_mission(0.0).ok, fm.pop_events()
    events = []
    refs = []
    t, p = 0.0, p0
    while t < t1 - 1e-9:
        t_end, p, rs, _ = fly(fm, t + DT, min(t + 5.0, t1), DT, p0=p)
        refs += [(t + DT * (k + 1), r) for k, r in enumerate(rs)]
        events += fm.pop_events()
        t = t_end
    return fm, events, refs


def reached(events):
    return [e.reached_seq for e in events if e.reached_seq is not None]


def reached_at(events, seq, nth=0):
    return [e.t_s for e in events if e.reached_seq == seq][nth]


def test_mission_from_the_ground_climbs_first_then_flies():
    # PX4 (MIS_TKO_LAND_REQ 0): a first waypoint 10 m north at 4 m: climb at home to 4 m
    fm, events, refs = run([wp(10.0, 0.0, -4.0)], 40.0)
    assert "Mission: takeoff to 4 m first" in [e.text for e in events]
    assert reached(events) == [0]
    climb = [r for _, r in refs if r is not None and r.p[0][2] > -3.99]
    assert max(abs(r.p[0][0]) for r in climb) < 1e-9  # no horizontal motion while climbing
    assert_allclose(refs[-1][1].p[0] if refs[-1][1] else fm.last_reference.p[0],
                    (10.0, 0.0, -4.0), atol=1e-6)
    # a first item lower than the takeoff altitude: climb to TAKEOFF_ALT_M (2.5 m) first
    fm, events, refs = run([wp(3.0, 0.0, -1.0)], 30.0)
    assert min(r.p[0][2] for _, r in refs if r is not None) <= -2.5 + 1e-9
    assert reached(events) == [0]


def test_do_jump_repeats_its_loop_repeat_times():
    steps = [MissionStep("TAKEOFF", (0.0, 0.0, -2.0)), wp(3.0, 0.0, -2.0), wp(3.0, 3.0, -2.0),
             MissionStep("DO_JUMP", (math.nan,) * 3, jump_to=1, repeat=2),
             wp(0.0, 0.0, -2.0)]
    fm, events, _ = run(steps, 120.0)
    # PX4: the jump is taken `repeat` times, so the loop body flies 3 times
    assert reached(events) == [0, 1, 2, 1, 2, 1, 2, 3, 4]
    assert [e.text for e in events if "jump" in e.text] == [
        "Mission: jump to item 1 (1/2)", "Mission: jump to item 1 (2/2)"]
    assert fm.mission_done and fm.mode == Mode.HOLD


def test_camera_items_are_passed_over_with_a_statustext():
    cam = MissionStep("CAMERA", (math.nan,) * 3, name="IMAGE_START_CAPTURE")
    steps = [MissionStep("TAKEOFF", (0.0, 0.0, -2.0)), cam, wp(2.0, 0.0, -2.0)]
    fm, events, _ = run(steps, 40.0)
    assert reached(events) == [0, 1, 2]
    assert "IMAGE_START_CAPTURE skipped: no camera" in [e.text for e in events]
    assert reached_at(events, 1) == reached_at(events, 0)  # no time spent on it


def test_change_speed_sets_the_cruise_speed_of_the_next_legs():
    fast = MissionStep("DO_CHANGE_SPEED", (math.nan,) * 3, speed_m_s=2.0)
    steps = [MissionStep("TAKEOFF", (0.0, 0.0, -2.0)), wp(20.0, 0.0, -2.0), fast,
             wp(0.0, 0.0, -2.0)]
    fm, events, refs = run(steps, 120.0)
    assert reached(events) == [0, 1, 2, 3]
    t1 = reached_at(events, 1)
    speeds_a = [math.hypot(*r.p[1][:2]) for t, r in refs if r is not None and t < t1]
    speeds_b = [math.hypot(*r.p[1][:2]) for t, r in refs if r is not None and t > t1]
    # each leg's peak speed is its cruise speed (the min-snap leg is rescaled to it)
    assert_allclose(max(speeds_a), 1.0, rtol=0.02)
    assert_allclose(max(speeds_b), 2.0, rtol=0.02)


def test_loiter_time_holds_its_time_and_delay_holds_in_place():
    def times(hold):
        steps = [MissionStep("TAKEOFF", (0.0, 0.0, -2.0)),
                 MissionStep("LOITER_TIME", (2.0, 0.0, -2.0), hold_s=hold),
                 MissionStep("DELAY", (math.nan,) * 3, hold_s=hold)]
        _, events, refs = run(steps, 40.0)
        return [reached_at(events, k) for k in range(3)], refs
    (a0, a1, a2), _ = times(0.0)
    (b0, b1, b2), refs = times(3.0)
    assert a0 == b0
    assert_allclose(b1 - b0 - (a1 - a0), 3.0, atol=DT + 1e-9)  # LOITER_TIME: 3 s more
    assert_allclose(b2 - b1 - (a2 - a1), 3.0, atol=DT + 1e-9)  # DELAY: 3 s more
    held = [r.p[0] for t, r in refs if r is not None and b1 < t < b2]
    assert_allclose(held, [(2.0, 0.0, -2.0)] * len(held), atol=1e-6)  # it stays put


def test_loiter_unlimited_is_never_reached_until_the_current_item_changes():
    steps = [MissionStep("TAKEOFF", (0.0, 0.0, -2.0)),
             MissionStep("LOITER_UNLIM", (2.0, 0.0, -2.0)), wp(0.0, 2.0, -2.0)]
    fm, events, _ = run(steps, 60.0)
    assert reached(events) == [0] and fm.mission_current == 1 and fm.mode == Mode.MISSION
    assert "Mission item 1: loitering" in [e.text for e in events]
    assert fm.set_mission_current(2, 60.0).ok  # MISSION_SET_CURRENT moves it on
    t, p, _, _ = fly(fm, 60.0 + DT, 90.0, DT, p0=fm.last_reference.p[0])
    assert reached(fm.pop_events()) == [2]


def test_return_to_launch_item_enters_rtl_mode_which_lands_at_home():
    steps = [MissionStep("TAKEOFF", (0.0, 0.0, -3.0)), wp(8.0, 0.0, -3.0),
             MissionStep("RETURN_TO_LAUNCH", (math.nan,) * 3)]
    fm, events, refs = run(steps, 120.0)
    # as PX4: the item hands over to the RTL mode (reached there), which climbs, flies home,
    # lands and disarms
    assert reached(events) == [0, 1, 2]
    texts = [e.text for e in events]
    assert texts.index("Mode RTL") < texts.index("Mission item 2 reached")
    assert "Landing detected" in texts and not fm.armed()
    assert_allclose(fm.meas.p_ned_m[:2], (0.0, 0.0), atol=1e-6)  # at home


def test_pause_brakes_and_holds_then_continue_flies_on():
    ex = MissionExecutor(LegLimits(1.0, 1.0, 0.5, 0.5))
    ex.load([wp(10.0, 0.0, -2.0)])
    host = Host()
    ex.begin(0.0, None, _at(0.0, (0.0, 0.0, -2.0)), host)
    ref = ex.leg_reference(4.0)
    assert ex.pause(4.0, ref, _at(4.0, ref.p[0]), host)
    kind, (stop, _psi) = host.calls[-2][1], host.calls[-2][2]
    v = ref.p[1][0]
    assert kind == "main" and ex.leg_reference(4.1) is None  # the prefilter brakes
    assert_allclose(stop, (ref.p[0][0] + v * v / 1.0, 0.0, -2.0), atol=1e-12)  # v |v| / a
    assert ex.resume(5.0, ref, _at(5.0, ref.p[0]), host)
    assert ex.phase == "fly" and ex._goal == (10.0, 0.0, -2.0)
