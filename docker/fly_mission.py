"""Fly a mission file with plain pymavlink: upload, arm, MISSION_START, wait, landed + disarmed.

The stand-in for ``glmav-gcs fly`` that docker/test.sh uses when that subcommand is not
installed; it talks only standard MAVLink, so it also checks that the containerised autopilot
serves an ordinary script on UDP 14540 + i.

    python docker/fly_mission.py FILE [--connect udpin:127.0.0.1:14540] [--max-time S]
    python docker/fly_mission.py --arm-check [--connect ...]     # arm, then disarm, on the ground

Progress lines on stdout; exit 0 when the vehicle reached every item and landed disarmed (or, with
--arm-check, accepted arm and disarm), 1 on a runtime failure (no vehicle, refused, timeout),
2 on bad usage or a bad mission file (one line on stderr).
"""

from __future__ import annotations

import argparse
import sys
import time

from pymavlink import mavutil

from gcs_tools.plans.files import PlanError, items_to_mavlink, load_plan

M = mavutil.mavlink


class Failure(Exception):
    pass


def say(msg: str) -> None:
    print(f"fly: {msg}", flush=True)


class Link:
    def __init__(self, spec: str, timeout: float):
        self.mav = mavutil.mavlink_connection(spec, source_system=255, source_component=190)
        self.timeout = timeout
        self.sysid = 0
        self.reached: list[int] = []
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
            elif kind == "MISSION_ITEM_REACHED" and m.seq not in self.reached:
                self.reached.append(m.seq)
                say(f"reached item {m.seq}")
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

    def upload(self, msgs: list) -> None:
        n = len(msgs)
        for _attempt in range(3):
            self.mav.mav.mission_count_send(self.sysid, 1, n, M.MAV_MISSION_TYPE_MISSION)
            while True:
                m = self.recv(("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"),
                              timeout=2.0)
                if m is None:
                    break  # resend the count
                if m.get_type() == "MISSION_ACK":
                    if m.type != M.MAV_MISSION_ACCEPTED:
                        raise Failure(f"mission refused (MAV_MISSION_RESULT {m.type})")
                    say(f"mission of {n} items uploaded")
                    return
                if not 0 <= m.seq < n:
                    raise Failure(f"vehicle asked for item {m.seq} of {n}")
                self.mav.mav.send(msgs[m.seq])
        raise Failure("mission upload: no answer")


def fly(link: Link, msgs: list, max_time: float) -> None:
    link.upload(msgs)
    link.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, what="arm")
    link.command(M.MAV_CMD_MISSION_START, 0, len(msgs) - 1, what="mission start")
    end = time.monotonic() + max_time
    last = len(msgs) - 1
    while time.monotonic() < end:
        link.recv(("HEARTBEAT",), timeout=0.5)
        if last in link.reached and not link.armed:
            say(f"mission done: reached {link.reached}, landed and disarmed")
            return
    raise Failure(f"mission not done after {max_time:g} s (reached {link.reached}, "
                  f"armed {link.armed})")


def arm_check(link: Link) -> None:
    link.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, what="arm")
    link.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, what="disarm")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="fly_mission.py", description=__doc__.split("\n")[0])
    ap.add_argument("file", nargs="?", help="mission .plan or .csv")
    ap.add_argument("--connect", default="udpin:127.0.0.1:14540")
    ap.add_argument("--timeout", type=float, default=10.0, help="wait for the vehicle, s")
    ap.add_argument("--max-time", type=float, default=120.0, help="mission wall time, s")
    ap.add_argument("--arm-check", action="store_true", help="arm and disarm only")
    args = ap.parse_args(argv)
    if (args.file is None) != args.arm_check:
        print("fly_mission.py: give a mission FILE or --arm-check", file=sys.stderr)
        return 2
    items = []
    if args.file is not None:
        try:
            items = load_plan(args.file)
        except (PlanError, OSError) as exc:
            print(f"fly_mission.py: {exc}", file=sys.stderr)
            return 2
    try:
        link = Link(args.connect, args.timeout)
        link.heartbeat()
        if args.arm_check:
            arm_check(link)
        else:
            fly(link, items_to_mavlink(items, link.sysid, 1), args.max_time)
    except (Failure, OSError) as exc:
        print(f"fly_mission.py: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
