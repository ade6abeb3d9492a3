"""``glmav-gcs log``: record every MAVLink frame heard on a link to a ``.tlog``.

Binds the ground-station port (UDP 14550 by default: where PX4-style autopilots send their
telemetry), splits each datagram into frames by their header lengths (no decoding, so it keeps up
with far more than 10 000 messages/s) and appends them to a standard .tlog, flushed per message:
a kill loses nothing already received. Many vehicles share one log. Rotation by size or time.
"""

from __future__ import annotations

import argparse
import select
import signal
import sys
import time
from pathlib import Path

from gcs_tools.tlog import TlogWriter
from glmav.mav.links import GCS_REMOTE_PORT, UdpLink


class Stop(Exception):
    pass


def parse_udpin(spec: str) -> tuple[str, int]:
    """``udpin:HOST:PORT`` -> (host, port); ValueError with a one-line reason otherwise."""
    kind, _, rest = spec.partition(":")
    host, _, port = rest.rpartition(":")
    if kind != "udpin" or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--connect: expected udpin:HOST:PORT, got {spec!r}")
    return host, int(port)


def record(links: list[UdpLink], writer: TlogWriter, *, duration_s: float | None = None,
           idle_exit_s: float | None = None, clock=time.monotonic) -> dict:
    """Record from ``links`` until ``duration_s`` (wall) passes, they are idle for
    ``idle_exit_s`` after traffic, or Stop is raised (signal). Returns counters."""
    start = last = clock()
    datagrams = frames = 0
    heard = False
    try:
        while True:
            now = clock()
            if duration_s is not None and now - start >= duration_s:
                break
            if heard and idle_exit_s is not None and now - last >= idle_exit_s:
                break
            r, _, _ = select.select([ln.sock for ln in links], [], [], 0.2)
            for link in links:
                if link.sock not in r:
                    continue
                for data, _addr in link.recv():
                    datagrams += 1
                    frames += writer.write_datagram(data)
                    heard, last = True, clock()
    except Stop:
        pass
    return {"datagrams": datagrams, "frames": frames}


def _stop(signum, frame):
    raise Stop()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="glmav-gcs log", description=__doc__.split("\n")[0])
    ap.add_argument("--connect", action="append", default=None,
                    help=f"udpin:HOST:PORT, repeatable (default udpin:127.0.0.1:{GCS_REMOTE_PORT})")
    ap.add_argument("--out", type=Path, default=Path("flight.tlog"))
    ap.add_argument("--rotate-mb", type=float, default=None)
    ap.add_argument("--rotate-s", type=float, default=None)
    ap.add_argument("--duration", type=float, default=None, help="wall seconds, then exit")
    ap.add_argument("--idle-exit", type=float, default=None,
                    help="exit after this many seconds without traffic (once traffic began)")
    ap.add_argument("--overwrite", action="store_true")
    args = ap.parse_args(argv)
    try:
        specs = args.connect or [f"udpin:127.0.0.1:{GCS_REMOTE_PORT}"]
        addrs = [parse_udpin(s) for s in specs]
        rotate = None if args.rotate_mb is None else int(args.rotate_mb * 1e6)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        writer = TlogWriter(args.out, rotate_bytes=rotate, rotate_s=args.rotate_s,
                            overwrite=args.overwrite)
        links = [UdpLink(h, p, None).open() for h, p in addrs]
    except (ValueError, OSError) as exc:
        print(f"glmav-gcs log: {exc}", file=sys.stderr)
        return 2
    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    where = ", ".join(f"udp {h}:{p}" for h, p in addrs)
    print(f"glmav-gcs log: recording {where} to {args.out}", file=sys.stderr, flush=True)
    try:
        n = record(links, writer, duration_s=args.duration, idle_exit_s=args.idle_exit)
    finally:
        writer.close()
        for link in links:
            link.close()
    print(f"glmav-gcs log: {n['frames']} frames in {n['datagrams']} datagrams -> {args.out}",
          file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
