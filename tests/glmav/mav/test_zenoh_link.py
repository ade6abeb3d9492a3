"""ZenohLink on loopback: real MAVLink frames between sessions and processes, queue bounds,
routing by target_system, garbage on the keys, telemetry JSON, the sim link, the session pool."""

import json
import time
from dataclasses import replace as dataclass_replace

import numpy as np
import pytest
import zenoh
from numpy.testing import assert_allclose
from pymavlink.dialects.v20 import common as c

from glmav.mav import codec
from glmav.mav import zenoh_link as zl
from glmav.mav.connection import open_link
from glmav.mav.zenoh_config import ZenohOptions, build_config, open_sessions
from tests.procs import free_port

TIMEOUT = 5.0  # s, bound of every wait in this file


def _pack(msg, sysid=1, compid=1, seq=0) -> bytes:
    mav = c.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.seq = seq
    return msg.pack(mav)


def _heartbeat(sysid=1, seq=0) -> bytes:
    return _pack(c.MAVLink_heartbeat_message(2, 12, 129, 7, 4, 3), sysid, 1, seq)


def _command_long(target, sysid=255) -> bytes:
    return _pack(c.MAVLink_command_long_message(target, 1, 400, 0, 1.0, 0, 0, 0, 0, 0, 0.5),
                 sysid, 190)


def _pair(tmp=None):
    """(listening options, connecting options) on a free loopback port: two sessions."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    return (ZenohOptions(listen=(ep,), session="a"), ZenohOptions(connect=(ep,), session="b"))


def _send_until_received(sender, data, receiver, timeout=TIMEOUT):
    """Send ``data`` every 20 ms until ``receiver`` has samples (declarations take a moment to
    propagate); the samples."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        sender.send(data)
        if receiver.wait(0.02):
            got = receiver.recv_samples()
            while receiver.wait(0.1):  # until the probes still in flight are in
                got += receiver.recv_samples()
            return got
    return []


@pytest.fixture
def vehicle_and_gcs():
    a, b = _pair()
    v = zl.vehicle_link(a, sysid=3).open()
    g = zl.gcs_link(b).open()
    yield v, g
    v.close()
    g.close()


def test_heartbeat_round_trip_between_two_sessions(vehicle_and_gcs):
    v, g = vehicle_and_gcs
    hb = _heartbeat(sysid=3)
    samples = _send_until_received(v, hb, g)
    assert samples, "no sample within the timeout"
    assert {s.key for s in samples} == {"glmav/3/mavlink/out"}
    assert all(s.payload == hb for s in samples)  # one frame per sample, byte for byte
    msg = c.MAVLink(None).decode(bytearray(samples[0].payload))
    assert (msg.get_type(), msg.get_srcSystem(), msg.custom_mode) == ("HEARTBEAT", 3, 7)
    assert g.known_vehicles == {3}
    cmd = _command_long(target=3)
    g.send(cmd)
    assert v.wait(TIMEOUT)
    got = v.recv_samples()
    assert [s.payload for s in got] == [cmd]
    assert got[0].key == "glmav/3/mavlink/in"


def test_gcs_routes_by_target_system_and_broadcasts_untargeted():
    a, b = _pair()
    links = {s: zl.vehicle_link(a, sysid=s).open() for s in (4, 5)}
    g = zl.gcs_link(b).open()
    try:
        for s, link in links.items():
            assert _send_until_received(link, _heartbeat(s), g)
        assert g.known_vehicles == {4, 5}
        g.send(_command_long(target=5))
        assert links[5].wait(TIMEOUT)
        assert [x.payload for x in links[5].recv_samples()] == [_command_long(target=5)]
        hb = _heartbeat(sysid=255)  # no target_system: to every known vehicle
        g.send(hb)
        for link in links.values():
            assert link.wait(TIMEOUT)
            assert [x.payload for x in link.recv_samples()] == [hb]
        g.send(b"\x01\x02garbage")  # not a frame: not sent, counted
        assert g.stats.no_target == 1
    finally:
        g.close()
        for link in links.values():
            link.close()


def _all_target_messages():
    return sorted(zl.TARGET_OFFSETS)


