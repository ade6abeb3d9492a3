"""``glmav-gcs fly FILE``: validate and upload a mission, arm, fly it, land.

Steps, one progress line per event: the file is validated (``gcs_tools.plans.load``; a bad file
exits 2 before anything is sent); a plan that says where it was drawn (a ``.plan``
plannedHomePosition, a ``.waypoints`` line 0) must be flown there: if the vehicle's
HOME_POSITION is more than ``HOME_TOLERANCE_M`` away, ``fly`` refuses (exit 2) and prints the
``--home`` to start the simulator with. The plan is uploaded (with its fence and rally points),
the vehicle armed (if it is not), the mission started (MISSION_START; on the ground without a
takeoff item the vehicle climbs to the first item's altitude itself, as PX4) and watched: every
MISSION_ITEM_REACHED is printed, camera items passed over and vehicle warnings too. When the
items are reached (a NAV_LOITER_UNLIM is never reached: the items up to it) the vehicle is landed
(unless the mission's last item landed it: NAV_LAND or NAV_RETURN_TO_LAUNCH) and ``fly`` waits
for it to disarm. Exit 0 only if every item was reached and the vehicle ended disarmed; 1 if an
item was not reached within ``--max-time`` s, the vehicle left MISSION mode (a failsafe),
disarmed early, or refused a step.

``--home-from-plan``: the simulator's home is fixed when it starts (as PX4 SITL's
PX4_HOME_LAT/LON/ALT), and a DO_SET_HOME would move the home but not the vehicle; so this prints
the plan's home as the ``LAT,LON,ALT_M`` value of ``glmav-sitl --home`` (the autopilot takes its
home from the simulator's first fix) / ``glmav-stack up --home`` / GLMAV_HOME and exits without
connecting, e.g.
``glmav-stack up --home "$(glmav-gcs fly --home-from-plan survey.plan)"``.
"""

from __future__ import annotations

import math
import sys

from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.plans.plan import MissionItem, Plan
from gcs_tools.vehicle.client import ClientError, VehicleClient
from gcs_tools.vehicle.commands import (
    UsageError,
    fail,
    link_parser,
    positive,
    run,
    say,
    wait_disarmed,
    wait_until,
)
from gcs_tools.vehicle.mission import load_mission_file, upload_plan
from glmav.frames import geodetic_to_ned
from glmav.home import home_arg

M = mavlink
MODE_GRACE_S = 1.5  # heartbeats come at 1 Hz: the mode seen may lag a transition this long
HOME_TOLERANCE_M = 50.0  # a plan drawn farther than this from the vehicle's home is refused


class HomeMismatch(ClientError):
    """The plan was drawn elsewhere (exit 2)."""


def home_distance_m(plan_home, vehicle_home) -> float:
    """Horizontal distance between a plan's home (deg, deg, m) and the vehicle's (rad, rad, m)."""
    ned = geodetic_to_ned(math.radians(plan_home[0]), math.radians(plan_home[1]),
                          vehicle_home[2], vehicle_home)
    return math.hypot(float(ned[0]), float(ned[1]))


def check_home(client: VehicleClient, plan: Plan, timeout: float) -> None:
    """HomeMismatch if ``plan`` was drawn more than HOME_TOLERANCE_M from the vehicle's home."""
    if plan.home is None or not any(it.has_position and it.frame != "LOCAL_NED"
                                    for it in plan.items):
        return
    vh = client.home(timeout)
    d = home_distance_m(plan.home, vh)
    if d > HOME_TOLERANCE_M:
        raise HomeMismatch(
            f"{plan.file}: drawn at home {home_arg(*plan.home)}, {d:.0f} m from the vehicle's "
            f"home {home_arg(math.degrees(vh[0]), math.degrees(vh[1]), vh[2])}; start the "
            f"simulator there: glmav-sitl --home {home_arg(*plan.home)} (the autopilot takes "
            "it from the simulator; glmav-stack up --home, GLMAV_HOME in compose)")


