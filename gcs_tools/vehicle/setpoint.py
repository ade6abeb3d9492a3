"""``glmav-gcs setpoint X Y Z [--yaw DEG]`` / ``setpoint --csv FILE``: offboard position setpoints.

SET_POSITION_TARGET_LOCAL_NED (LOCAL_NED, position + yaw) streamed at ``--rate`` Hz (20). As PX4
requires, the stream runs for ``--lead`` s (0.5) before the switch to OFFBOARD; it goes on until
the vehicle is within ``--tolerance`` m (0.3) of the (last) point, then for ``--hold`` s (2), and
then the vehicle is switched to ``--then`` (HOLD; ``NONE`` leaves it in OFFBOARD, whose
setpoint-loss failsafe then takes over). The vehicle must be armed and flying, unless ``--arm``
(then it is armed after the switch and climbs to the point from the ground).

A CSV of timed setpoints has a header with ``t_s, x_m, y_m, z_m`` and optionally ``yaw_deg``
(blank lines and ``#`` comments ignored): t_s >= 0 and strictly increasing, positions finite
(NED m, z down, altitude -z within the mission limits of ``glmav.mission``), yaw finite. The
time starts when OFFBOARD is accepted; between rows the setpoint is interpolated linearly (yaw
along the shorter way round), before the first row it is the first row, after the last one the
last one. Errors: ``FILE:LINE: field: problem``, exit 2, nothing sent.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import NamedTuple

from gcs_tools.plans.csv_missions import read_csv_table
from gcs_tools.plans.table import PlanError
from gcs_tools.vehicle.client import ClientError, VehicleClient
from gcs_tools.vehicle.commands import UsageError, finite, link_parser, positive, run, say
from gcs_tools.vehicle.messages import setpoint_local_ned
from glmav.frames import wrap_pi
from glmav.mission import ALT_MAX_M, ALT_MIN_M

CSV_REQUIRED = ("t_s", "x_m", "y_m", "z_m")
CSV_COLUMNS = CSV_REQUIRED + ("yaw_deg",)
MAX_ROWS = 100_000


class Setpoint(NamedTuple):
    t_s: float
    p_ned: tuple[float, float, float]
    yaw_rad: float | None  # None: yaw not commanded


def _num(file, line: int, name: str, text: str) -> float:
    text = text.strip()
    if not text:
        raise PlanError(file, line, name, "missing")
    try:
        v = float(text)
    except ValueError:
        raise PlanError(file, line, name, f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise PlanError(file, line, name, f"must be finite, got {text}")
    return v


def load_setpoints_csv(path) -> list[Setpoint]:
    """Timed setpoints of a CSV file, validated (see module doc); PlanError on the first
    problem."""
    file = Path(path)
    if not file.is_file():
        raise PlanError(file, 0, "file", "not found")
    hline, header, table = read_csv_table(file, CSV_COLUMNS)
    for c in CSV_REQUIRED:
        if c not in header:
            raise PlanError(file, hline, c, "missing column")
    if len(table) > MAX_ROWS:
        raise PlanError(file, table[MAX_ROWS][0], "rows", f"more than {MAX_ROWS} setpoints")
    out: list[Setpoint] = []
    for line, row in table:
        t = _num(file, line, "t_s", row["t_s"])
        if t < 0:
            raise PlanError(file, line, "t_s", f"must be >= 0, got {t:g}")
        if out and not t > out[-1].t_s:
            raise PlanError(file, line, "t_s", f"not increasing ({t:g} after {out[-1].t_s:g})")
        p = tuple(_num(file, line, c, row[c]) for c in ("x_m", "y_m", "z_m"))
        if not ALT_MIN_M <= -p[2] <= ALT_MAX_M:
            raise PlanError(file, line, "z_m", f"altitude {-p[2]:g} m above home is outside "
                                               f"[{ALT_MIN_M:g}, {ALT_MAX_M:g}] m")
        yaw = math.radians(_num(file, line, "yaw_deg", row["yaw_deg"])) \
            if "yaw_deg" in row else None
        out.append(Setpoint(t, p, yaw))
    if not out:
        raise PlanError(file, hline, "rows", "no setpoints")
    return out


def sample(setpoints: list[Setpoint], t_s: float) -> Setpoint:
    """The setpoint at ``t_s``: linear between rows (yaw the shorter way), held at the ends."""
    first, last = setpoints[0], setpoints[-1]
    if t_s <= first.t_s:
        return first._replace(t_s=t_s)
    if t_s >= last.t_s:
        return last._replace(t_s=t_s)
    lo, hi = 0, len(setpoints) - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if setpoints[mid].t_s <= t_s:
            lo = mid
        else:
            hi = mid
    a, b = setpoints[lo], setpoints[hi]
    f = (t_s - a.t_s) / (b.t_s - a.t_s)
    p = tuple(pa + f * (pb - pa) for pa, pb in zip(a.p_ned, b.p_ned, strict=True))
    yaw = None if a.yaw_rad is None else wrap_pi(a.yaw_rad + f * wrap_pi(b.yaw_rad - a.yaw_rad))
    return Setpoint(t_s, p, yaw)


def distance_to(client: VehicleClient, p_ned) -> float:
    """Distance (m) from the last LOCAL_POSITION_NED to ``p_ned`` (inf if none yet)."""
    lp = client.latest("LOCAL_POSITION_NED")
    if lp is None:
        return math.inf
    return math.dist((lp.x, lp.y, lp.z), p_ned)


def stream(client: VehicleClient, setpoints: list[Setpoint], *, rate_hz: float = 20.0,
           lead_s: float = 0.5, tolerance_m: float = 0.3, hold_s: float = 2.0,
           max_time_s: float = 60.0, arm: bool = False, then: str = "HOLD",
           timeout: float = 1.0, report=say) -> float:
    """Fly ``setpoints`` in OFFBOARD (see module doc); the time (s from OFFBOARD) at which the
    last point was reached. ClientError if refused, left OFFBOARD or not reached in time."""
    if not client.armed and not arm:
        raise ClientError("vehicle is disarmed: arm and take off first (or use --arm)")
    clock = client.clock
    state = {"t0": None}

    def send():
        t = 0.0 if state["t0"] is None else clock() - state["t0"]
        sp = sample(setpoints, t)
        client.send(setpoint_local_ned(client.target, int(clock() * 1e3), sp.p_ned, sp.yaw_rad))

    handle = client.every(1.0 / rate_hz, send)
    try:
        report(f"system {client.target[0]}: streaming setpoints at {rate_hz:g} Hz")
        client.pump(0.0)
        end = clock() + lead_s
        while clock() < end:
            client.pump(end - clock())
        client.set_mode("OFFBOARD", timeout)
        state["t0"] = clock()
        report(f"system {client.target[0]}: mode OFFBOARD")
        if arm and not client.armed:
            client.arm(timeout=timeout)
            report(f"system {client.target[0]}: armed")
        last = setpoints[-1]
        deadline = state["t0"] + last.t_s + max_time_s
        reached_at = None
        while reached_at is None:
            client.pump(0.05)
            now = clock()
            _check_offboard(client, now - state["t0"])
            if now - state["t0"] >= last.t_s and distance_to(client, last.p_ned) <= tolerance_m:
                reached_at = now - state["t0"]
            elif now > deadline:
                raise ClientError(f"setpoint {_fmt(last.p_ned)} not reached within "
                                  f"{tolerance_m:g} m in {deadline - state['t0']:g} s "
                                  f"(distance {distance_to(client, last.p_ned):.2f} m)")
        report(f"system {client.target[0]}: reached {_fmt(last.p_ned)} within {tolerance_m:g} m"
               f" at t = {reached_at:.1f} s")
        end = clock() + hold_s
        while clock() < end:
            client.pump(end - clock())
            _check_offboard(client, clock() - state["t0"])
        report(f"system {client.target[0]}: held {hold_s:g} s, distance "
               f"{distance_to(client, last.p_ned):.2f} m")
        if then != "NONE":
            client.set_mode(then, timeout)
            report(f"system {client.target[0]}: mode {then}")
        return reached_at
    finally:
        client.cancel(handle)


def _check_offboard(client: VehicleClient, t: float) -> None:
    if t > 1.5 and client.mode != "OFFBOARD":  # heartbeats are 1 Hz: allow one to arrive
        why = client.last_statustext()
        raise ClientError(f"vehicle left OFFBOARD (now {client.mode})"
                          + (f": {why}" if why else ""))


def _fmt(p) -> str:
    return "(" + ", ".join(f"{c:g}" for c in p) + ")"


def main(argv=None) -> int:
    p = link_parser("setpoint", "go to one point, or fly a CSV of timed setpoints, in OFFBOARD")
    p.add_argument("xyz", nargs="*", type=finite, metavar="X Y Z",
                   help="target, local NED metres (z down: -5 = 5 m above home)")
    p.add_argument("--yaw", type=finite, default=None, metavar="DEG", help="heading, degrees")
    p.add_argument("--csv", default=None, metavar="FILE", help="timed setpoints (see doc)")
    p.add_argument("--rate", type=positive, default=20.0, metavar="HZ")
    p.add_argument("--lead", type=float, default=0.5, metavar="S",
                   help="stream this long before switching to OFFBOARD (default 0.5)")
    p.add_argument("--tolerance", type=positive, default=0.3, metavar="M")
    p.add_argument("--hold", type=float, default=2.0, metavar="S", help="hold at the end")
    p.add_argument("--max-time", type=positive, default=60.0, metavar="S",
                   help="give up if not reached after S s in OFFBOARD (CSV: after its end)")
    p.add_argument("--then", default="HOLD", choices=("HOLD", "LAND", "NONE"))
    p.add_argument("--arm", action="store_true", help="arm after switching to OFFBOARD")

    def prepare(a):
        for name in ("lead", "hold"):
            v = getattr(a, name)
            if not (math.isfinite(v) and v >= 0):
                raise UsageError(f"--{name}: must be finite and >= 0, got {v:g}")
        if not 1.0 <= a.rate <= 100.0:
            raise UsageError(f"--rate: must be in [1, 100] Hz (PX4 needs >= 2), got {a.rate:g}")
        if a.csv is not None:
            if a.xyz or a.yaw is not None:
                raise UsageError("give either X Y Z [--yaw DEG] or --csv FILE")
            try:
                return load_setpoints_csv(a.csv)
            except PlanError as exc:
                raise UsageError(str(exc)) from None
            except (OSError, UnicodeDecodeError) as exc:
                raise UsageError(f"{a.csv}: cannot read: {exc}") from None
        if len(a.xyz) != 3:
            raise UsageError("expected X Y Z (local NED metres) or --csv FILE")
        if not ALT_MIN_M <= -a.xyz[2] <= ALT_MAX_M:
            raise UsageError(f"Z: altitude {-a.xyz[2]:g} m above home is outside "
                             f"[{ALT_MIN_M:g}, {ALT_MAX_M:g}] m (z is down: use -5 for 5 m up)")
        yaw = None if a.yaw is None else math.radians(a.yaw)
        return [Setpoint(0.0, tuple(a.xyz), yaw)]

    def act(c, a, setpoints):
        stream(c, setpoints, rate_hz=a.rate, lead_s=a.lead, tolerance_m=a.tolerance,
               hold_s=a.hold, max_time_s=a.max_time, arm=a.arm, then=a.then,
               timeout=a.timeout)
        return 0
    return run(p, argv, act, prepare)


if __name__ == "__main__":
    sys.exit(main())