@pytest.mark.parametrize("msgid", _all_target_messages())
def test_target_offset_matches_pymavlink_decoder(msgid):
    """Frame a payload of distinct non-zero bytes; pymavlink's decoder must read target_system
    from the byte our offset table names."""
    info = codec.REGISTRY[msgid]
    payload = bytes((k % 200) + 33 for k in range(info.max_len))  # printable: char fields decode
    frame = codec.encode_frame(msgid, payload, sysid=9)
    msg = c.MAVLink(None).decode(bytearray(frame))
    parsed = codec.decode_frame(frame)
    assert zl.target_system_of(parsed) == msg.target_system


def test_target_of_truncated_payload_is_broadcast():
    frame = codec.decode_frame(_command_long(target=0))  # MAVLink 2 drops trailing zeros
    assert zl.target_system_of(frame) == 0
    assert zl.target_system_of(codec.decode_frame(_heartbeat())) is None


def test_split_concatenated_frames():
    frames = [_heartbeat(seq=1), _command_long(7), _heartbeat(seq=2)]
    assert zl.split_concatenated(b"".join(frames)) == frames
    bad = b"".join(frames) + b"\xfd\x09"  # a cut frame: leave the whole thing to the parser
    assert zl.split_concatenated(bad) == [bad]
    assert zl.split_concatenated(b"noise") == [b"noise"]


def test_vehicle_send_publishes_one_frame_per_sample(vehicle_and_gcs):
    v, g = vehicle_and_gcs
    assert _send_until_received(v, _heartbeat(3), g)
    frames = [_heartbeat(3, seq=k) for k in range(5)]
    v.send(b"".join(frames))
    end = time.monotonic() + TIMEOUT
    got = []
    while len(got) < 5 and time.monotonic() < end:
        g.wait(0.05)
        got += g.recv_samples()
    assert [s.payload for s in got] == frames


@pytest.mark.parametrize("queue_len, n", [(1, 5), (4, 10), (16, 16)])
def test_receive_queue_drops_oldest_and_counts(queue_len, n):
    ep = f"tcp/127.0.0.1:{free_port()}"
    a = ZenohOptions(listen=(ep,), session="a")
    b = ZenohOptions(connect=(ep,), session="b", queue_len=queue_len)
    v = zl.vehicle_link(a, sysid=2).open()
    g = zl.gcs_link(b).open()
    try:
        assert _send_until_received(v, _heartbeat(2), g)
        base, dropped0 = g.stats.samples_received, g.stats.dropped_queue
        for k in range(n):
            v.send(_heartbeat(2, seq=k))
        end = time.monotonic() + TIMEOUT
        while g.stats.samples_received < base + n and time.monotonic() < end:
            time.sleep(0.01)
        got = g.recv_samples()
        seqs = [codec.decode_frame(s.payload).seq for s in got]
        assert seqs == list(range(max(0, n - queue_len), n))  # the newest queue_len survive
        assert g.stats.dropped_queue - dropped0 == max(0, n - queue_len)
    finally:
        v.close()
        g.close()


GARBAGE_CASES = {
    "empty": b"",
    "noise": np.random.default_rng(7).integers(0, 256, 300, dtype=np.uint8).tobytes(),
    "magic_only": b"\xfd" * 40,
    "cut_frame": _heartbeat(5)[:-3],
    "bad_crc": _heartbeat(5)[:-1] + bytes([_heartbeat(5)[-1] ^ 0xFF]),
    "unknown_msgid": b"\xfd\x01\x00\x00\x00\x05\x01\xff\xff\xff\x00\x00\x00",
}


@pytest.mark.parametrize("name", sorted(GARBAGE_CASES))
def test_garbage_on_the_keys_is_counted_not_fatal(name):
    """A rogue peer publishes garbage on the out key, then a valid frame: the subscriber keeps
    working, the consumer's parser recovers exactly the valid frame and counts the garbage."""
    from gcs_tools.stack.bridge import valid_frames

    a, b = _pair()
    rogue = zenoh.open(build_config(a))
    g = zl.gcs_link(b).open()
    try:
        pub = rogue.declare_publisher("glmav/5/mavlink/out")
        hb = _heartbeat(5)
        end = time.monotonic() + TIMEOUT
        while not g.wait(0.02) and time.monotonic() < end:
            pub.put(b"probe")
        time.sleep(0.05)
        g.recv_samples()
        garbage = GARBAGE_CASES[name]
        pub.put(garbage)
        pub.put(hb)
        got = []
        while len(got) < 2 and time.monotonic() < end:
            g.wait(0.05)
            got += g.recv_samples()
        assert [s.payload for s in got] == [garbage, hb]
        parser = codec.StreamParser()
        frames = [f for s in got for f in valid_frames(s.payload, parser)]
        assert frames == [hb]
        cnt = parser.counters
        assert cnt.frames_ok == 1
        assert cnt.bytes_received == len(garbage) + len(hb)
        assert cnt.bytes_discarded == len(garbage)
        assert zl.TelemetryEncoder()(garbage) is None
    finally:
        g.close()
        rogue.close()


