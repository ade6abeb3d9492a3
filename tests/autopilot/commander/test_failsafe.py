"""autopilot.commander.failsafe: the link failsafes' state machines at their boundaries: the
OFFBOARD stream's age, the GCS heartbeat loss (once per loss, never on the ground), the sim link's
transitions and the delayed LAND."""

from __future__ import annotations

from autopilot.commander.failsafe import GcsLoss, LandTimer, OffboardStream, Setpoint, SimLink


def _sp(t):
    return Setpoint(t, (1.0, 2.0, -3.0), None, None, 0.5, None)


def test_offboard_stream_is_fresh_up_to_the_loss_time():
    s = OffboardStream()
    assert not s.fresh(0.0, 0.5)  # nothing received yet
    s.feed(_sp(10.0))
    assert s.setpoint == _sp(10.0)
    assert s.fresh(10.0, 0.5) and s.fresh(10.5, 0.5)  # age == loss_s: still fresh
    assert not s.fresh(10.5001, 0.5)
    s.feed(_sp(11.0))
    assert s.fresh(11.4, 0.5)


def test_gcs_loss_trips_once_per_loss():
    g = GcsLoss()
    assert not g.trips(100.0, 3.0, on_ground=False, landing=False)  # no heartbeat yet
    g.heartbeat(10.0)
    assert not g.trips(13.0, 3.0, on_ground=False, landing=False)  # age 3 s: not lost
    assert g.trips(13.1, 3.0, on_ground=False, landing=False)  # lost: trips
    assert g.lost
    assert not g.trips(20.0, 3.0, on_ground=False, landing=False)  # still lost: once only
    g.heartbeat(20.5)
    assert not g.trips(21.0, 3.0, on_ground=False, landing=False) and not g.lost
    assert g.trips(24.0, 3.0, on_ground=False, landing=False)  # a second loss trips again


def test_gcs_loss_is_off_with_timeout_zero_on_the_ground_and_while_landing():
    g = GcsLoss()
    g.heartbeat(0.0)
    assert not g.trips(100.0, 0.0, on_ground=False, landing=False)
    assert not g.trips(100.0, 3.0, on_ground=True, landing=False)
    assert not g.trips(100.0, 3.0, on_ground=False, landing=True)  # landing already
    assert g.lost  # but the loss is noted: no trip when the landing ends
    assert not g.trips(101.0, 3.0, on_ground=False, landing=False)


def test_sim_link_reports_only_changes():
    s = SimLink()
    assert s.healthy
    assert s.report(True) == ""
    assert s.report(False) == "lost" and not s.healthy
    assert s.report(False) == ""
    assert s.report(1) == "restored" and s.healthy is True


def test_land_timer_is_due_once_after_its_deadline_unless_cancelled():
    t = LandTimer()
    assert not t.due(1e9)
    t.start(5.0, 2.0)
    assert t.deadline_s == 7.0
    assert not t.due(6.999)
    assert t.due(7.0)
    assert not t.due(8.0)  # once
    t.start(10.0, 1.0)
    t.cancel()
    assert not t.due(20.0)
