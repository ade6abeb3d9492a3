"""The commander's behaviour held fixed: the scripted flights of tests/commander_flight.py give,
step for step, the recorded modes, references, attitude targets, events and request results
(tests/golden/commander_flight.txt.xz). It was recorded before the commander and the navigator
were split and held byte for byte across the split; it is re-made (python -m
tests.commander_flight) only with a change meant to alter the flights, e.g. the LAND speed."""

from __future__ import annotations

import pytest

from autopilot.commander.modes import Mode
from tests.commander_flight import compact, read_golden, record


@pytest.fixture(scope="module")
def lines():
    return record()


def test_scripted_flights_match_the_recording_byte_for_byte(lines):
    got, want = compact(lines), read_golden()
    if got != want:
        k = next((i for i, (a, b) in enumerate(zip(got, want, strict=False)) if a != b),
                 min(len(got), len(want)))
        context = "\n".join(got[max(k - 3, 0):k])
        pytest.fail(f"line {k} differs (H lines hash the steps before them)\n{context}\n"
                    f"recorded: {want[k] if k < len(want) else '<end>'}\n"
                    f"now:      {got[k] if k < len(got) else '<end>'}")


def test_the_flights_pass_through_every_mode_and_failsafe(lines):
    """The fixture's reach: a script that stopped exercising a path would hold nothing."""
    modes = {line.split()[2] for line in lines if line[0] == "S"}
    assert modes == {m.value for m in Mode}
    text = "\n".join(lines)
    for what in ("Failsafe: offboard lost, holding", "Failsafe: offboard lost, returning",
                 "Failsafe: landing", "Failsafe: GCS link lost, returning",
                 "Failsafe: sim link lost", "Failsafe: controller singular",
                 "Failsafe: geofence, holding", "Failsafe: geofence, returning",
                 "Failsafe: geofence, terminating", "Failsafe: geofence, landing",
                 "Disarmed: no takeoff", "Sim restarted", "RTL: to rally point 0",
                 "Mission: jump to item 1", "Mission: home set", "skipped: no camera",
                 "Mission: takeoff to 4 m first", "Mission finished: returning",
                 "Recovered", "Already higher than takeoff altitude"):
        assert what in text, what
