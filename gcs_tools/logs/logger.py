"""``glmav-gcs log``: record every MAVLink frame heard on a link to a ``.tlog``.

Binds the ground-station port (UDP 14550 by default: where PX4-style autopilots send their
telemetry), splits each datagram into frames by their header lengths (no decoding, so it keeps up
with far more than 10 000 messages/s) and appends them to a standard .tlog, flushed per message:
a kill loses nothing already received. Many vehicles share one log. Rotation by size or time.

``--connect zenoh:?...`` records every vehicle on zenoh (``glmav/*/mavlink/out``, one frame per
sample). When recording ends, a PX4 ULog of each vehicle is written beside the tlog
(``flight.ulg``, or ``flight_sys{N}.ulg`` for several vehicles: :mod:`gcs_tools.logs.ulog_write`,
PX4 topic names, read by pyulog and PX4's tools) unless ``--no-ulog``; a killed logger leaves
the tlog only. Two HEARTBEAT sources with one system id (another component, or another UDP
sender / zenoh session: :class:`HeartbeatSources`) are reported with a warning line.
"""

from __future__ import annotations

import argparse
import select
import sys
import time
from pathlib import Path

from gcs_tools.logs.mavlog import LogFormatError
from gcs_tools.logs.tlog import TlogWriter, split_frames
from gcs_tools.logs.ulog_write import ulogs_beside
from glmav.mav import codec
from glmav.mav.connection import parse_connection
from glmav.mav.links import GCS_REMOTE_PORT, UdpLink
from glmav.process import Stop, stop_on_signals


def parse_udpin(spec: str) -> tuple[str, int]:
    """``udpin:HOST:PORT`` -> (host, port); ValueError with a one-line reason otherwise."""
    kind, _, rest = spec.partition(":")
    host, _, port = rest.rpartition(":")
    if kind != "udpin" or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--connect: expected udpin:HOST:PORT or zenoh:..., got {spec!r}")
    return host, int(port)


class HeartbeatSources:
    """Which (component, source) sends HEARTBEATs for each system id; ``see`` returns a warning
    line the first time a system id has a second one (two vehicles sharing a sysid, usually).
    Only the first two are kept per system id (the warning names them), so many one-shot
    senders (a script run 1000 times, each from a new UDP port) cost nothing more."""

    def __init__(self):
        self.sources: dict[int, list[tuple[int, object]]] = {}

    def see(self, data: bytes, source) -> str | None:
        """``data``: one frame; ``source``: the UDP sender or zenoh session id."""
        if len(data) < codec.HEADER_LEN_V1 or (data[0] != codec.MAGIC_V2 and
                                               data[0] != codec.MAGIC_V1):
            return None
        if data[0] == codec.MAGIC_V2:
            if len(data) < codec.HEADER_LEN_V2 or data[7] | data[8] | data[9]:
                return None
            sysid, compid = data[5], data[6]
        else:
            if data[5] != 0:
                return None
            sysid, compid = data[3], data[4]
        known = self.sources.setdefault(sysid, [])
        key = (compid, source)
        if key in known or len(known) >= 2:
            return None
        known.append(key)
        if len(known) == 2:
            (c0, s0), (c1, s1) = known
            return (f"warning: two HEARTBEAT sources with sysid {sysid}: component {c0} from "
                    f"{_where(s0)} and component {c1} from {_where(s1)}")
        return None


def _where(source) -> str:
    if isinstance(source, tuple) and len(source) == 2:
        return f"udp {source[0]}:{source[1]}"
    if isinstance(source, bytes):
        return f"zenoh session {source.decode(errors='replace')}"
    return "zenoh (no session id)"


class UdpSource:
    def __init__(self, host: str, port: int):
        self.link = UdpLink(host, port, None)
        self.describe = f"udp {host}:{port}"

    def open(self) -> UdpSource:
        self.link.open()
        return self

    def fileno(self) -> int:
        return self.link.fileno()

    def read(self) -> list[tuple[bytes, object]]:
        return self.link.recv()

    def close(self) -> None:
        self.link.close()


class ZenohSource:
    """Every vehicle's (or one sysid's) ``mavlink/out`` key; the source of a sample is the
    session id a vehicle link attaches to its HEARTBEATs."""

    def __init__(self, spec: str):
        from glmav.mav.zenoh_link import gcs_link

        self.link = gcs_link(parse_connection(spec).zenoh)
        self.describe = f"zenoh {self.link.sub_key}"

    def open(self) -> ZenohSource:
        self.link.open()
        return self

    def fileno(self) -> int:
        return self.link.fileno()

    def read(self) -> list[tuple[bytes, object]]:
        return [(s.payload, s.source) for s in self.link.recv_samples()]

    def close(self) -> None:
        self.link.close()


