"""Ping-pong of a 200-byte payload between two processes: zenoh (peer, loopback) vs TCP loopback.

    .venv/bin/python bench/bench_zenoh.py [--n 3000]

Prints round trips per second and the round-trip latency (median, p99) of:
  tcp          glmav.mav.links TcpStream, select-based wait (the sim link today)
  zenoh link   glmav.mav.zenoh_link.ZenohLink (callback -> drop-oldest queue -> condition wait),
               the ground-station links
  zenoh sim link  glmav.mav.zenoh_link.SimZenohLink (zenoh's RingChannel, blocking recv with
               the GIL released, a watchdog for the timeout), the sim link
  zenoh raw    zenoh's own FIFO handler with a blocking recv() on both sides (the floor for
               Python zenoh), with the project's low-latency transport and with zenoh's standard one
The echo process is this script started again with --echo.
"""

from __future__ import annotations

import argparse
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from glmav.mav.links import TcpServer, tcp_connect  # noqa: E402
from glmav.mav.zenoh_config import ZenohOptions, build_config  # noqa: E402
from glmav.mav.zenoh_link import SimZenohLink, ZenohLink  # noqa: E402

PAYLOAD = bytes(range(200))
PING, PONG = "bench/ping", "bench/pong"
STOP = b"STOP"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# --- echo side (child process) ------------------------------------------------------------------


def echo(kind: str, where: str, n: int) -> None:
    if kind == "tcp":
        s = tcp_connect("127.0.0.1", int(where), timeout=5.0)
        assert s is not None
        buf = b""
        for _ in range(n):
            while len(buf) < len(PAYLOAD):
                s.wait(5.0)
                buf += s.recv()
            s.send(buf[:len(PAYLOAD)])
            buf = buf[len(PAYLOAD):]
        s.flush(5.0)
        time.sleep(0.2)
        s.close()
    elif kind in LINKS:
        link = LINKS[kind](ZenohOptions(connect=(where,)), PONG, PING, split_frames=False).open()
        running = True
        while running and link.wait(10.0):
            for smp in link.recv_samples():
                if smp.payload == STOP:
                    running = False
                    break
                link.send(smp.payload)
        link.close()
    else:
        import zenoh

        opts = ZenohOptions(connect=(where,), lowlatency=kind == "raw")
        session = zenoh.open(build_config(opts))
        pub = session.declare_publisher(PONG, express=True)
        sub = session.declare_subscriber(PING)
        while True:
            data = sub.recv().payload.to_bytes()
            if data == STOP:
                break
            pub.put(data)
        session.close()


# --- ping side ----------------------------------------------------------------------------------


def _spawn(kind: str, where: str, n: int) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, __file__, "--echo", kind, where, str(n)], cwd=ROOT)


def bench_tcp(n: int, warmup: int) -> np.ndarray:
    srv = TcpServer("127.0.0.1", 0).open()
    child = _spawn("tcp", str(srv.port), n + warmup)
    conn = srv.accept(10.0)
    assert conn is not None
    rtt = np.empty(n + warmup)
    for i in range(n + warmup):
        t0 = time.perf_counter()
        conn.send(PAYLOAD)
        got = b""
        while len(got) < len(PAYLOAD):
            conn.wait(5.0)
            got += conn.recv()
        rtt[i] = time.perf_counter() - t0
        assert got == PAYLOAD
    child.wait(10)
    conn.close()
    srv.close()
    return rtt[warmup:]


LINKS = {"link": ZenohLink, "simlink": SimZenohLink}


def bench_zenoh_link(n: int, warmup: int, kind: str = "link") -> np.ndarray:
    """Ping-pong through the project's link class ``LINKS[kind]`` on both sides."""
    ep = f"tcp/127.0.0.1:{_free_port()}"
    link = LINKS[kind](ZenohOptions(listen=(ep,)), PING, PONG, split_frames=False).open()
    child = _spawn(kind, ep, 0)
    # declarations take a moment to propagate: ping every 50 ms until the first pong
    deadline = time.monotonic() + 20.0
    while not link.wait(0.05):
        if time.monotonic() > deadline:
            raise RuntimeError("echo process never answered")
        link.send(PAYLOAD)
    time.sleep(0.2)
    link.recv_samples()
    rtt = np.empty(n + warmup)
    for i in range(n + warmup):
        t0 = time.perf_counter()
        link.send(PAYLOAD)
        got = []
        while not got:
            if not link.wait(5.0):
                raise RuntimeError(f"{kind}: no pong for ping {i}")
            got = link.recv_samples()
        rtt[i] = time.perf_counter() - t0
        assert got[0].payload == PAYLOAD
    link.send(STOP)
    child.wait(10)
    link.close()
    return rtt[warmup:]


def bench_zenoh_raw(n: int, warmup: int, lowlatency: bool = True) -> np.ndarray:
    import zenoh

    ep = f"tcp/127.0.0.1:{_free_port()}"
    session = zenoh.open(build_config(ZenohOptions(listen=(ep,), lowlatency=lowlatency)))
    pub = session.declare_publisher(PING, express=True)
    sub = session.declare_subscriber(PONG)
    child = _spawn("raw" if lowlatency else "raw-std", ep, 0)
    deadline = time.monotonic() + 20.0
    while sub.try_recv() is None:
        if time.monotonic() > deadline:
            raise RuntimeError("echo process never answered")
        pub.put(PAYLOAD)
        time.sleep(0.05)
    time.sleep(0.2)
    while sub.try_recv() is not None:
        pass
    rtt = np.empty(n + warmup)
    for i in range(n + warmup):
        t0 = time.perf_counter()
        pub.put(PAYLOAD)
        got = sub.recv().payload.to_bytes()
        rtt[i] = time.perf_counter() - t0
        assert got == PAYLOAD
    pub.put(STOP)
    child.wait(10)
    session.close()
    return rtt[warmup:]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=3000)
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--echo", nargs=3, metavar=("KIND", "WHERE", "N"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.echo:
        echo(args.echo[0], args.echo[1], int(args.echo[2]))
        return 0
    benches = {
        "tcp loopback": bench_tcp,
        "zenoh link (peer)": bench_zenoh_link,
        "zenoh sim link (peer)": lambda n, w: bench_zenoh_link(n, w, "simlink"),
        "zenoh raw (peer)": bench_zenoh_raw,
        "zenoh raw, std transport": lambda n, w: bench_zenoh_raw(n, w, lowlatency=False),
    }
    # interleaved rounds: the machine is shared, so its load drifts during the run
    rtts: dict[str, list[np.ndarray]] = {name: [] for name in benches}
    per_round = max(1, args.n // args.rounds)
    for _ in range(args.rounds):
        for name, fn in benches.items():
            rtts[name].append(fn(per_round, args.warmup))
    print(f"200-byte ping-pong between two processes: {args.rounds} interleaved rounds of "
          f"{per_round} round trips (after {args.warmup} warm-up each)")
    print(f"{'transport':<26} {'round trips/s':>14} {'median us':>10} {'p99 us':>9}")
    for name, parts in rtts.items():
        rtt = np.concatenate(parts)
        print(f"{name:<26} {len(rtt) / rtt.sum():>14.0f} {np.median(rtt) * 1e6:>10.1f} "
              f"{np.percentile(rtt, 99) * 1e6:>9.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
