"""HeartbeatSources: one warning line when a sysid gets a second HEARTBEAT source."""

from pymavlink.dialects.v10 import common as c1
from pymavlink.dialects.v20 import common as c2

from gcs_tools.logs.logger import HeartbeatSources


def _hb(sysid, compid, v1=False):
    d = c1 if v1 else c2
    return d.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3).pack(d.MAVLink(None, sysid, compid))


def test_second_source_of_a_sysid_warns_once():
    hb = HeartbeatSources()
    a, b = ("127.0.0.1", 18570), ("127.0.0.1", 18571)
    assert hb.see(_hb(1, 1), a) is None
    assert hb.see(_hb(1, 1), a) is None  # the same source again
    assert hb.see(_hb(2, 1), b) is None  # another sysid
    w = hb.see(_hb(1, 1), b)
    assert w == ("warning: two HEARTBEAT sources with sysid 1: component 1 from udp "
                 "127.0.0.1:18570 and component 1 from udp 127.0.0.1:18571")
    assert hb.see(_hb(1, 1), b) is None and hb.see(_hb(1, 1), ("10.0.0.1", 1)) is None


def test_another_component_and_mavlink1_and_zenoh_sessions():
    hb = HeartbeatSources()
    assert hb.see(_hb(7, 1, v1=True), b"zid-a") is None
    w = hb.see(_hb(7, 100), b"zid-a")
    assert w is not None and "component 1 from zenoh session zid-a" in w
    assert "component 100" in w


def test_other_messages_and_garbage_are_ignored():
    hb = HeartbeatSources()
    st = c2.MAVLink_system_time_message(0, 0).pack(c2.MAVLink(None, 1, 1))
    for data in (st, b"", b"\xfd", b"\xfd\x09\x00\x00\x00\x01\x01", bytes(40)):
        assert hb.see(data, ("h", 1)) is None
        assert hb.see(data, ("h", 2)) is None
    assert hb.sources == {}
