"""``glmav-autopilot``: the flight-controller process.

Connects to the simulator (``--sim``, default TCP 4560 + i, or zenoh), answers every HIL_SENSOR
with one HIL_ACTUATOR_CONTROLS (``autopilot.runtime.AutopilotCore``), and serves ground stations
(``--gcs``, default UDP: see ``glmav.mav.links`` for the PX4 port plan; or zenoh). Its clock is
the simulator's time_usec.

System ids are unique: with a zenoh link the autopilot holds the liveliness token
``glmav/<sysid>/alive`` and refuses to start (exit 2, "sysid N already in use") when another one
holds it; on UDP the same happens when its ground-station ports are taken.

Sim-link faults. The autopilot's clock is the simulator's, so in lockstep a silent simulator is
a stall, not a fault: silence for more than ``--link-timeout`` s of wall time is reported (log
line and STATUSTEXT "Sim link stalled", again with its length "sim link stalled N s" when the
next step comes, counted in the closing line), HEARTBEAT goes on at 1 Hz of wall time, and the
flight resumes where it stopped; no failsafe. A simulator that closed the link (it left or
restarted), or one that ran on without the answers during the silence (not lockstep: its
``--on-timeout hold``), is a lost link: reported, the flight logic is told (failsafe: safe
state), and the autopilot reconnects when the simulator returns.
A link the simulator closes after its end notice (glmav.mav.hil.is_sim_ended) is "simulation
ended", not a fault.

The local origin and home come from the simulator's first fix (autopilot.navigation.origin);
``--home`` is an override checked against it: farther than 5 m is one line and exit 2.

    glmav-autopilot --scenario scenario2 --preset robust
    glmav-autopilot --scenario scenario2 --controller leso   # any autopilot.control.registry name
    glmav-autopilot --sim 'zenoh:?connect=tcp/127.0.0.1:7447' --gcs 'zenoh:?connect=...'
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as _dt
import math
import select
import sys
import time
from pathlib import Path

from autopilot import lockstep, lockstep_loop
from autopilot.commander.events import NOTICE, WARNING
from autopilot.commander.launch import LaunchSequence
from autopilot.commander.modes import FlightManager
from autopilot.control import registry
from autopilot.control.contract import ContractError
from autopilot.mavlink.links import GcsLinks, PortInUse, port_for_spec
from autopilot.mavlink.param_store import ParamStore
from autopilot.mavlink.params import ParamSet
from autopilot.mavlink.surface import GcsSurface, SigningConfig, load_signing_key
from autopilot.navigation.flight_plan import load_flight_plan, plan_trajectory
from autopilot.navigation.origin import HomeMismatch, Origin, describe_m, geodetic_text
from autopilot.runtime import AutopilotCore
from autopilot.vehicle import load_nominal_vehicle
from glmav import process_args
from glmav.config import ConfigError
from glmav.home import with_home
from glmav.mav import socket_kernel
from glmav.mav.codec import StreamParser
from glmav.mav.connection import SysidInUse
from glmav.mav.links import API_REMOTE_PORT, GCS_REMOTE_PORT, LinkClosed
from glmav.mav.simlink import TcpSimStream, ZenohSimEnd, sim_connector, sim_link_spec
from glmav.process import Stop, pair_on_one_cpu, settle_for_lockstep, stop_on_signals


def log(msg: str) -> None:
    print(f"glmav-autopilot: {msg}", file=sys.stderr, flush=True)


_ZENOH_SIM = object()  # stands for the zenoh sim link in the list of ready links
# what select() counts as readable (the kernel's read set; POLLHUP and POLLERR always come back)
_READABLE = select.POLLIN | select.POLLRDNORM | select.POLLRDBAND
GCS_POLL_S = 0.002  # zenoh sim link: how often the ground-station links are looked at
# TCP sim link, while the steps flow: how long one blocking receive waits for the next step
# (the ground-station links are looked at between steps, every GCS_POLL_S of wall time; a
# silence this long goes back to the poll on every link, which wakes on ground-station data)
FLOW_WAIT_S = 0.002
# the same for the compiled steps (autopilot.lockstep): a paced simulator's pause between its
# bursts of steps (its lead, 4 ms by default) passes within one receive instead of a wake-up
# every 2 ms; the links are still looked at every GCS_POLL_S while steps come, and every
# STEADY_WAIT_S in a pause shorter than --link-timeout
STEADY_WAIT_S = 0.02


class SimLinkClient:
    """The autopilot's end of the sim link: connect, relay, detect silence, reconnect.
    ``connector``: ``glmav.mav.simlink.sim_connector`` (TCP or zenoh), opened."""

    def __init__(self, core: AutopilotCore, connector, *, link_timeout_s: float,
                 gcs=None, once: bool = False):
        self.core, self.connector = core, connector
        self.link_timeout_s = link_timeout_s
        self.gcs = gcs
        self.once = once
        self.parser = StreamParser()
        self.connections = 0
        self.spin_s = 0.0
        self.pair = False  # pin to the sim port's CPU when the simulator is on this host
        self._lost = False  # the link dropped: tell the core when frames flow again
        self.stalls = 0  # silences of more than link_timeout_s that the simulator waited out
        self.failsafes = 0  # silences it did not wait out (it ran on): link failsafe
        self._next_gcs_poll = 0.0
        # the steady steps served by one compiled call (autopilot.lockstep_loop) where they
        # can be; False: every step through handle_bytes (the reference)
        self.compiled_loop = lockstep.AVAILABLE and core._receive is not None

    def _connect(self):
        announced = False
        where = self.connector.describe
        while True:
            stream = self.connector.connect(0.5)
            if stream is not None:
                self.connections += 1
                self.core.new_connection()
                log(f"connected to the simulator at {where}")
                if self.pair and isinstance(stream, TcpSimStream):
                    self.pair = False  # once: the process stays where it went
                    cpu, why = pair_on_one_cpu(stream.stream.sock, self.connector.port)
                    if cpu is not None:
                        log(f"paired with the simulator on CPU {cpu} (same host; --pair off "
                            "leaves the placement to the scheduler)")
                    else:
                        log(f"not pairing with the simulator: {why}; the scheduler places "
                            "this process")
                return stream
            if not announced:
                log(f"waiting for the simulator at {where}")
                announced = True
            self._idle(0.2)

    def _idle(self, seconds: float) -> None:
        """Wait, still serving the ground-station links (wall-clock keep-alive: no sim)."""
        fds = self.gcs.fds() if self.gcs is not None else []
        if fds:
            if self.connections:  # the link was up once: keep the vehicle visible while it is down
                self.gcs.tick_wall(time.monotonic())
            r, _, _ = select.select(fds, [], [], seconds)
            if r:
                self.gcs.poll_wall(time.monotonic())
        else:
            time.sleep(seconds)

    def run(self) -> None:
        if self.compiled_loop:
            lockstep_loop.load()  # before the link is up: no step waits for numba
        while True:
            stream = self._connect()
            self.parser = stream.parser
            try:
                self._serve(stream)
            except LinkClosed as exc:
                if self.core.sim_ended:  # the simulator said so first: not a fault
                    log("simulation ended" + ("" if self.once else ": waiting for the next"))
                else:
                    self.failsafes += 1
                    log(f"sim link lost ({exc}): safe state, reconnecting")
                    self.core.sim_link_lost()
                    self._lost = True
                if self.gcs is not None:
                    self.gcs.tick_wall(time.monotonic())  # the STATUSTEXT goes out now
            finally:
                stream.close()
            if self.once:
                return

    def _serve(self, stream) -> None:
        core = self.core
        gcs_fds = self.gcs.fds() if self.gcs is not None else []
        sim_fd = stream.fd if stream.selectable else _ZENOH_SIM
        poller = gcs_poller = None
        if sim_fd is not _ZENOH_SIM:  # the links' sockets, registered once (cheaper than select)
            poller = select.poll()
            for f in (sim_fd, *gcs_fds):
                poller.register(f, _READABLE)
            sim_no = sim_fd if isinstance(sim_fd, int) else sim_fd.fileno()
            if gcs_fds:
                gcs_poller = select.poll()
                for f in gcs_fds:
                    gcs_poller.register(f, _READABLE)
        # TCP without busy-polling: while the steps flow, the next one is awaited by one
        # blocking receive (one system call instead of poll + recv)
        flow = poller is not None and self.spin_s == 0.0
        steps = (lockstep.SocketSteps(core, self.gcs, stream.stream, stream.parser,
                                      STEADY_WAIT_S, gcs_fds, GCS_POLL_S)
                 if flow and self.compiled_loop and isinstance(stream, TcpSimStream) else None)
        flowing = False
        next_gcs = 0.0
        last_rx = time.monotonic()
        silent, self._lost = self._lost, False
        stalled = False  # silent for more than link_timeout_s, connection still up
        before = (None, 0)  # (last sensor time, its step) when the stall began
        got = None  # (frames, answer) of the frames received and handled, not yet acted on
        gcs = self.gcs
        while True:
            if flowing and not (silent or stalled):
                # the steps flow: the iterations of this loop that find the next step's frames,
                # with the branches they take only (the same calls in the same order), until a
                # receive finds none
                last_rx, next_gcs = self._flow(stream, core, gcs, gcs_poller, last_rx, next_gcs,
                                               steps, self.link_timeout_s)
                flowing = False
                got = None
            if stalled:  # what the next frames find (the core changes only in recv_step)
                before = (core.last_sensor_usec, core.sensor_step_us)
            if self.spin_s > 0.0:  # the next step's frames usually follow within microseconds
                got = stream.recv_step(core, self.spin_s)
                if not got[0]:
                    got = None
            elif flowing:
                got = stream.recv_step(core, 0.0, FLOW_WAIT_S)
                if not got[0]:  # a silence (or part of a frame): the poll on every link
                    got = None
                    flowing = False
            if got is not None:
                sim_ready, gcs_ready = True, False
            elif poller is None:
                r = self._wait_zenoh(stream, gcs_fds)
                sim_ready, gcs_ready = sim_fd in r, any(f is not sim_fd for f in r)
            else:
                # any event is "readable", as select() says for data, EOF or an error
                ready = poller.poll(100)
                if len(ready) == 1:
                    sim_ready = ready[0][0] == sim_no
                    gcs_ready = not sim_ready
                else:
                    sim_ready = any(fd == sim_no for fd, _ in ready)
                    gcs_ready = any(fd != sim_no for fd, _ in ready)
            now = time.monotonic()
            if flowing and gcs_poller is not None and now >= next_gcs:  # between flowing steps
                next_gcs = now + GCS_POLL_S
                gcs_ready = bool(gcs_poller.poll(0))
            if not sim_ready and not gcs_ready:
                stream.check()  # zenoh: the simulator left (TCP learns it from recv)
            if sim_ready:
                if got is None:
                    got = stream.recv_step(core)
                n_frames, reply = got
                if n_frames:
                    flowing = flow
                    if reply:
                        stream.send(reply)
                    if stalled:
                        self._stall_over(before, now - last_rx)
                        stalled = False
                    last_rx = now
                    if silent:
                        log("sim link back")
                        core.sim_link_restored()
                        silent = False
                    if self.gcs is not None:
                        self.gcs.tick_sim(core)
                got = None
            if self.gcs is not None and gcs_fds and gcs_ready:
                self.gcs.poll_wall(now)
            if (not (silent or stalled) and now - last_rx > self.link_timeout_s
                    and not core.sim_ended):
                stalled = True
                self.stalls += 1
                t = core.meas.t_s if core.meas is not None else 0.0
                log(f"sim link silent for {self.link_timeout_s:.1f} s at t = {t:.3f} s: "
                    "stalled, waiting for the simulator (lockstep)")
                if self.gcs is not None:
                    self.gcs.announce(WARNING, "Sim link stalled: waiting for the simulator")
            if (silent or stalled) and self.gcs is not None:
                self.gcs.tick_wall(now)

    @staticmethod
    def _flow(stream, core, gcs, gcs_poller, last_rx: float, next_gcs: float, steps=None,
              quiet_s: float = 0.0) -> tuple[float, float]:
        """``_serve``'s loop while the steps flow (TCP, no busy-poll; not silent, not stalled):
        wait for the next step with one blocking receive, answer, tick the telemetry, look at
        the ground-station links every GCS_POLL_S. Returns (the last receive's time, the next
        ground-station look) when a receive finds no frames, to the loop that polls every link
        (LinkClosed passes through). ``steps``: an ``autopilot.lockstep.SocketSteps`` on the
        stream, which serves the steps it can in one compiled call (the same receives, answers
        and objects; the step it stops at comes here with its bytes), or None. With it, a
        receive that finds nothing within less than ``quiet_s`` of the last step (a paced
        simulator's pause between its bursts of steps) looks at the ground-station links and
        waits on, in the compiled call: its next step is not the Python route's first."""
        recv_step, send, monotonic = stream.recv_step, stream.send, time.monotonic
        ll = lockstep_loop
        while True:
            looked = None  # the compiled call's look at the ground-station links, if it made one
            if steps is not None and steps.ready(next_gcs if gcs_poller is not None
                                                 else math.inf):
                code = steps.run()
                if steps.sync():
                    last_rx = float(steps.G[ll.G_LAST_RX])
                if gcs_poller is not None:  # the looks the call made
                    next_gcs = float(steps.G[ll.G_NEXT_POLL])
                if code == ll.TICKED:  # the step answered: its telemetry, maybe the links
                    now, reply = last_rx, b""
                    looked = bool(steps.I[ll.I_GCS_READY]) and gcs_poller is not None
                elif code == ll.SENT_PART:  # answered in part: the rest queued, as send does
                    steps.tcp.keep(steps.unsent())
                    now, reply = last_rx, b""
                elif code == ll.HANDOFF:  # the step not taken: the Python route's
                    n_frames, reply = core.handle_bytes(stream.parser, steps.received())
                    if not n_frames:
                        return last_rx, next_gcs
                    now = float(steps.G[ll.G_NOW])
                else:
                    # LinkClosed where the Python route raises it
                    socket_kernel.check_link(code, int(steps.I[ll.I_ERRNO]))
                    if code == ll.NO_DATA:
                        now = monotonic()
                        if now - last_rx >= quiet_s:
                            return last_rx, next_gcs
                        if gcs_poller is not None and now >= next_gcs:
                            next_gcs = now + GCS_POLL_S
                            if gcs_poller.poll(0):
                                gcs.poll_wall(now)
                    continue  # INTERRUPTED: its handler ran
            else:
                n_frames, reply = recv_step(core, 0.0, FLOW_WAIT_S)
                if not n_frames:
                    return last_rx, next_gcs
                now = monotonic()
            gcs_ready = bool(looked)
            if looked is None and gcs_poller is not None and now >= next_gcs:
                next_gcs = now + GCS_POLL_S
                gcs_ready = bool(gcs_poller.poll(0))
            if reply:
                send(reply)
            last_rx = now
            if gcs is not None:
                gcs.tick_sim(core)
                if gcs_ready:
                    gcs.poll_wall(now)

    def _stall_over(self, before: tuple, waited_s: float) -> None:
        """Frames after a stall. In lockstep the simulator waited: its next step is the one
        after the last (the flight resumes where it stopped). A step further on means it ran
        on without the autopilot's answers (a simulator that is not in lockstep, or lost
        frames): the vehicle flew open loop, the link failsafe of a lost link follows."""
        core = self.core
        (last, step), after = before, core.last_sensor_usec
        t = core.meas.t_s if core.meas is not None else 0.0
        if last is None or after is None or step == 0 or after - last <= step:
            log(f"sim link stalled {waited_s:.2f} s at t = {t:.3f} s; resumed where it stopped")
            if self.gcs is not None:
                self.gcs.announce(NOTICE, f"Sim link stalled {waited_s:.1f} s, resumed")
            return
        ran_s = (after - last) * 1e-6
        log(f"sim link silent for {waited_s:.2f} s and the simulator ran {ran_s:.3f} s on "
            f"without the autopilot (not lockstep): safe state at t = {t:.3f} s")
        self.failsafes += 1
        core.sim_link_lost()
        core.sim_link_restored()


    def _wait_zenoh(self, stream, gcs_fds: list) -> list:
        """The zenoh sim link is not selectable (it waits in zenoh's own recv): wait on it,
        and look at the ground-station links every GCS_POLL_S."""
        r = [_ZENOH_SIM] if stream.wait(0.02 if gcs_fds else 0.1) else []
        now = time.monotonic()
        if gcs_fds and now >= self._next_gcs_poll:
            self._next_gcs_poll = now + GCS_POLL_S
            r += select.select(gcs_fds, [], [], 0.0)[0]
        return r




def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="glmav-autopilot", description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="scenario1",
                    help="scenario name or TOML file: home, start mode and reference")
    process_args.add_home(ap)
    process_args.add_law(ap, registry.names())
    ap.add_argument("--vehicle", type=Path, default=None, help="nominal vehicle TOML")
    ap.add_argument("--params", type=Path, default=None,
                    help="persistent parameter file (read at start, written on PARAM_SET)")
    process_args.add_instance(ap)
    ap.add_argument("--sim", default=None, metavar="SPEC",
                    help="sim link: tcp:HOST:PORT (default tcp:127.0.0.1:4560+i) or "
                         "zenoh:?... (sysid 1+i)")
    ap.add_argument("--sim-host", default=None, help="default 127.0.0.1")
    ap.add_argument("--sim-port", type=int, default=None, help="default 4560 + i")
    ap.add_argument("--link-timeout", type=float, default=0.5,
                    help="sim-link silence reported as a stall after this many wall s")
    ap.add_argument("--once", action="store_true",
                    help="exit when the simulator closes the link instead of reconnecting")
    ap.add_argument("--gcs", action="append", default=None, metavar="SPEC",
                    help="ground-station link, repeatable: udp:HOST:PORT, udpin:HOST:PORT or "
                         "zenoh:?... (default: the PX4 UDP pair, 14550+i and 14540+i)")
    ap.add_argument("--gcs-host", default=None,
                    help="bind address of the default UDP links (loopback by default)")
    ap.add_argument("--gcs-remote", default=None,
                    help="where the default UDP links send before anyone talks back")
    ap.add_argument("--no-gcs", action="store_true", help="no ground-station links")
    process_args.add_placement(ap)
    ap.add_argument("--signing-key", type=Path, default=None,
                    help="32-byte MAVLink 2 signing key: unsigned GCS messages are ignored")
    return ap


