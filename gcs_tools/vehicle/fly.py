"""``glmav-gcs fly FILE``: validate and upload a mission, arm, take off, fly it, land.

Steps, one progress line per event: the file is validated (``gcs_tools.plans.files``; a bad file
exits 2 before anything is sent), uploaded, the vehicle armed (if it is not), taken off to the
first item's altitude when the mission does not start with a takeoff item, the mission started
(MISSION_START) and watched: every MISSION_ITEM_REACHED is printed, vehicle warnings too. When
the last item is reached the vehicle is landed (unless the mission's last item landed it) and
``fly`` waits for it to disarm. Exit 0 only if every item was reached and the vehicle ended
disarmed; 1 if an item was not reached within ``--max-time`` s, the vehicle left MISSION mode
(a failsafe), disarmed early, or refused a step.
"""

from __future__ import annotations

import sys

from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.plans.files import MissionItem, items_to_mavlink
from gcs_tools.vehicle.client import ClientError, VehicleClient
from gcs_tools.vehicle.commands import (
    link_parser,
    positive,
    run,
    say,
    wait_altitude,
    wait_disarmed,
    wait_until,
)
from gcs_tools.vehicle.mission import load_mission_file

M = mavlink
MODE_GRACE_S = 1.5  # heartbeats come at 1 Hz: the mode seen may lag a transition this long


def fly(client: VehicleClient, items: list[MissionItem], *, timeout: float = 5.0,
        max_time_s: float = 300.0, report=say) -> list[int]:
    """Run ``items`` on the vehicle (see module doc); the sequence numbers reached, in order.
    Raises ClientError on any failure."""
    n = len(items)
    who = f"system {client.target[0]}"
    client.on_statustext = lambda sev, text: (report(f"{who}: vehicle: {text}")
                                              if sev <= M.MAV_SEVERITY_WARNING else None)
    client.mission_upload(items_to_mavlink(items, *client.target), timeout=max(timeout, 0.2 * n))
    report(f"{who}: uploaded {n} items")
    if not client.armed:
        client.arm(timeout=timeout)
        report(f"{who}: armed")
    if items[0].command != "NAV_TAKEOFF":
        alt = items[0].altitude_m
        client.takeoff(alt, timeout)
        report(f"{who}: taking off to {alt:g} m")
        if not wait_altitude(client, alt, max_time_s):
            raise ClientError(f"takeoff to {alt:g} m not completed within {max_time_s:g} s")
    first_reached = len(client.reached)
    client.require(M.MAV_CMD_MISSION_START, (0, n - 1), "mission start", timeout)
    t0 = client.clock()
    report(f"{who}: mission started")
    done: list[int] = []
    while len(set(done)) < n:
        client.pump(0.1)
        for seq in client.reached[first_reached + len(done):]:
            done.append(seq)
            cmd = items[seq].command.removeprefix("NAV_") if 0 <= seq < n else "?"
            report(f"{who}: item {seq} reached ({cmd}), {len(set(done))}/{n}")
        if len(set(done)) >= n:
            break
        missing = next(k for k in range(n) if k not in done)
        elapsed = client.clock() - t0
        why = client.last_statustext()
        why = f" (vehicle: {why})" if why else ""
        if elapsed > max_time_s:
            raise ClientError(f"item {missing} not reached within {max_time_s:g} s{why}")
        if elapsed > MODE_GRACE_S and not client.armed:
            raise ClientError(f"vehicle disarmed before item {missing} was reached{why}")
        if elapsed > MODE_GRACE_S and client.mode != "MISSION":
            raise ClientError(f"vehicle left MISSION mode (now {client.mode}) before item "
                              f"{missing} was reached{why}")
    report(f"{who}: mission complete")
    # the vehicle disarms itself after a landing item; give its heartbeat time to say so
    landed_by_mission = items[-1].command == "NAV_LAND"
    if landed_by_mission:
        wait_until(client, lambda: not client.armed, MODE_GRACE_S + 1.0)
    if client.armed and not landed_by_mission:
        client.land(timeout)
        report(f"{who}: landing")
    if not wait_disarmed(client, max_time_s):
        raise ClientError(f"vehicle not landed and disarmed within {max_time_s:g} s")
    report(f"{who}: landed and disarmed")
    return done


def main(argv=None) -> int:
    p = link_parser("fly", "upload a mission, arm, take off, fly it, land, wait for disarm")
    p.add_argument("file", metavar="FILE", help="QGroundControl .plan, mission .csv or .yaml")
    p.add_argument("--max-time", type=positive, default=300.0, metavar="S",
                   help="give up if an item or the landing takes longer (default 300 s)")

    def act(c, a, items):
        fly(c, items, timeout=a.timeout, max_time_s=a.max_time)
        return 0
    return run(p, argv, act, lambda a: load_mission_file(a.file))


if __name__ == "__main__":
    sys.exit(main())
