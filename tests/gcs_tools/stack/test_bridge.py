"""The zenoh <-> UDP bridge: pymavlink on UDP sees zenoh vehicles; GCS frames reach the in keys."""

import os
import signal
import socket
import threading
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as c

from gcs_tools.stack import bridge as br
from glmav.mav import codec
from glmav.mav import zenoh_link as zl
from glmav.mav.zenoh_config import ZenohOptions
from tests.procs import Proc, free_port

TIMEOUT = 5.0


def _pack(msg, sysid, compid=1, signed=False) -> bytes:
    mav = c.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    if signed:
        mav.signing.secret_key = bytes(range(32))
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = 1000
    return msg.pack(mav)


def _hb(sysid, signed=False) -> bytes:
    return _pack(c.MAVLink_heartbeat_message(2, 12, 129, 7, 4, 3), sysid, signed=signed)


def _cmd(target, sysid=255) -> bytes:
    return _pack(c.MAVLink_command_long_message(target, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
                 sysid, 190)


# --- pure routing -------------------------------------------------------------------------------


@pytest.mark.parametrize("datagram, known, routed, lost", [
    (_cmd(3), {3, 4}, [(3, _cmd(3))], 0),
    (_cmd(9), set(), [(9, _cmd(9))], 0),  # a target not seen yet is still honoured
    (_cmd(0), {4, 3}, [(3, _cmd(0)), (4, _cmd(0))], 0),  # target 0: broadcast
    (_hb(255), {2, 1}, [(1, _hb(255)), (2, _hb(255))], 0),  # no target field
    (_hb(255), set(), [], 1),
    (_cmd(3) + _cmd(4), {3}, [(3, _cmd(3)), (4, _cmd(4))], 0),  # two frames in one datagram
    (_hb(255, signed=True), {1}, [(1, _hb(255, signed=True))], 0),  # forwarded as is
    (b"not mavlink at all", {1}, [], 0),
    (b"", {1}, [], 0),
])
def test_route_frames(datagram, known, routed, lost):
    parser = codec.StreamParser()
    assert br.route_frames(datagram, known, parser) == (routed, lost)
    cnt = parser.counters
    assert cnt.bytes_received == len(datagram)
    assert cnt.bytes_received == cnt.bytes_ok + cnt.bytes_discarded + parser.buffered


def test_valid_frames_salvages_frames_around_garbage():
    parser = codec.StreamParser()
    data = b"\x00junk" + _hb(1) + b"\xfd\x05" + _cmd(2)
    frames = br.valid_frames(data, parser)
    assert [codec.decode_frame(f) for f in frames] == [codec.decode_frame(_hb(1)),
                                                       codec.decode_frame(_cmd(2))]
    assert frames == [_hb(1), _cmd(2)]  # unsigned MAVLink 2 frames re-encode byte for byte
    assert parser.counters.frames_ok == 2


# --- the running bridge -------------------------------------------------------------------------


@pytest.fixture
def running_bridge():
    """A bridge on a free zenoh port towards a free UDP port; yields (bridge, udp port, opts)."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    udp_port = free_port(socket.SOCK_DGRAM)
    stop, ready = threading.Event(), threading.Event()
    box = {}

    def on_ready(b):
        box["b"] = b
        ready.set()

    th = threading.Thread(target=lambda: box.update(stats=br.bridge(
        f"zenoh:?listen={ep}&session=bridge", (udp_port,), stop=stop, ready=on_ready)))
    th.start()
    assert ready.wait(TIMEOUT)
    yield box["b"], udp_port, ZenohOptions(connect=(ep,), session="veh")
    stop.set()
    th.join(TIMEOUT)
    assert not th.is_alive()


def _heartbeat_until_seen(vehicle, sysid, mav_conn):
    end = time.monotonic() + TIMEOUT
    while time.monotonic() < end:
        vehicle.send(_hb(sysid))
        msg = mav_conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.05)
        if msg is not None:
            return msg
    return None


def test_pymavlink_sees_a_zenoh_vehicle_and_commands_it(running_bridge):
    b, udp_port, vopts = running_bridge
    m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{udp_port}", source_system=255,
                                   source_component=190)
    v = zl.vehicle_link(vopts, sysid=7).open()
    try:
        hb = _heartbeat_until_seen(v, 7, m)
        assert hb is not None, "no HEARTBEAT on UDP"
        assert (hb.get_srcSystem(), hb.type, hb.autopilot, hb.custom_mode) == (7, 2, 12, 7)
        assert hb.get_msgbuf() == _hb(7)  # byte for byte
        v.recv_samples()
        m.mav.command_long_send(7, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        assert v.wait(TIMEOUT), "COMMAND_LONG did not reach glmav/7/mavlink/in"
        (sample,) = v.recv_samples()
        assert sample.key == "glmav/7/mavlink/in"
        cmd = c.MAVLink(None).decode(bytearray(sample.payload))
        assert (cmd.get_type(), cmd.target_system, cmd.command, cmd.param1) == (
            "COMMAND_LONG", 7, 400, 1.0)
        assert cmd.get_srcSystem() == 255
    finally:
        v.close()
        m.close()


def test_garbage_datagrams_and_samples_do_not_stop_the_bridge(running_bridge):
    b, udp_port, vopts = running_bridge
    m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{udp_port}", source_system=255)
    v = zl.vehicle_link(vopts, sysid=4).open()
    try:
        assert _heartbeat_until_seen(v, 4, m) is not None
        v.send(b"\xfd\xfd\xfdgarbage on the out key")
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for port in b.local_ports:
            sock.sendto(b"\xfe\x09garbage datagram", ("127.0.0.1", port))
            sock.sendto(_cmd(4), ("127.0.0.1", port))
        sock.close()
        assert v.wait(TIMEOUT)
        time.sleep(0.05)
        assert [s.payload for s in v.recv_samples()] == [_cmd(4)]
        end = time.monotonic() + TIMEOUT
        while b.stats.zenoh_parser.bytes_discarded == 0 and time.monotonic() < end:
            time.sleep(0.01)
        assert b.stats.zenoh_parser.bytes_discarded == len(b"\xfd\xfd\xfdgarbage on the out key")
        assert b.stats.udp_parser.bytes_discarded == len(b"\xfe\x09garbage datagram")
        assert _heartbeat_until_seen(v, 4, m) is not None  # still forwarding
    finally:
        v.close()
        m.close()


@pytest.mark.parametrize("argv, fragment", [
    (["--zenoh", "udp:127.0.0.1:1"], "needs a zenoh: connection string"),
    (["--zenoh", "zenoh:?mode=bogus"], "bad mode='bogus'"),
    (["--udp", "0"], "bad UDP port 0"),
    (["--udp", "x"], "invalid int value"),
    (["--frobnicate"], "unrecognized arguments"),
])
def test_main_bad_arguments_exit_2_with_one_line(argv, fragment, capsys):
    assert br.main(argv) == 2
    err = capsys.readouterr().err
    assert fragment in err
    assert err.count("\n") == 1


@pytest.mark.processes
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_main_shuts_down_cleanly_on_signals(sig):
    ep = f"tcp/127.0.0.1:{free_port()}"
    p = Proc("gcs_tools.stack.bridge", "--zenoh", f"zenoh:?listen={ep}", "--udp",
             str(free_port(socket.SOCK_DGRAM)))
    try:
        assert p.wait_for("glmav-gcs bridge: zenoh", 10.0) is not None, p.text()
        os.kill(p.p.pid, sig)
        assert p.wait(TIMEOUT) == 0
        assert "stopped; 0 frames to UDP" in p.text()
    finally:
        p.kill()
