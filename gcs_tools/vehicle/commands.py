"""``glmav-gcs arm|disarm|takeoff ALT|land|mode NAME``, and what every vehicle subcommand shares.

Every vehicle subcommand takes ``--connect SPEC`` (default ``udpin:127.0.0.1:14540``, where a
PX4-style autopilot sends to scripts), ``--timeout S`` (the wait for the first HEARTBEAT and for
each protocol answer) and ``--target-system N`` (default: the first vehicle heard).
Exit codes: 0 done, 1 runtime failure (no vehicle, command refused, goal not reached), 2 bad
usage or bad file (then nothing is sent). Progress goes to stdout, one line per event; errors
go to stderr on one line.

``takeoff`` waits until the altitude is reached (``--no-wait``: only the ACK), ``land`` until the
vehicle has landed and disarmed; both give up after ``--max-time`` s.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable

from gcs_tools.vehicle.client import DEFAULT_CONNECT, ClientError, NoVehicle, VehicleClient, connect
from gcs_tools.vehicle.messages import MODE_NAMES, mode_custom
from glmav.mav.connection import parse_connection

PREFIX = "glmav-gcs"
TAKEOFF_TOLERANCE_M = 0.5


class UsageError(Exception):
    """Bad arguments or a bad file: exit 2, nothing sent."""


class Parser(argparse.ArgumentParser):
    def error(self, message: str):
        raise UsageError(message)


def positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return v


def finite(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return v


def link_parser(sub: str, description: str) -> Parser:
    """An argument parser with the link options every vehicle subcommand takes."""
    p = Parser(prog=f"{PREFIX} {sub}", description=description)
    p.add_argument("--connect", default=DEFAULT_CONNECT, metavar="SPEC",
                   help=f"connection string (default {DEFAULT_CONNECT})")
    p.add_argument("--timeout", type=positive, default=5.0, metavar="S",
                   help="seconds to wait for the vehicle's heartbeat and each answer (default 5)")
    p.add_argument("--target-system", type=int, default=None, metavar="N",
                   help="vehicle system id (default: the first heartbeat heard)")
    return p


def fail(message: str, code: int) -> int:
    print(f"{PREFIX}: {message}", file=sys.stderr, flush=True)
    return code


def say(message: str) -> None:
    print(message, flush=True)


def run(parser: Parser, argv, act: Callable, prepare: Callable | None = None) -> int:
    """Parse ``argv``, ``prepare(args)`` (validation: raise UsageError / ValueError -> exit 2,
    before anything is opened), connect, ``act(client, args, prepared) -> exit code``."""
    try:
        args = parser.parse_args(argv)
        if args.target_system is not None and not 1 <= args.target_system <= 255:
            raise UsageError(f"--target-system: must be 1-255, got {args.target_system}")
        parse_connection(args.connect)
        prepared = prepare(args) if prepare is not None else None
    except (UsageError, ValueError) as exc:
        return fail(str(exc), 2)
    try:
        client = connect(args.connect, args.timeout, target_system=args.target_system)
    except NoVehicle as exc:
        return fail(str(exc), 1)
    except OSError as exc:
        return fail(f"cannot open {args.connect}: {exc}", 1)
    try:
        return int(act(client, args, prepared) or 0)
    except ClientError as exc:
        return fail(str(exc), 1)
    except OSError as exc:  # the link failed (e.g. a TCP peer went away)
        return fail(f"link {args.connect} failed: {exc}", 1)
    except KeyboardInterrupt:
        return fail("interrupted", 130)
    finally:
        client.close()


def wait_until(client: VehicleClient, done: Callable[[], bool], max_time: float) -> bool:
    """Pump until ``done()`` or ``max_time`` wall seconds pass."""
    end = client.clock() + max_time
    while not done():
        left = end - client.clock()
        if left <= 0:
            return False
        client.pump(min(left, 0.1))
    return True


def wait_altitude(client: VehicleClient, alt_m: float, max_time: float,
                  tolerance_m: float = TAKEOFF_TOLERANCE_M) -> bool:
    """Until LOCAL_POSITION_NED says the vehicle is within ``tolerance_m`` of ``alt_m`` up."""
    def done():
        lp = client.latest("LOCAL_POSITION_NED")
        return lp is not None and abs(-lp.z - alt_m) <= tolerance_m and client.armed
    return wait_until(client, done, max_time)


def wait_disarmed(client: VehicleClient, max_time: float) -> bool:
    return wait_until(client, lambda: not client.armed, max_time)


def _wait_args(p: Parser, what: str) -> None:
    p.add_argument("--no-wait", action="store_true", help=f"return after the ACK, not {what}")
    p.add_argument("--max-time", type=positive, default=120.0, metavar="S",
                   help=f"give up waiting for {what} after S s (default 120)")


def arm_main(argv=None) -> int:
    p = link_parser("arm", "arm the vehicle (pre-arm checks unless --force)")
    p.add_argument("--force", action="store_true", help="skip the pre-arm checks (21196)")

    def act(c, a, _):
        c.arm(a.force, a.timeout)
        say(f"system {c.target[0]}: armed")
    return run(p, argv, act)


def disarm_main(argv=None) -> int:
    p = link_parser("disarm", "disarm the vehicle (on the ground unless --force)")
    p.add_argument("--force", action="store_true", help="disarm even in the air (21196)")

    def act(c, a, _):
        c.disarm(a.force, a.timeout)
        say(f"system {c.target[0]}: disarmed")
    return run(p, argv, act)


def takeoff_main(argv=None) -> int:
    p = link_parser("takeoff", "take off to ALT metres above home (the vehicle must be armed)")
    p.add_argument("alt", type=positive, metavar="ALT", help="metres above home")
    _wait_args(p, "the altitude")

    def act(c, a, _):
        c.takeoff(a.alt, a.timeout)
        say(f"system {c.target[0]}: taking off to {a.alt:g} m")
        if a.no_wait:
            return 0
        if not wait_altitude(c, a.alt, a.max_time):
            raise ClientError(f"altitude {a.alt:g} m not reached within {a.max_time:g} s"
                              + (f" (vehicle: {c.last_statustext()})"
                                 if c.last_statustext() else ""))
        say(f"system {c.target[0]}: at {a.alt:g} m")
        return 0
    return run(p, argv, act)


def land_main(argv=None) -> int:
    p = link_parser("land", "land at the current position, then wait for the disarm")
    _wait_args(p, "the landing")

    def act(c, a, _):
        c.land(a.timeout)
        say(f"system {c.target[0]}: landing")
        if a.no_wait:
            return 0
        if not wait_disarmed(c, a.max_time):
            raise ClientError(f"not landed and disarmed within {a.max_time:g} s")
        say(f"system {c.target[0]}: landed and disarmed")
        return 0
    return run(p, argv, act)


def mode_main(argv=None) -> int:
    p = link_parser("mode", "switch flight mode (PX4 custom modes)")
    p.add_argument("name", metavar="NAME", help=f"one of {', '.join(MODE_NAMES)}")

    def prepare(a):
        mode_custom(a.name)  # ValueError naming the known modes
        return a.name.upper()

    def act(c, a, name):
        c.set_mode(name, a.timeout)
        say(f"system {c.target[0]}: mode {name}")
    return run(p, argv, act, prepare)

