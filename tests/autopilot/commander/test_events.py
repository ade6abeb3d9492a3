"""autopilot.commander.events: MAV_SEVERITY values and the STATUSTEXT-sized event."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from autopilot.commander import events as ev


def test_severities_are_mavlinks():
    assert (ev.EMERGENCY, ev.CRITICAL, ev.WARNING, ev.NOTICE, ev.INFO) == (
        mavlink.MAV_SEVERITY_EMERGENCY, mavlink.MAV_SEVERITY_CRITICAL,
        mavlink.MAV_SEVERITY_WARNING, mavlink.MAV_SEVERITY_NOTICE, mavlink.MAV_SEVERITY_INFO)


def test_text_is_cut_to_the_statustext_field():
    long = "x" * 49 + "yz"
    e = ev.event(3, ev.WARNING, long)
    assert e.text == "x" * 49 + "y" and len(e.text) == ev.TEXT_MAX == 50
    st = mavlink.MAVLink_statustext_message
    assert dict(zip(st.ordered_fieldnames, st.array_lengths, strict=True))["text"] == ev.TEXT_MAX
    assert isinstance(e.t_s, float) and e.t_s == 3.0
    assert (e.severity, e.reached_seq) == (ev.WARNING, None)


def test_event_fields_and_reached_seq():
    e = ev.event(1.5, ev.INFO, "Reached item 2", reached_seq=2)
    assert e == ev.Event(1.5, 6, "Reached item 2", 2)
    assert ev.event(0, ev.INFO, "short").text == "short"
