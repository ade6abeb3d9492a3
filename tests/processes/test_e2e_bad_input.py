"""Bad input on the real autopilot while it hovers: hypothesis-generated garbage datagrams,
corrupted frames and well-formed frames with absurd fields (NaN, inf, wrong targets), then
known bad commands with their expected ACKs. The process never dies, telemetry keeps flowing to
the ground station, the hover stays within 10 cm, and a well-formed NAV_LAND still lands it."""

from __future__ import annotations

import math
import socket
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from autopilot.commander.modes import Mode
from autopilot.mavlink.commands import HANDLERS, mode_from_custom
from tests.autopilot.mavlink.test_robust import field_values
from tests.e2e_vehicle import M, Vehicle

pytestmark = [pytest.mark.processes, pytest.mark.slow]

HOVER = (0.0, 0.0, -2.0)
IMPLEMENTED = set(HANDLERS)
FUZZED = [M.MAVLink_command_long_message, M.MAVLink_command_int_message,
          M.MAVLink_set_position_target_local_ned_message, M.MAVLink_param_set_message,
          M.MAVLink_param_request_read_message, M.MAVLink_mission_item_int_message,
          M.MAVLink_mission_request_int_message, M.MAVLink_timesync_message,
          M.MAVLink_heartbeat_message, M.MAVLink_mission_set_current_message]
FUZZER = M.MAVLink(None, srcSystem=254, srcComponent=190)


def frames(sysid: int):
    """Datagrams: raw bytes, MAVLink-looking junk, valid frames with random fields (commands
    limited to unimplemented ids, so any answer must be UNSUPPORTED), and those corrupted."""

    @st.composite
    def valid(draw):
        cls = draw(st.sampled_from(FUZZED))
        fields = draw(field_values(cls))
        if "target_system" in fields:
            fields["target_system"] = draw(st.sampled_from([0, sysid, sysid, sysid + 1, 1]))
        if "command" in fields:
            fields["command"] = draw(st.integers(0, 65535).filter(lambda c: c not in IMPLEMENTED))
        return cls(**fields).pack(FUZZER)

    @st.composite
    def corrupted(draw):
        buf = bytearray(draw(valid()))
        for _ in range(draw(st.integers(1, 4))):
            buf[draw(st.integers(0, len(buf) - 1))] = draw(st.integers(0, 255))
        return bytes(buf)

    return st.one_of(st.binary(max_size=300), st.binary(max_size=60).map(lambda b: b"\xfd" + b),
                     st.binary(max_size=60).map(lambda b: b"\xfe" + b), valid(), corrupted())


def nan_setpoint(v: Vehicle) -> None:
    mask = M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
    v.mav.mav.set_position_target_local_ned_send(0, v.sysid, 1, M.MAV_FRAME_LOCAL_NED, mask,
                                                 math.nan, 0, -2, 0, 0, 0, 0, 0, 0, 0, 0)


KNOWN = [  # (command, params, expected result)
    (M.MAV_CMD_DO_SET_MODE, (math.nan, 6, 0), M.MAV_RESULT_DENIED),
    (M.MAV_CMD_DO_SET_MODE, (1, 99, 0), M.MAV_RESULT_DENIED),
    (M.MAV_CMD_COMPONENT_ARM_DISARM, (math.nan,), M.MAV_RESULT_DENIED),
    (M.MAV_CMD_COMPONENT_ARM_DISARM, (0,), M.MAV_RESULT_TEMPORARILY_REJECTED),  # in the air
    (M.MAV_CMD_DO_REPOSITION, (-1, 0, 0, math.nan, math.inf, 8.5, 490), M.MAV_RESULT_DENIED),
    (M.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, math.nan, math.nan, math.nan, math.inf),
     M.MAV_RESULT_DENIED),
    (M.MAV_CMD_SET_MESSAGE_INTERVAL, (math.nan, 1000), M.MAV_RESULT_DENIED),
    (M.MAV_CMD_REQUEST_MESSAGE, (math.inf,), M.MAV_RESULT_DENIED),
    (M.MAV_CMD_DO_SET_MISSION_CURRENT, (3,), M.MAV_RESULT_DENIED),  # no mission
    (31337, (1, 2, 3), M.MAV_RESULT_UNSUPPORTED),
]


