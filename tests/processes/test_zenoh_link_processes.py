"""ZenohLink between two processes: a child vehicle's heartbeat reaches the parent's ground
station session, and the command the parent sends is acknowledged."""

import subprocess
import sys
import textwrap
import time

import pytest
from pymavlink.dialects.v20 import common as c

from glmav.mav import codec
from glmav.mav.connection import open_link
from tests.glmav.mav.test_zenoh_link import TIMEOUT, _command_long, _heartbeat
from tests.procs import ROOT, free_port

pytestmark = pytest.mark.processes


CHILD = textwrap.dedent("""
    import sys, time
    from pymavlink.dialects.v20 import common as c
    from glmav.mav.connection import open_link
    v = open_link(sys.argv[1], role="vehicle")
    mav = c.MAVLink(None, srcSystem=8, srcComponent=1)
    end = time.monotonic() + 10
    while time.monotonic() < end:
        v.send(c.MAVLink_heartbeat_message(2, 12, 129, 7, 4, 3).pack(mav))
        if v.wait(0.05):
            cmd = mav.decode(bytearray(v.recv()))
            ack = c.MAVLink_command_ack_message(cmd.command, 0, 0, 0, 255, 190).pack(mav)
            for _ in range(20):
                v.send(ack)
                time.sleep(0.02)
            v.close()
            sys.exit(0)
    sys.exit(3)
""")


def test_round_trip_between_two_processes():
    ep = f"tcp/127.0.0.1:{free_port()}"
    g = open_link(f"zenoh:?listen={ep}&session=gcs", role="gcs")
    child = subprocess.Popen([sys.executable, "-c", CHILD, f"zenoh:?connect={ep}&sysid=8"],
                             cwd=ROOT)
    try:
        end = time.monotonic() + TIMEOUT + 5  # the child's interpreter start included
        hb = None
        while hb is None and time.monotonic() < end:
            g.wait(0.05)
            for s in g.recv_samples():
                hb = s if s.sysid == 8 else hb
        assert hb is not None and hb.payload == _heartbeat(8, seq=codec.decode_frame(
            hb.payload).seq)
        g.send(_command_long(target=8))
        ack = None
        while ack is None and time.monotonic() < end:
            g.wait(0.05)
            for s in g.recv_samples():
                f = codec.decode_frame(s.payload)
                if f.msgid == codec.msgid_of("COMMAND_ACK"):
                    ack = c.MAVLink(None).decode(bytearray(s.payload))
        assert ack is not None and ack.command == 400
        assert child.wait(TIMEOUT) == 0
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
        g.close()
