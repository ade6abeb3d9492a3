"""The commander's events stay bounded when nobody drains them (glmav-autopilot --no-gcs builds
no ground-station surface, the only caller of pop_events; the in-process flights neither)."""

from __future__ import annotations

from autopilot.commander.modes import EVENTS_KEPT, FlightManager
from tests.gcs_surface import meas, step


def test_undrained_events_keep_the_newest_and_count_the_rest():
    fm = FlightManager()
    step(fm, meas(0.0, (0.0, 0.0, -5.0)))  # in the air, disarmed: every arm is refused
    n = 3 * EVENTS_KEPT + 7
    for k in range(n):
        assert not fm.arm(0.001 * k).ok  # one "Arming denied" event each
    assert len(fm.events) == EVENTS_KEPT
    assert fm.events_dropped == n - EVENTS_KEPT
    out = fm.pop_events()
    assert [e.t_s for e in out] == [0.001 * k for k in range(n - EVENTS_KEPT, n)]
    assert {e.text for e in out} == {"Arming denied: not on the ground"}
    assert fm.pop_events() == [] and fm.events_dropped == n - EVENTS_KEPT


def test_drained_events_lose_nothing():
    fm = FlightManager()
    step(fm, meas(0.0, (0.0, 0.0, -5.0)))
    got = []
    for k in range(3 * EVENTS_KEPT):
        fm.arm(0.001 * k)
        if k % 10 == 9:
            got += fm.pop_events()
    got += fm.pop_events()
    assert len(got) == 3 * EVENTS_KEPT and fm.events_dropped == 0
