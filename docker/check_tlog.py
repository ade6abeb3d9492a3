"""Check the logger's ``.tlog`` after docker/test.sh's flight: did the flight really happen?

    python docker/check_tlog.py FLIGHT.tlog --sysid N [--items K] [--min-alt M] [--kill-us T]

Reads the file with gcs_tools.logs.tlog.read_tlog (the reader the review uses) and pymavlink's
decoder, and checks, for the vehicle ``sysid``:
- the file is clean (no damaged records) and has HEARTBEATs from the autopilot (component 1);
- positions: LOCAL_POSITION_NED records, the highest altitude -z >= ``--min-alt``;
- MISSION_ITEM_REACHED for every item 0..K-1;
- with ``--kill-us T`` (epoch microseconds when the autopilot was killed): its telemetry stops
  near T (a gap of more than GAP_S spanning T) and HEARTBEATs come again after the gap (the
  restarted autopilot).
One line per check ("ok"/"FAIL"); exit 0 when all hold, 1 otherwise, 2 on bad usage.
"""

from __future__ import annotations

import argparse
import sys

from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.logs.tlog import read_tlog

GAP_S = 0.3  # telemetry at speed 1 never pauses this long (longest normal gap ~0.07 s)


def decode(parser, frame: bytes):
    try:
        return parser.decode(bytearray(frame))
    except mavlink.MAVError:
        return None


def checks(path, sysid: int, items: int, min_alt: float, kill_us: int | None) -> list[tuple]:
    records, report = read_tlog(path)
    mine = [r for r in records if r.sysid == sysid and r.compid == 1]
    parser = mavlink.MAVLink(None)
    hb = [r.t_us for r in mine if r.msgid == mavlink.MAVLINK_MSG_ID_HEARTBEAT]
    z = [m.z for r in mine if r.msgid == mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
         if (m := decode(parser, r.frame)) is not None]
    reached = sorted({m.seq for r in mine if r.msgid == mavlink.MAVLINK_MSG_ID_MISSION_ITEM_REACHED
                      if (m := decode(parser, r.frame)) is not None})
    out = [
        ("file clean", report.bytes_skipped == 0, report.summary()),
        ("heartbeats", len(hb) > 0, f"{len(hb)} from sysid {sysid}"),
        ("positions", len(z) > 0 and -min(z) >= min_alt,
         f"{len(z)} LOCAL_POSITION_NED, highest {-min(z) if z else float('nan'):.2f} m "
         f"(need >= {min_alt:g})"),
        ("mission items reached", all(k in reached for k in range(items)),
         f"MISSION_ITEM_REACHED {reached} (need 0..{items - 1})"),
    ]
    if kill_us is not None:
        t = [r.t_us for r in mine]
        gaps = [(b - a, a, b) for a, b in zip(t[:-1], t[1:], strict=True)
                if a <= kill_us + GAP_S * 1e6 and b >= kill_us]
        gap = max(gaps, default=(0, 0, 0))
        after = [x for x in hb if x > gap[2]] if gap[0] > GAP_S * 1e6 else []
        out.append(("telemetry stopped at the kill", gap[0] > GAP_S * 1e6,
                    f"longest gap around the kill {gap[0] / 1e6:.2f} s"))
        out.append(("heartbeats after the restart", len(after) > 0,
                    f"{len(after)} HEARTBEATs after the gap"))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="check_tlog.py", description=__doc__.split("\n")[0])
    ap.add_argument("tlog")
    ap.add_argument("--sysid", type=int, required=True)
    ap.add_argument("--items", type=int, default=0, help="expect items 0..K-1 reached")
    ap.add_argument("--min-alt", type=float, default=0.0, help="m above home")
    ap.add_argument("--kill-us", type=int, default=None, help="epoch us of the autopilot kill")
    args = ap.parse_args(argv)
    try:
        results = checks(args.tlog, args.sysid, args.items, args.min_alt, args.kill_us)
    except OSError as exc:
        print(f"check_tlog.py: {exc}", file=sys.stderr)
        return 1
    for name, ok, detail in results:
        print(f"tlog: {'ok  ' if ok else 'FAIL'} {name}: {detail}")
    return 0 if all(ok for _, ok, _ in results) else 1


if __name__ == "__main__":
    sys.exit(main())
