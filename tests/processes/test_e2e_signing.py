"""MAVLink 2 signing on the real autopilot (--signing-key FILE), driven by pymavlink."""

from __future__ import annotations

import time

import pytest
from pymavlink import mavutil

from tests.e2e_vehicle import M, Vehicle

pytestmark = [pytest.mark.processes, pytest.mark.slow]

KEY = bytes(range(1, 33))


def _acks(conn, seconds: float) -> list:
    got = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        m = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.1)
        if m is not None:
            got.append(m)
    return got


def test_unsigned_and_wrongly_signed_ignored_and_counted_signed_answered(tmp_path):
    """3 unsigned and 2 wrongly signed COMMAND_LONGs get no ACK and are counted (SYS_STATUS
    errors_count1 and NAMED_VALUE_INT SIG_REJ = 5); one of the forged frames claims the user's
    own stream with a far-future timestamp and still does not lock the user out; a
    setup_signing() connection gets signed ACKs."""
    key_file = tmp_path / "signing.key"
    key_file.write_bytes(KEY)
    v = Vehicle(speed=2.0, ap_args=("--signing-key", str(key_file)), signing_key=KEY)
    port = 14580 + v.k  # the autopilot's script link
    plain = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=254)
    forged = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255,
                                        source_component=190)
    forged.setup_signing(bytes(32), sign_outgoing=True, initial_timestamp=2**47,
                         link_id=v.mav.mav.signing.link_id)
    try:
        hb = v.ready()
        assert hb is not None and hb.get_signed(), v.logs()  # the vehicle signs what it sends
        for _ in range(3):
            plain.mav.command_long_send(v.sysid, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                        M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
        for _ in range(2):
            forged.mav.command_long_send(v.sysid, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1,
                                         0, 0, 0, 0, 0, 0)
        assert _acks(plain, 1.0) == [] and _acks(forged, 0.2) == []
        assert not v.armed()
        assert v.settle(2.4)
        assert v.last["SYS_STATUS"].errors_count1 == 5
        sig = v.wait("NAMED_VALUE_INT", lambda m: m.name == "SIG_REJ", 2.0)
        assert sig is not None and sig.value == 5
        ack = v.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED and ack.get_signed()
        assert v.armed()
        ack = v.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        assert ack.result == M.MAV_RESULT_ACCEPTED and not v.armed()
        assert v.settle(2.4)
        assert v.last["SYS_STATUS"].errors_count1 == 5  # the signed ones were not counted
    finally:
        plain.close()
        forged.close()
        v.close()