def _signing_timestamp_now() -> int:
    """MAVLink signing timestamp (10 us units since 2015-01-01 UTC), taken once at start."""
    epoch = _dt.datetime(2015, 1, 1, tzinfo=_dt.timezone.utc)
    return int((_dt.datetime.now(_dt.timezone.utc) - epoch).total_seconds() * 1e5)


def build_gcs(args, core: AutopilotCore, fm: FlightManager, gains, vehicle) -> GcsLinks:
    """The GCS surface and its links; a gain change rebuilds the controller in place."""
    store = ParamStore(args.params) if args.params is not None else None

    def on_change(name, value, new_gains, flight):
        old = core.controller
        core.controller = registry.build_with_gains(old.name, vehicle, new_gains, old.rate_hz)
        if getattr(getattr(old, "gains", None), "extended", None) != getattr(
                new_gains, "extended", None):
            core.cstate = None  # observer dimensions changed: re-initialised from the next one
        log(f"parameter {name} = {value:g}: controller rebuilt")

    params = ParamSet(gains, fm.config, vehicle, store=store, on_change=on_change,
                      base_gains=args.base_gains, base_flight=args.base_flight,
                      controller=core.controller.name, rate_hz=core.controller.rate_hz)
    signing = None
    if args.signing_key is not None:
        signing = SigningConfig(load_signing_key(args.signing_key),
                                timestamp0=_signing_timestamp_now())
    surface = GcsSurface(fm, params, core.home, sysid=core.sysid, compid=core.compid,
                         signing=signing)
    ports = None
    if args.gcs is not None:
        ports = [port_for_spec(spec, core.sysid) for spec in args.gcs]
    return GcsLinks(surface, core, instance=args.instance,
                    bind_host=args.gcs_host or "127.0.0.1",
                    remote_host=args.gcs_remote or "127.0.0.1", ports=ports)


