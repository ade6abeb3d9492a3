"""``glmav-router``: a zenoh router on loopback for MAVLink-over-zenoh vehicles and ground tools.

    glmav-router [--listen tcp/127.0.0.1:7447 ...] [--config FILE.json5]

Runs a zenoh session in router mode (multicast scouting off unless a config file says otherwise)
until SIGINT or SIGTERM, printing where it listens; exits 0 on a signal, 1 when the session does
not open (e.g. the port is busy), 2 on bad arguments (one line on stderr).
Sessions started with ``zenoh:?connect=tcp/127.0.0.1:7447`` (peers or ``mode=client``) reach it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading

from glmav.mav.zenoh_config import RENDEZVOUS, ZenohOptions, build_config, check_endpoint
from glmav.process import event_on_signals


class _ArgError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (raised, reported by main)
        raise _ArgError(message)


def _endpoint(value: str) -> str:
    try:
        return check_endpoint(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _config_file(value: str) -> str:
    if not os.path.isfile(value):
        raise argparse.ArgumentTypeError(f"config file {value!r} not found")
    return value


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = _Parser(prog="glmav-router", description="zenoh router for GLMAV MAVLink over zenoh")
    p.add_argument("--listen", action="append", type=_endpoint, default=None,
                   metavar="ENDPOINT", help=f"where to listen (repeatable; default {RENDEZVOUS})")
    p.add_argument("--connect", action="append", type=_endpoint, default=None,
                   metavar="ENDPOINT", help="other routers to connect to (repeatable)")
    p.add_argument("--config", type=_config_file, default=None, metavar="FILE",
                   help="a zenoh JSON5 config file, used as is (--listen/--connect override)")
    return p.parse_args(argv)


def router_options(args: argparse.Namespace) -> ZenohOptions:
    return ZenohOptions(mode="router", listen=tuple(args.listen or ()),
                        connect=tuple(args.connect or ()), config_file=args.config)


def run_router(opts: ZenohOptions, stop: threading.Event, out=sys.stdout) -> int:
    """Open the router session, print where it listens, wait for ``stop``; the exit code."""
    import zenoh

    try:
        session = zenoh.open(build_config(opts))
    except zenoh.ZError as exc:
        print(f"glmav-router: cannot start: {exc}".splitlines()[0], file=sys.stderr)
        return 1
    try:
        listen = _listen_locators(opts)
        print(f"glmav-router: {session.zid()} listening on {', '.join(listen)}", file=out,
              flush=True)
        while not stop.wait(0.2):
            pass
    finally:
        session.close()
    print("glmav-router: stopped", file=out, flush=True)
    return 0


def _listen_locators(opts: ZenohOptions) -> list[str]:
    """The configured listen endpoints (zenoh's Python API does not list the bound locators)."""
    eps = json.loads(build_config(opts).get_json("listen/endpoints"))
    if isinstance(eps, dict):  # mode-dependent form of a config file
        eps = eps.get("router", [])
    return [str(e) for e in eps]


def main(argv: list[str] | None = None) -> int:
    try:
        args = parse_args(argv)
    except _ArgError as exc:
        print(f"glmav-router: {exc}", file=sys.stderr)
        return 2
    stop = event_on_signals()
    return run_router(router_options(args), stop)


if __name__ == "__main__":
    sys.exit(main())