def counters(v: Vehicle) -> dict[str, int]:
    """The vehicle's NAMED_VALUE_INT counters (SIG_REJ, BAD_MSG, SP_DROP), freshly sent."""
    got: dict[str, int] = {}
    assert v.settle(1.1)  # a full 1 Hz period after whatever was sent
    while len(got) < 3:
        m = v.wait("NAMED_VALUE_INT", timeout=2.0)
        got[m.name] = m.value
    return got


def test_bad_input_while_hovering():
    v = Vehicle(speed=2.0)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    worst = [0.0]
    n_pos = [0]

    def track(m):
        if m.get_type() == "LOCAL_POSITION_NED":
            worst[0] = max(worst[0], math.dist((m.x, m.y, m.z), HOVER))
            n_pos[0] += 1

    try:
        assert v.ready() is not None, v.logs()
        assert v.climb_to(2.0, 60.0), v.logs()
        assert v.settle(1.0)  # the climb's transient
        v.on_message = track
        targets = [("127.0.0.1", 14580 + v.k), ("127.0.0.1", 18570 + v.k)]
        sent = [0]
        parser = M.MAVLink(None)
        acks = []

        def answers():  # the fuzzer gets answers (and, once it sent a valid frame, telemetry)
            while True:
                try:
                    data = sock.recv(65536)
                except BlockingIOError:
                    return
                acks.extend(m for m in parser.parse_buffer(data) or []
                            if m.get_type() == "COMMAND_ACK")

        @settings(max_examples=600, deadline=None, database=None,
                  suppress_health_check=list(HealthCheck))
        @given(data=frames(v.sysid), port=st.sampled_from([0, 1]))
        def blast(data, port):
            sock.sendto(data, targets[port])
            sent[0] += 1
            v.recv(0.003)
            answers()

        t0 = time.monotonic()
        blast()
        for k in range(5):  # known valid fuzzer commands, so that some answers must come back
            cmd = M.MAVLink_command_long_message(v.sysid, 1, 31337 + k, 0, *([math.nan] * 7))
            sock.sendto(cmd.pack(FUZZER), targets[k % 2])
        assert v.settle(0.3)
        answers()
        blast_s = time.monotonic() - t0
        assert v.ap.p.poll() is None, v.logs()
        # every COMMAND_ACK to the fuzzer (unimplemented ids only) is UNSUPPORTED
        assert len(acks) >= 5 and {a.result for a in acks} == {M.MAV_RESULT_UNSUPPORTED}
        # known bad commands from the ground station: the documented ACKs
        for cmd, params, expected in KNOWN:
            ack = v.command(cmd, *params)
            assert ack is not None and ack.result == expected, (cmd, params, ack)
        v.mav.mav.command_long_send(v.sysid + 1, 1, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0)
        v.mav.mav.command_long_send(v.sysid, 7, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0)
        assert v.wait("COMMAND_ACK", timeout=0.5) is None  # not addressed to us: ignored
        counts0 = counters(v)
        sock.sendto(b"\xfd\x20\x00\x00\x07\xfe\xbe\x4c\x00", targets[0])  # a truncated frame
        v.setpoint(*HOVER)  # a good one (stored, unused in HOLD) re-arms the one-time warning
        t_sp = time.monotonic()
        nan_setpoint(v)
        assert v.wait_text("Setpoint dropped: setpoint not finite", 2.0, since=t_sp)
        assert v.settle(2.4)
        assert mode_from_custom(v.heartbeat().custom_mode) == Mode.HOLD and v.armed()
        counts = counters(v)
        assert counts["SP_DROP"] == counts0["SP_DROP"] + 1
        assert counts["BAD_MSG"] == counts0["BAD_MSG"] + 1 and counts["SIG_REJ"] == 0
        assert counts0["BAD_MSG"] > 0  # the fuzz was counted too
        assert v.last["SYS_STATUS"].errors_count2 == min(counts["BAD_MSG"], 65535)
        assert n_pos[0] > 100 and worst[0] < 0.1, (worst, n_pos, blast_s, sent)
        # a well-formed command still works
        v.on_message = None
        assert v.command(M.MAV_CMD_NAV_LAND).result == M.MAV_RESULT_ACCEPTED
        st_ = v.wait("EXTENDED_SYS_STATE",
                     lambda m: m.landed_state == M.MAV_LANDED_STATE_ON_GROUND, 40.0)
        assert st_ is not None
        assert v.settle(0.3)
        assert not v.armed() and v.ap.p.poll() is None
    finally:
        sock.close()
        v.close()