def check_gcs_args(args) -> None:
    if args.gcs is not None and (args.gcs_host is not None or args.gcs_remote is not None):
        raise ValueError("--gcs replaces --gcs-host/--gcs-remote: give one or the other")
    if args.gcs is not None and args.no_gcs:
        raise ValueError("--gcs and --no-gcs: give one or the other")


def claim_sysid(connector, gcs: GcsLinks | None, sysid: int):
    """With any zenoh link: hold ``glmav/<sysid>/alive`` (SysidInUse if another one does)."""
    session = gcs.zenoh_session() if gcs is not None else None  # the bus ground stations see
    if session is None and isinstance(connector, ZenohSimEnd):
        session = connector.link.session
    if session is None:
        return None
    from glmav.mav.zenoh_config import claim_token, key_alive

    return claim_token(session, key_alive(sysid))


def open_links(args, core, fm, gains, vehicle):
    """(connector, gcs, token), all open; the caller reports what goes wrong."""
    spec = sim_link_spec(args.sim, args.sim_host, args.sim_port, args.instance, listen=False,
                         flags=("--sim", "--sim-host", "--sim-port"))
    connector = sim_connector(spec, core.sysid)
    gcs = None if args.no_gcs else build_gcs(args, core, fm, gains, vehicle)
    connector.open()
    try:
        if gcs is not None:
            gcs.open()
        token = claim_sysid(connector, gcs, core.sysid)
    except BaseException:
        if gcs is not None:
            gcs.close()
        connector.close()
        raise
    return connector, gcs, token


