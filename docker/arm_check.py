"""Arm, then disarm, a vehicle on the ground with plain pymavlink.

docker/test.sh runs it against the containerised autopilot: it talks only standard MAVLink (no
project code), so it checks that the autopilot serves an ordinary script on UDP 14540 + i.

    python docker/arm_check.py [--connect udpin:127.0.0.1:14540] [--timeout S]

Progress lines on stdout; exit 0 when the vehicle accepted arm and disarm, 1 on a runtime failure
(no vehicle, refused, timeout), 2 on bad usage (argparse).
"""

from __future__ import annotations

import argparse
import sys
import time

from pymavlink import mavutil

M = mavutil.mavlink


class Failure(Exception):
    pass


def say(msg: str) -> None:
    print(f"arm_check: {msg}", flush=True)


class Link:
    def __init__(self, spec: str, timeout: float):
        self.mav = mavutil.mavlink_connection(spec, source_system=255, source_component=190)
        self.timeout = timeout
        self.sysid = 0
        self.armed = False

    def recv(self, kinds: tuple[str, ...], pred=None, timeout: float | None = None):
        end = time.monotonic() + (self.timeout if timeout is None else timeout)
        while time.monotonic() < end:
            m = self.mav.recv_match(blocking=True, timeout=0.1)
            if m is None or (self.sysid and m.get_srcSystem() != self.sysid):
                continue
            kind = m.get_type()
            if kind == "HEARTBEAT" and m.get_srcComponent() == 1:
                self.armed = bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
            elif kind == "STATUSTEXT":
                say(f"vehicle: {m.text}")
            if kind in kinds and (pred is None or pred(m)):
                return m
        return None

    def heartbeat(self) -> None:
        """Wait for the vehicle, announcing ourselves as a GCS meanwhile (so udpout: works)."""
        end = time.monotonic() + self.timeout
        hb = None
        while hb is None and time.monotonic() < end:
            self.mav.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            hb = self.recv(("HEARTBEAT",), lambda m: m.get_srcComponent() == 1
                           and m.type != M.MAV_TYPE_GCS, timeout=0.5)
        if hb is None:
            raise Failure(f"no vehicle heartbeat within {self.timeout:g} s")
        self.sysid = hb.get_srcSystem()
        say(f"vehicle sysid {self.sysid}")

    def command(self, cmd: int, *params: float, what: str) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        for attempt in range(3):
            self.mav.mav.command_long_send(self.sysid, 1, cmd, attempt, *p)
            ack = self.recv(("COMMAND_ACK",), lambda m: m.command == cmd, timeout=2.0)
            if ack is None:
                continue
            if ack.result != M.MAV_RESULT_ACCEPTED:
                raise Failure(f"{what} refused (MAV_RESULT {ack.result})")
            say(f"{what} accepted")
            return
        raise Failure(f"{what}: no COMMAND_ACK")


def arm_check(link: Link) -> None:
    link.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, what="arm")
    link.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, what="disarm")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="arm_check.py", description=__doc__.split("\n")[0])
    ap.add_argument("--connect", default="udpin:127.0.0.1:14540")
    ap.add_argument("--timeout", type=float, default=10.0, help="wait for the vehicle, s")
    args = ap.parse_args(argv)
    try:
        link = Link(args.connect, args.timeout)
        link.heartbeat()
        arm_check(link)
    except (Failure, OSError) as exc:
        print(f"arm_check.py: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