def test_telemetry_json_matches_pymavlink_to_dict():
    ep = f"tcp/127.0.0.1:{free_port()}"
    v = open_link(f"zenoh:?listen={ep}&sysid=6&telemetry=1&session=a", role="vehicle")
    watcher = zenoh.open(build_config(ZenohOptions(connect=(ep,))))
    got = []
    sub = watcher.declare_subscriber(
        "glmav/6/telemetry/*",
        lambda s: got.append((str(s.key_expr), str(s.encoding), s.payload.to_string())))
    try:
        hb = _heartbeat(6)
        end = time.monotonic() + TIMEOUT
        while not got and time.monotonic() < end:
            v.send(hb)
            time.sleep(0.02)
        key, enc, text = got[0]
        assert key == "glmav/6/telemetry/HEARTBEAT"
        assert enc == "application/json"
        ref = c.MAVLink(None).decode(bytearray(hb)).to_dict()
        assert json.loads(text) == ref
    finally:
        sub.undeclare()
        watcher.close()
        v.close()


def test_sim_link_keeps_one_step_per_sample():
    ep = f"tcp/127.0.0.1:{free_port()}"
    sitl = open_link(f"zenoh:?listen={ep}&sysid=2&session=s", role="sitl")
    ap = open_link(f"zenoh:?connect={ep}&sysid=2&session=p", role="autopilot-sim")
    try:
        step = b"".join(_heartbeat(2, seq=k) for k in range(3))  # the frames of one step
        samples = _send_until_received(sitl, step, ap)
        assert samples and all(s.payload == step for s in samples)
        assert samples[0].key == "glmav/2/sim/sensor"
        act = _command_long(2)
        samples = _send_until_received(ap, act, sitl)
        assert samples and samples[0].key == "glmav/2/sim/actuator"
        assert ap.recv() == b""  # nothing echoed back on the sensor side
    finally:
        sitl.close()
        ap.close()


@pytest.mark.parametrize("low_a, low_b", [(True, False), (False, True), (False, False)])
def test_lowlatency_and_standard_transports_interoperate(low_a, low_b):
    ep = f"tcp/127.0.0.1:{free_port()}"
    a = ZenohOptions(listen=(ep,), session="a", lowlatency=low_a)
    b = ZenohOptions(connect=(ep,), session="b", lowlatency=low_b)
    with zl.vehicle_link(a, sysid=3) as v, zl.gcs_link(b) as g:
        samples = _send_until_received(v, _heartbeat(3), g)
        assert samples and samples[0].payload == _heartbeat(3)


def test_links_share_one_session_per_options_and_open_lazily():
    ep = f"tcp/127.0.0.1:{free_port()}"
    opts = ZenohOptions(listen=(ep,), session="shared")
    before = open_sessions()
    links = [zl.vehicle_link(opts, sysid=s) for s in (1, 2, 3)]
    assert open_sessions() == before  # constructors open nothing
    for link in links:
        link.open()
    assert open_sessions() == before + 1
    assert links[0].session is links[2].session
    links[0].close()
    links[1].close()
    assert open_sessions() == before + 1
    links[2].close()
    assert open_sessions() == before


def test_fileno_is_readable_when_samples_wait(vehicle_and_gcs):
    import select

    v, g = vehicle_and_gcs
    assert _send_until_received(v, _heartbeat(3), g)
    fd = g.fileno()
    assert select.select([fd], [], [], 0.0)[0] == []
    v.send(_heartbeat(3, seq=1))
    assert select.select([fd], [], [], TIMEOUT)[0] == [fd]
    assert [codec.decode_frame(s.payload).seq for s in g.recv_samples()] == [1]
    assert select.select([fd], [], [], 0.0)[0] == []  # drained with the queue