def log_origin(origin: Origin) -> None:
    """Where the local origin came from (the simulator's first fix decided it)."""
    where = geodetic_text(origin.home)
    if origin.source == "fix":
        log(f"home {where} from the simulator's first fix ({describe_m(origin.offset_m)} from "
            "the scenario's)")
    else:
        log(f"home {where}: the simulator's first fix agrees ({origin.offset_m:.2f} m)")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        plan = load_flight_plan(args.scenario)
        if args.home is not None:
            plan = dataclasses.replace(plan, home=with_home(plan.home, args.home))
        selected = registry.select(args.controller, args.preset)
        gains = selected.gains
        vehicle = load_nominal_vehicle(args.vehicle)
        if not 0 <= args.instance <= 254:  # system id 1 + i must fit a byte
            raise ConfigError(f"--instance: must be in [0, 254], got {args.instance}")
        if not args.link_timeout > 0:
            raise ConfigError(f"--link-timeout: must be > 0, got {args.link_timeout}")
        launch = LaunchSequence(vehicle) if plan.launch_start else None  # gun-launched start
        fm = FlightManager(trajectory=plan_trajectory(plan), airborne_start=plan.airborne_start,
                           launch=launch)
        args.base_gains, args.base_flight = gains, fm.config
        if args.params is not None:
            gains, flight_cfg = ParamStore(args.params).load(gains, fm.config)
            fm.set_config(flight_cfg)
        core = AutopilotCore(vehicle, selected.build(vehicle, gains=gains), fm,
                             plan.home.geodetic_rad(), sysid=1 + args.instance,
                             start_ned_m=plan.start_ned_m, home_given=args.home is not None,
                             on_origin=log_origin)
        check_gcs_args(args)
        connector, gcs, _token = open_links(args, core, fm, gains, vehicle)
    except PortInUse as exc:
        log(f"sysid {core.sysid} already in use: {exc} (another vehicle with --instance "
            f"{args.instance}?)")
        return 2
    except SysidInUse:
        log(f"sysid {core.sysid} already in use: another autopilot holds glmav/{core.sysid}/alive "
            "on zenoh")
        return 2
    except ConnectionError as exc:  # a zenoh session that does not open (no router): runtime
        log(str(exc).splitlines()[0])
        return 1
    except (ConfigError, ValueError, OSError) as exc:
        log(str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
        return 2
    client = SimLinkClient(core, connector, link_timeout_s=args.link_timeout,
                           gcs=gcs, once=args.once)
    client.spin_s = max(0.0, args.spin_us) * 1e-6
    client.pair = args.pair == "auto" and args.cpu is None and client.spin_s == 0.0
    try:
        settle_for_lockstep(args.cpu)
    except ValueError as exc:
        if gcs is not None:
            gcs.close()
        log(str(exc))
        return 2
    if gcs is not None and args.gcs is None:
        i, remote = args.instance, args.gcs_remote or "127.0.0.1"
        log(f"ground stations: udp {remote}:{GCS_REMOTE_PORT + i}, scripts: udp "
            f"{remote}:{API_REMOTE_PORT + i}")
    elif gcs is not None:
        log(f"ground stations: {', '.join(p.describe for p in gcs.ports)}")
    law = core.controller
    log(f"controller {law.name} at {law.rate_hz:g} Hz")
    stop_on_signals()
    try:
        client.run()
    except Stop as exc:
        log(f"stopped: {exc}")
    except ContractError as exc:  # a user's law, at its first update
        log(str(exc))
        return 2
    except HomeMismatch as exc:  # at the first fix: nothing flown yet
        log(str(exc))
        return 2
    finally:
        if gcs is not None:
            gcs.close()
        connector.close()
    c = core.counters()
    log(f"sensor messages {c.sensor_msgs}, rejected {c.rejected}, out of order "
        f"{c.out_of_order}, rate mismatches {c.rate_mismatch}, "
        f"dropped frames {client.parser.counters.dropped}, sim link stalls {client.stalls}, "
        f"failsafes {client.failsafes}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