def source_for(spec: str):
    """The (unopened) source of one ``--connect`` string; ValueError (one line)."""
    if spec.startswith("zenoh:"):
        return ZenohSource(spec)
    return UdpSource(*parse_udpin(spec))


def record(links, writer: TlogWriter, *, duration_s: float | None = None,
           idle_exit_s: float | None = None, clock=time.monotonic, warn=None) -> dict:
    """Record from ``links`` (sources with ``fileno()`` and ``read()``, or UdpLinks) until
    ``duration_s`` (wall) passes, they are idle for ``idle_exit_s`` after traffic, or Stop is
    raised (signal). ``warn(line)`` gets the duplicate-sysid warnings. Returns counters."""
    start = last = clock()
    datagrams = frames = skipped = 0
    heard = False
    hb = HeartbeatSources()
    reads = [ln.read if hasattr(ln, "read") else ln.recv for ln in links]
    try:
        while True:
            now = clock()
            if duration_s is not None and now - start >= duration_s:
                break
            if heard and idle_exit_s is not None and now - last >= idle_exit_s:
                break
            fds = [ln.fileno() for ln in links]
            r, _, _ = select.select(fds, [], [], 0.2)
            for fd, read in zip(fds, reads, strict=True):
                if fd not in r:
                    continue
                for data, src in read():
                    datagrams += 1
                    got, _, skip = split_frames(data)
                    for fr in got:
                        writer.write(fr)
                        w = hb.see(fr, src)  # a datagram may carry several frames (PX4)
                        if w is not None and warn is not None:
                            warn(w)
                    frames += len(got)
                    skipped += skip
                    heard, last = True, clock()
    except Stop:
        pass
    return {"datagrams": datagrams, "frames": frames, "skipped_bytes": skipped}




def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="glmav-gcs log", description=__doc__.split("\n")[0])
    ap.add_argument("--connect", action="append", default=None,
                    help=f"udpin:HOST:PORT or zenoh:?..., repeatable "
                         f"(default udpin:127.0.0.1:{GCS_REMOTE_PORT})")
    ap.add_argument("--out", type=Path, default=Path("flight.tlog"))
    ap.add_argument("--rotate-mb", type=float, default=None)
    ap.add_argument("--rotate-s", type=float, default=None)
    ap.add_argument("--duration", type=float, default=None, help="wall seconds, then exit")
    ap.add_argument("--idle-exit", type=float, default=None,
                    help="exit after this many seconds without traffic (once traffic began)")
    ap.add_argument("--overwrite", action="store_true")
    ap.add_argument("--no-ulog", action="store_true",
                    help="do not write the ULog beside the tlog when recording ends")
    args = ap.parse_args(argv)
    links = []
    try:
        specs = args.connect or [f"udpin:127.0.0.1:{GCS_REMOTE_PORT}"]
        sources = [source_for(s) for s in specs]
        rotate = None if args.rotate_mb is None else int(args.rotate_mb * 1e6)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        writer = TlogWriter(args.out, rotate_bytes=rotate, rotate_s=args.rotate_s,
                            overwrite=args.overwrite)
        for src in sources:
            links.append(src.open())
    except (ValueError, OSError) as exc:
        for link in links:
            link.close()
        print(f"glmav-gcs log: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 1 if isinstance(exc, ConnectionError) else 2  # no router: a runtime failure
    stop_on_signals()
    where = ", ".join(s.describe for s in sources)
    print(f"glmav-gcs log: recording {where} to {args.out}", file=sys.stderr, flush=True)

    def warn(line: str) -> None:
        print(f"glmav-gcs log: {line}", file=sys.stderr, flush=True)

    try:
        n = record(links, writer, duration_s=args.duration, idle_exit_s=args.idle_exit,
                   warn=warn)
    finally:
        writer.close()
        for link in links:
            link.close()
    print(f"glmav-gcs log: {n['frames']} frames in {n['datagrams']} datagrams "
          f"({n['skipped_bytes']} bytes not MAVLink) -> {args.out}", file=sys.stderr, flush=True)
    if not args.no_ulog and n["frames"]:
        try:
            for p in ulogs_beside(args.out):
                print(f"glmav-gcs log: ULog -> {p}", file=sys.stderr, flush=True)
        except (LogFormatError, OSError) as exc:
            print(f"glmav-gcs log: no ULog written: {str(exc).splitlines()[0]}", file=sys.stderr,
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