@pytest.mark.parametrize("timeout", [0.0, 0.05, 0.2])
def test_wait_times_out_without_data(timeout):
    opts = ZenohOptions(listen=(f"tcp/127.0.0.1:{free_port()}",), session="w")
    with zl.vehicle_link(opts, sysid=9) as v:
        t0 = time.monotonic()
        assert v.wait(timeout) is False
        assert_allclose(time.monotonic() - t0, timeout, atol=0.1)
        assert v.recv() == b""


# --- the sim link's receive: zenoh's ring, a blocking recv, the watchdog's wake ---------------


def _sim_pair(queue_len: int = 4096):
    """(simulator link, autopilot link) of sysid 4 in two sessions, subscribed, and matched."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    sitl = zl.sitl_sim_link(ZenohOptions(listen=(ep,), session="s", queue_len=queue_len), 4)
    ap = zl.autopilot_sim_link(ZenohOptions(connect=(ep,), session="p", queue_len=queue_len), 4)
    sitl.open()
    ap.open()
    sitl.watch_matching()
    ap.watch_matching()
    end = time.monotonic() + TIMEOUT
    while not (sitl.matched and ap.matched):
        assert time.monotonic() < end, "the sim link never matched"
        time.sleep(0.01)
    return sitl, ap


def test_sim_link_receives_through_zenohs_ring_not_a_callback():
    sitl, ap = _sim_pair()
    try:
        assert isinstance(sitl, zl.SimZenohLink) and isinstance(ap, zl.SimZenohLink)
        with pytest.raises(TypeError, match="not selectable"):
            sitl.fileno()
        steps = [_heartbeat(4, seq=k) for k in range(3)]
        assert _send_until_received(sitl, steps[0], ap)
        for s in steps:
            sitl.send(s)
        got = []
        end = time.monotonic() + TIMEOUT
        while len(got) < 3 and time.monotonic() < end:
            if ap.wait(0.1):
                got += ap.recv_payloads()
        assert got == steps  # in order, each once
    finally:
        sitl.close()
        ap.close()


@pytest.mark.parametrize("timeout", [0.0, 0.05, 0.2])
def test_sim_link_wait_times_out_and_its_wakes_never_surface(timeout):
    sitl, ap = _sim_pair()
    try:
        for _ in range(3):  # each wait times out on its own wake, not on an earlier one
            t0 = time.monotonic()
            assert ap.wait(timeout) is False
            assert_allclose(time.monotonic() - t0, timeout, atol=0.1)
        time.sleep(0.05)  # a late wake of the last wait lands in the ring
        assert ap.recv_payloads() == [] and ap.recv() == b""
        step = _heartbeat(4, seq=9)
        samples = _send_until_received(sitl, step, ap)
        assert samples and all(s.payload == step for s in samples)
    finally:
        sitl.close()
        ap.close()


@pytest.mark.parametrize("queue_len, n", [(1, 5), (4, 10), (16, 16)])
def test_sim_link_ring_keeps_the_newest_samples(queue_len, n):
    sitl, ap = _sim_pair(queue_len)
    # a callback link in the autopilot's session counts what reached it (and the ring)
    counter = zl.ZenohLink(dataclass_replace(ap.options, queue_len=64), None, ap.sub_key).open()
    try:
        assert _send_until_received(sitl, _heartbeat(4), ap)
        while counter.recv_samples():
            pass
        base = counter.stats.samples_received
        for k in range(n):
            sitl.send(_heartbeat(4, seq=k))
        end = time.monotonic() + TIMEOUT
        while counter.stats.samples_received < base + n and time.monotonic() < end:
            time.sleep(0.01)
        time.sleep(0.05)  # the ring is filled in the same dispatch
        seqs = [codec.decode_frame(p).seq for p in ap.recv_payloads()]
        assert seqs == list(range(max(0, n - queue_len), n))
    finally:
        counter.close()
        sitl.close()
        ap.close()


def test_sim_link_wait_ends_when_the_other_end_leaves():
    sitl, ap = _sim_pair()
    try:
        assert _send_until_received(ap, _command_long(4), sitl)
        ap.close()
        t0 = time.monotonic()
        while sitl.matched and time.monotonic() - t0 < TIMEOUT:
            assert sitl.wait(TIMEOUT) is False  # ended by the matching change, not the timeout
        assert not sitl.matched
        assert time.monotonic() - t0 < TIMEOUT / 2
    finally:
        sitl.close()
        ap.close()