def _expected(items: list[MissionItem]) -> list[int]:
    """The items a flight reaches: all of them, or those before the first NAV_LOITER_UNLIM."""
    stop = next((k for k, it in enumerate(items) if it.command == "NAV_LOITER_UNLIM"), None)
    return list(range(len(items) if stop is None else stop))


def fly(client: VehicleClient, mission: list[MissionItem] | Plan, *, timeout: float = 5.0,
        max_time_s: float = 300.0, report=say) -> list[int]:
    """Run ``mission`` (items, or a Plan with its fence and rally points) on the vehicle (see
    module doc); the sequence numbers reached, in order. Raises ClientError on any failure."""
    plan = mission if isinstance(mission, Plan) else Plan(list(mission))
    items = plan.items
    n = len(items)
    who = f"system {client.target[0]}"

    def on_text(sev, text):
        if sev <= M.MAV_SEVERITY_WARNING or "no camera" in text:
            report(f"{who}: vehicle: {text}")
    client.on_statustext = on_text
    check_home(client, plan, timeout)
    upload_plan(client, plan, timeout, report)
    report(f"{who}: uploaded {n} items")
    if not client.armed:
        client.arm(timeout=timeout)
        report(f"{who}: armed")
    first_reached = len(client.reached)
    client.require(M.MAV_CMD_MISSION_START, (0, n - 1), "mission start", timeout)
    t0 = client.clock()
    report(f"{who}: mission started")
    first = next((it for it in items if it.has_position), None)
    pos = client.latest("LOCAL_POSITION_NED")
    on_ground = pos is None or -pos.z < 0.5
    if first is not None and first.command != "NAV_TAKEOFF" and on_ground:
        alt = first.altitude_above(client.home(timeout)[2]) if first.frame == "GLOBAL" \
            else first.altitude_m
        report(f"{who}: taking off to {alt:g} m")
    want = set(_expected(items))
    done: list[int] = []
    while not want <= set(done):
        client.pump(0.1)
        for seq in client.reached[first_reached + len(done):]:
            done.append(seq)
            cmd = items[seq].command.removeprefix("NAV_") if 0 <= seq < n else "?"
            report(f"{who}: item {seq} reached ({cmd}), {len(set(done) & want)}/{len(want)}")
        if want <= set(done):
            break
        missing = min(want - set(done))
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
    landed_by_mission = len(want) == n and items[-1].command in ("NAV_LAND",
                                                                  "NAV_RETURN_TO_LAUNCH")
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
    p = link_parser("fly", "upload a mission, arm, fly it, land, wait for disarm")
    p.add_argument("file", metavar="FILE",
                   help="QGroundControl .plan, .waypoints, mission .csv or .yaml")
    p.add_argument("--max-time", type=positive, default=300.0, metavar="S",
                   help="give up if an item or the landing takes longer (default 300 s)")
    p.add_argument("--home-from-plan", action="store_true",
                   help="print the plan's home as the --home LAT,LON,ALT_M of glmav-sitl / "
                        "glmav-stack up and exit (the simulator's home is set at its start)")
    args, _ = p.parse_known_args(argv)
    if args.home_from_plan:
        try:
            plan = load_mission_file(args.file)
        except UsageError as exc:
            return fail(str(exc), 2)
        if plan.home is None:
            return fail(f"{args.file}: the file has no home (use a .plan with "
                        "plannedHomePosition or a .waypoints)", 2)
        print(home_arg(*plan.home))
        return 0

    def act(c, a, plan):
        try:
            fly(c, plan, timeout=a.timeout, max_time_s=a.max_time)
        except HomeMismatch as exc:
            return fail(str(exc), 2)
        return 0
    return run(p, argv, act, lambda a: load_mission_file(a.file))


if __name__ == "__main__":
    sys.exit(main())
