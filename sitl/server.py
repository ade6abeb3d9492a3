"""``glmav-sitl``: the simulator process, PX4 simulator_mavlink contract on TCP 4560 + i or zenoh.

It listens, and for each step sends HIL_STATE_QUATERNION (the measured state), HIL_GPS (10 Hz)
and HIL_SENSOR; then it waits for the HIL_ACTUATOR_CONTROLS (lockstep flag) that echoes the
step's time_usec before stepping the physics (``sitl.runtime.SimCore``).

Lockstep (``--on-timeout wait``, the default) is strict, as in PX4's lockstep simulators: every
step, the first included, waits for its answer however long that takes, so a busy, swapped or
paused machine changes how long a flight takes, never the flight. A wait longer than
``--actuator-timeout`` wall seconds is a stall: logged when it starts and when the answer comes
("sim link stalled N s"), counted in the closing line; the flight resumes at the step it stopped
at. An autopilot that leaves (its connection closes) is waited for, as before.

Not lockstep (``--on-timeout hold`` or ``stop``): a wall-clock failsafe. Until the first actuator
message arrives the simulator holds time at 0 for a grace period, then freewheels at real-time
pace with the initial command; a missing reply is waited for ``--actuator-timeout`` seconds of
wall time, then reported; ``hold`` keeps flying the last command at real-time pace until the
autopilot answers again, ``stop`` ends the run (exit 3). Never a silent hang. Malformed frames are
dropped and counted by the stream parser.

``--speed S`` paces simulated time to S x wall time (``sitl.pacer``): it may lead the wall
clock by up to ``--pace-lead-ms`` (4 ms), then the simulator sleeps until it leads by nothing, so
the steps come in short bursts with one sleep a burst instead of a sleep a step.

The run ends at ``--duration`` (default: the scenario's ``duration_s``; an interactive world,
``interactive = true`` as ``ground`` and ``hover``, runs until stopped, as PX4 SITL does). At the
end the simulator says so on the link before closing it (``SimWire.end_frame``: a HEARTBEAT with
MAV_STATE_POWEROFF, glmav.mav.hil), so the autopilot reports "simulation ended", not a lost link;
so does a simulator stopped by SIGTERM / SIGINT (Ctrl-C), not one that is killed or crashes.

``--link zenoh:?...`` carries the sim link on ``glmav/<1 + i>/sim/{sensor,actuator}`` with the
same lockstep (see ``glmav.mav.simlink``); a second simulator with the same sysid on zenoh is
refused (exit 2).

Memory stays flat however long it runs: the ground truth (``--truth-log``, off by default) is
streamed to disk in chunks (``sitl.truth``), the sensor->actuator latency goes into a fixed-bin
histogram (``glmav.histogram``) for the closing median and p99.

    glmav-sitl --scenario scenario2 --speed 0 --duration 40 --truth-log truth.npy
    glmav-sitl --scenario hover --link 'zenoh:?connect=tcp/127.0.0.1:7447'
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

from glmav import jit, process_args
from glmav.config import ConfigError
from glmav.histogram import LogHistogram
from glmav.home import with_home
from glmav.mav import socket_kernel
from glmav.mav.codec import StreamParser
from glmav.mav.connection import SysidInUse
from glmav.mav.links import LinkClosed
from glmav.mav.simlink import TcpSimStream, ZenohSimEnd, sim_link_spec, sim_listener
from glmav.process import Stop, pair_on_one_cpu, settle_for_lockstep, stop_on_signals
from sitl import lockstep_loop
from sitl.lockstep import FusedStep, fused_why_not
from sitl.lockstep_loop import S_LAST_T, S_SENT_T, S_STEPS, S_TIMED, S_WALL
from sitl.pacer import PACE_LEAD_S, Pacer
from sitl.runtime import SimCore
from sitl.scenario import load_scenario
from sitl.truth import TruthWriter
from sitl.vehicle import load_true_vehicle
from sitl.wire import SimWire

FREEWHEEL_GRACE_S = 0.5
LATENCY_RANGE_S = (1e-6, 10.0)  # the latency histogram's range: 1 us to 10 s, 100 bins a decade
LATENCY_BLOCK = 1024  # latencies kept before they go into the histogram in one add_many


def log(msg: str) -> None:
    print(f"glmav-sitl: {msg}", file=sys.stderr, flush=True)


STOP_SIGNALS = ("SIGTERM", "SIGINT")  # a Stop from these is the user's: the run ends cleanly


class SimServer:
    """The lockstep loop over one sim-link connection at a time (see module doc); ``server`` is
    a listener of ``glmav.mav.simlink`` (TCP or zenoh), ``wire`` the frames of ``core``.

    ``kernel="auto" | "compiled" | "reference"`` (``glmav.jit.choose``): the form of the common
    lockstep step over TCP, ``sitl.lockstep.FusedStep``'s one compiled call (where the world
    and the options allow it: ``fused_why_not``, no truth log, no busy-polling) or the Python
    route ``SimWire.answer`` -> ``SimCore.step`` -> ``SimWire.step_frames`` (the same bytes,
    states and counters)."""

    def __init__(self, core: SimCore, wire: SimWire, server, *, speed: float, duration_s: float,
                 actuator_timeout_s: float, on_timeout: str, kernel: str = "auto",
                 pace_lead_s: float = PACE_LEAD_S):
        self.core, self.wire, self.server = core, wire, server
        self.kernel = jit.choose(kernel, why_not=fused_why_not(core, wire))
        self.fused = FusedStep(core, wire) if self.kernel == "compiled" else None
        # on a real socket: the fused steps many a compiled call (sitl.lockstep_loop), paced
        # or not; False: one a call, Python between (the same bytes and stamps)
        self.compiled_loop = self.fused is not None
        self.pacer = Pacer(speed, pace_lead_s)
        self.duration_s = duration_s
        self.timeout_s = actuator_timeout_s
        self.on_timeout = on_timeout
        self.spin_s = 0.0
        self.pair = False  # pin to the sim port's CPU when the autopilot is on this host
        self.parser = StreamParser()
        self.truth: TruthWriter | None = None  # ground truth per step, for --truth-log only
        self.lockstep_steps = 0
        self.lockstep_wall_s = 0.0  # wall time between consecutive lockstep steps, summed
        self.lockstep_timed = 0  # the steps in that sum
        self._last_lockstep: float | None = None
        self.freewheel_steps = 0
        self.timeouts = 0
        self.stalls = 0  # lockstep waits longer than timeout_s (--on-timeout wait)
        # sensor batch sent -> its actuator reply applied, s
        self._latency = LogHistogram(*LATENCY_RANGE_S, bins_per_decade=100)
        self._latencies: list[float] = []  # at most LATENCY_BLOCK, not yet in _latency

    @property
    def latency(self) -> LogHistogram:
        """The sensor->actuator latencies so far (s)."""
        self._fold_latencies()
        return self._latency

    def _add_latency(self, seconds: float) -> None:
        lat = self._latencies
        lat.append(seconds)
        if len(lat) >= LATENCY_BLOCK:
            self._fold_latencies()

    def _fold_latencies(self) -> None:
        if self._latencies:
            self._latency.add_many(self._latencies)
            self._latencies.clear()

    def record(self) -> None:
        if self.truth is None:
            return
        c = self.core
        self.truth.append(c.t_s, c.x, c.u, c.on_ground, c.phase)

    def done(self) -> bool:
        return self.core.t_s >= self.duration_s - 1e-12

    def _actuator_for(self, frames, want_usec: int | None) -> bool:
        """Apply the newest actuator message in ``frames``; True if it answers ``want_usec``
        (any time when ``want_usec`` is None)."""
        cmd = self.wire.actuator_command(frames, want_usec)
        if cmd is None:
            return False
        self.core.u = cmd
        self.core.deploy = self.wire.deploy  # the launch world's controls[4] (sitl.launch_sim)
        return True

    def _answer(self, stream, want_usec: int, spin_s: float = 0.0, wait_s: float = 0.0,
                data: bytes | None = None) -> bool:
        """Receive and apply the newest actuator message that answers ``want_usec``: True if
        one came (``_actuator_for`` of the frames waiting now, or of those that come within
        ``wait_s`` s, in one compiled call where the stream can: ``recv_answer``); ``data``:
        the bytes already received from the stream instead (``SimWire.answer`` of them)."""
        if data is None:
            cmd = stream.recv_answer(self.wire, want_usec, spin_s, wait_s)[1]
        else:
            cmd = self.wire.answer(stream.parser, data, want_usec)[1]
        if cmd is None:
            return False
        self.core.u = cmd
        self.core.deploy = self.wire.deploy  # the launch world's controls[4] (sitl.launch_sim)
        return True

    def sensor_frames(self) -> bytes:
        return self.wire.step_frames(self.core)

    def step(self) -> None:
        self.record()
        self.core.step()

    def run_connection(self, stream) -> None:
        """Serve one autopilot until the run ends (returns, after the end notice) or the link
        drops (LinkClosed)."""
        if self.on_timeout == "wait":
            self.run_lockstep(stream)
        else:
            self.run_failsafe(stream)
        stream.send(self.wire.end_frame())  # the scenario is over: say so before closing

    def run_failsafe(self, stream) -> None:
        """The link that is not strict lockstep (``--on-timeout hold|stop``): a grace period,
        then freewheeling at real-time pace while the autopilot is silent."""
        core = self.core
        self.parser = stream.parser
        self._last_lockstep = None
        lockstep = False
        wait_from = time.perf_counter()
        stream.send(self.sensor_frames())
        t_sent = time.perf_counter()
        while not self.done():
            want = core.time_usec
            got = False
            deadline = time.perf_counter() + (self.timeout_s if lockstep else 0.0)
            while True:
                frames = stream.recv_frames(self.spin_s if lockstep else 0.0)
                if frames and self._actuator_for(frames, want if lockstep else None):
                    got = True
                    break
                remaining = deadline - time.perf_counter()
                if not lockstep:
                    if time.perf_counter() - wait_from < FREEWHEEL_GRACE_S and core.k == 0:
                        stream.wait(0.01)
                        if stream.resend_s and time.perf_counter() - t_sent > stream.resend_s:
                            stream.send(self.sensor_frames())  # answered idempotently
                            t_sent = time.perf_counter()
                        continue
                    break  # freewheel: one paced step without waiting
                if remaining <= 0.0:
                    break
                stream.wait(remaining)
            if got:
                now = time.perf_counter()
                if lockstep:
                    self._add_latency(now - t_sent)
                    if self._last_lockstep is not None:
                        self.lockstep_wall_s += now - self._last_lockstep
                        self.lockstep_timed += 1
                self._last_lockstep = now
                if not lockstep:
                    log(f"lockstep on at t = {core.t_s:.3f} s")
                    lockstep = True
                    self.pacer.reset(core.t_s)
                self.lockstep_steps += 1
                self.step()
                self.pacer.wait(core.t_s)
            elif lockstep:
                self.timeouts += 1
                log(f"no HIL_ACTUATOR_CONTROLS for {self.timeout_s:.2f} s at t = {core.t_s:.3f} s")
                if self.on_timeout == "stop":
                    raise Stop("actuator timeout")
                log("holding the last command at real-time pace until the autopilot answers")
                lockstep = False
                self._last_lockstep = None
                self.pacer.reset(core.t_s)
                wait_from = 0.0
                continue
            else:
                if core.k == 0 and self.freewheel_steps == 0:
                    log("no actuator message yet: freewheeling at real-time pace")
                    self.pacer.reset(core.t_s)
                self.freewheel_steps += 1
                self.step()
                self.pacer.wait(core.t_s, speed=1.0)
            frames_out = self.sensor_frames()
            t_sent = time.perf_counter()  # before send: a peer on this CPU may run inside it
            stream.send(frames_out)
        self.record()

    def run_lockstep(self, stream) -> None:
        """``--on-timeout wait``: strict lockstep from the first step, as PX4's lockstep
        simulators. Each step waits for the answer however long it takes; no wall-clock timer
        changes the flight. A wait longer than ``timeout_s`` is a stall: reported when it
        starts and when the answer comes ("sim link stalled N s"), counted, and the flight goes
        on from the step it stopped at. Only a closed link (LinkClosed) ends the connection.
        The wall clock is read only when a wait times out, besides the latency stamps.
        Without busy-polling or resends (TCP, the default), the wait for the answer is one
        blocking receive (``recv_answer``'s ``wait_s``): one system call a step. Once in
        lockstep, off the ground, the common steps over TCP run in :meth:`_run_fused` (one
        compiled call a step) until one it does not take, which comes back here."""
        core = self.core
        self.parser = stream.parser
        self._last_lockstep = None
        lockstep = False
        timeout, spin = self.timeout_s, self.spin_s
        resend = stream.resend_s  # zenoh may lose the very first samples: repeat them
        # how long one blocking receive waits (0: the stream's own wait between receives)
        block = 0.0 if spin or resend else timeout or 0.5
        fused = self.fused
        if fused is not None:
            if not (block and self.truth is None and isinstance(stream, TcpSimStream)
                    and fused.bind(stream.parser)):
                fused = None
        data = None  # bytes _run_fused received and left to this loop
        stream.send(self.sensor_frames())
        t_sent = time.perf_counter()
        while not self.done():
            want = core.time_usec
            stalled = False
            got = self._answer(stream, want, spin, block, data)
            data = None
            while not got:
                if block or not stream.wait(resend if resend and not lockstep
                                            else timeout or 0.5):
                    waited = time.perf_counter() - t_sent
                    if not lockstep and resend:
                        stream.send(self.sensor_frames())  # answered idempotently
                    if not stalled and waited >= timeout:
                        stalled = True
                        self.stalls += 1
                        log(f"sim link stalled: no HIL_ACTUATOR_CONTROLS for {waited:.2f} s at "
                            f"t = {core.t_s:.3f} s; waiting (lockstep)")
                got = self._answer(stream, want, 0.0, block)
            now = time.perf_counter()
            if stalled:
                log(f"sim link stalled {now - t_sent:.2f} s at t = {core.t_s:.3f} s; resumed "
                    "where it stopped")
                self.pacer.reset(core.t_s)  # --speed > 0: no catching up on the stall
                self._last_lockstep = None  # the stall is not lockstep time
            if lockstep:
                self._add_latency(now - t_sent)
                if self._last_lockstep is not None:
                    self.lockstep_wall_s += now - self._last_lockstep
                    self.lockstep_timed += 1
            else:
                log(f"lockstep on at t = {core.t_s:.3f} s")
                lockstep = True
                self.pacer.reset(core.t_s)
            self._last_lockstep = now
            self.lockstep_steps += 1
            self.step()
            self.pacer.wait(core.t_s)
            frames_out = self.sensor_frames()
            t_sent = time.perf_counter()  # before send: a peer on this CPU may run inside it
            stream.send(frames_out)
            if fused is not None and not core.on_ground and not stream.parser.buffered:
                data, t_sent = self._run_fused(stream.stream, fused, t_sent, block)
        self.record()

    def _run_fused(self, tcp, fused: FusedStep, t_sent: float, block: float
                   ) -> tuple[bytes | None, float]:
        """The lockstep steps that ``fused`` takes, each one blocking receive on the TCP stream
        ``tcp``, one compiled call and one send, until the run is done or a step it declines
        (its bytes, or b"" when none came within ``block`` s, go back to
        :meth:`run_lockstep` with the time the last frames were sent). On a real socket the
        steps run in compiled calls of many steps each (``sitl.lockstep_loop``: the same
        calls, bytes and stamps, the pacer's rule; :meth:`_socket_steps` takes what they stop
        at; a step that leads the wall clock too far is sent here after the pacer's sleep).
        The core, the wire, the parser and the server's counters are written back however it
        ends."""
        recv, send, advance = tcp.recv_wait, tcp.send, fused.advance
        clock = time.perf_counter
        add = self._latencies.append
        room = LATENCY_BLOCK - len(self._latencies)  # latencies before the next fold
        pacer = self.pacer
        paced = pacer.speed > 0.0
        dt = self.core.dt_s
        k = self.core.k
        end = self.duration_s - 1e-12  # done()
        last = self._last_lockstep
        wall, timed, steps = 0.0, 0, 0
        data = None
        loop = (fused.socket_steps(tcp, LATENCY_BLOCK) if self.compiled_loop
                and (not paced or pacer.on_perf_counter) else None)
        if loop is not None and not tcp.arm_wait(block):
            loop = None
        fused.load()
        try:
            while k * dt < end:
                if loop is not None and not tcp.queued:
                    code = loop.run(room, end, t_sent, last, pacer)
                    S = loop.S
                    n = int(S[S_STEPS])
                    if n:
                        self._latencies.extend(loop.lat[:n].tolist())
                        room -= n
                        if room <= 0:
                            self._fold_latencies()
                            room = LATENCY_BLOCK
                        wall += S[S_WALL]
                        timed += int(S[S_TIMED])
                        steps += n
                        k += n
                        last = S[S_LAST_T]
                    t_sent = S[S_SENT_T]
                    if code == lockstep_loop.PACE:  # the step taken: its frames after the sleep
                        pacer.wait(k * dt)
                        t_sent = clock()
                        send(fused.out[:int(S[lockstep_loop.S_END])].tobytes())
                        continue
                    frames, data, now = self._socket_steps(code, loop, tcp, fused)
                    if frames is None:
                        if data is not None:
                            break
                        continue
                else:
                    data = recv(block)
                    now = clock()
                    frames = advance(data) if data else None
                    if frames is None:
                        break
                    data = None
                add(now - t_sent)
                room -= 1
                if room <= 0:
                    self._fold_latencies()
                    room = LATENCY_BLOCK
                if last is not None:
                    wall += now - last
                    timed += 1
                last = now
                steps += 1
                k += 1
                if paced:
                    pacer.wait(k * dt)
                t_sent = clock()  # before send: a peer on this CPU may run inside it
                send(frames)
        finally:
            fused.commit()
            self.lockstep_wall_s += wall
            self.lockstep_timed += timed
            self.lockstep_steps += steps
            self._last_lockstep = last
        return data, t_sent

    @staticmethod
    def _socket_steps(code: int, loop, tcp, fused: FusedStep) -> tuple:
        """What :meth:`_run_fused` does where a compiled call of steps stopped (``code``,
        ``sitl.lockstep_loop``): (frames of a step to finish here, the bytes to hand back to
        the Python route (b"" for none came), the receive's stamp); (None, None, 0.0): call
        again. LinkClosed where the Python loop's receive or send raises it."""
        S = loop.S
        if code == lockstep_loop.STEPPED:  # the step taken, its frames by the Python route
            fused.commit()
            return fused.stepped_frames(), None, S[lockstep_loop.S_NOW]
        if code == lockstep_loop.DECLINED:
            return None, loop.received(), 0.0
        if code == lockstep_loop.NO_DATA:  # SO_RCVTIMEO ran out: recv_wait's b""
            return None, b"", 0.0
        socket_kernel.check_link(code, int(S[lockstep_loop.S_ERRNO]))
        if code == lockstep_loop.SENT_PART:  # the rest of the frames queued, as send keeps it
            sent, end = int(S[lockstep_loop.S_SENT]), int(S[lockstep_loop.S_END])
            tcp.keep(fused.out[sent:end].tobytes())
        return None, None, 0.0  # DONE, FULL, INTERRUPTED (its handler runs now), SENT_PART

    def lockstep_factor(self) -> float:
        """Simulated time over wall time while in lockstep (waits for a connection and
        freewheeling excluded); NaN before two lockstep steps."""
        if self.lockstep_timed == 0:
            return float("nan")
        return self.lockstep_timed * self.core.dt_s / self.lockstep_wall_s

    def serve(self) -> None:
        """Accept autopilots until the simulated duration is reached."""
        addr = self.server.describe
        log(f"listening on {addr}, waiting for the autopilot")
        while not self.done():
            stream = self.server.accept(timeout=0.5)
            if stream is None:
                continue
            log(f"autopilot connected at t = {self.core.t_s:.3f} s")
            if self.pair and isinstance(stream, TcpSimStream):
                self.pair = False  # once: the process stays where it went
                cpu, why = pair_on_one_cpu(stream.stream.sock, self.server.server.port)
                if cpu is not None:
                    log(f"paired with the autopilot on CPU {cpu} (same host; --pair off "
                        "leaves the placement to the scheduler)")
                else:
                    log(f"not pairing with the autopilot: {why}; the scheduler places this process")
            try:
                self.run_connection(stream)
            except LinkClosed as exc:
                log(f"autopilot link lost at t = {self.core.t_s:.3f} s ({exc}); waiting")
            except Stop as exc:
                if str(exc) in STOP_SIGNALS:  # stopped by the user: the simulation ends here
                    self.say_ended(stream)
                raise
            finally:
                stream.close()

    def say_ended(self, stream) -> None:
        """The end notice on ``stream``, if it still takes it (best effort: we are leaving)."""
        try:
            stream.send(self.wire.end_frame())
        except (LinkClosed, OSError):
            pass



def claim_sim_sysid(server: ZenohSimEnd, sysid: int) -> None:
    """Hold ``glmav/<sysid>/sim/alive`` for the run (SysidInUse when another one does)."""
    from glmav.mav.zenoh_config import claim_token, key_sim_alive

    server.token = claim_token(server.link.session, key_sim_alive(sysid), connect_s=0.3)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="glmav-sitl", description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="scenario1", help="scenario name or TOML file")
    process_args.add_home(ap)
    ap.add_argument("--vehicle", type=Path, default=None, help="true vehicle TOML")
    ap.add_argument("--speed", type=float, default=0.0,
                    help="0 = as fast as possible (default), 1 = real time")
    ap.add_argument("--pace-lead-ms", type=float, default=PACE_LEAD_S * 1e3,
                    help="with --speed > 0: how far simulated time may lead the wall clock "
                         "before the simulator sleeps (steps in bursts, one sleep a burst; "
                         f"default {PACE_LEAD_S * 1e3:g} ms, 0 = sleep before any lead)")
    ap.add_argument("--duration", type=float, default=None, help="seconds (default: scenario)")
    ap.add_argument("--seed", type=int, default=None, help="override the scenario seed")
    process_args.add_instance(ap)
    ap.add_argument("--link", default=None, metavar="SPEC",
                    help="sim link: tcpin:HOST:PORT (default tcpin:127.0.0.1:4560+i) or "
                         "zenoh:?... (sysid 1+i)")
    ap.add_argument("--host", default=None, help="TCP bind address (default 127.0.0.1)")
    ap.add_argument("--port", type=int, default=None, help="TCP port (default 4560 + i)")
    ap.add_argument("--dt", type=float, default=0.001, help="physics step, s")
    ap.add_argument("--actuator-timeout", type=float, default=0.5,
                    help="wall seconds without the answer: a stall (reported) with --on-timeout "
                         "wait, the failsafe's trigger with hold / stop")
    ap.add_argument("--on-timeout", choices=("wait", "hold", "stop"), default="wait",
                    help="wait (default): lockstep, wait for the autopilot however long it takes; "
                         "hold: not lockstep, fly the last command at real-time pace until it "
                         "answers; stop: end the run (exit 3)")
    ap.add_argument("--truth-log", type=Path, default=None, metavar="FILE.npy",
                    help="stream every step's ground truth to this .npy (sitl.truth; "
                         "634 MB per simulated hour at 1 kHz)")
    process_args.add_placement(ap)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        scenario = load_scenario(args.scenario)
        if args.home is not None:
            scenario = dataclasses.replace(scenario, home=with_home(scenario.home, args.home))
        if args.seed is not None:
            if args.seed < 0:
                raise ConfigError(f"--seed: must be >= 0, got {args.seed}")
            scenario = dataclasses.replace(scenario, seed=args.seed)
        for name in ("speed", "actuator_timeout", "pace_lead_ms"):
            if not getattr(args, name) >= 0.0:
                raise ConfigError(f"--{name.replace('_', '-')}: must be >= 0")
        if not 0 < args.dt <= 0.01:
            raise ConfigError(f"--dt: must be in (0, 0.01] s, got {args.dt}")
        if args.duration is not None and not args.duration > 0:
            raise ConfigError(f"--duration: must be > 0, got {args.duration}")
        if not 0 <= args.instance <= 254:  # system id 1 + i must fit a byte
            raise ConfigError(f"--instance: must be in [0, 254], got {args.instance}")
        vehicle = load_true_vehicle(args.vehicle)
        core = SimCore(scenario, vehicle, dt_s=args.dt)
        wire = SimWire(vehicle, core.home, sysid=1 + args.instance)
        truth = None if args.truth_log is None else TruthWriter(args.truth_log)
        spec = sim_link_spec(args.link, args.host, args.port, args.instance, listen=True,
                             flags=("--link", "--host", "--port"))
        server = sim_listener(spec, wire.sysid)
    except (ConfigError, ValueError) as exc:
        log(f"--link: {exc}" if str(exc).startswith("'") else str(exc))
        return 2
    try:
        server.open()
        if isinstance(server, ZenohSimEnd):
            claim_sim_sysid(server, wire.sysid)
    except ConnectionError as exc:  # a zenoh session that does not open (no router): runtime
        log(f"{server.describe}: {str(exc).splitlines()[0]}")
        return 1
    except OSError as exc:  # a busy TCP port
        log(f"{server.describe}: {exc}")
        return 2
    except SysidInUse:
        server.close()
        log(f"sysid {wire.sysid} already in use: another simulator holds "
            f"glmav/{wire.sysid}/sim/alive on zenoh")
        return 2
    duration = scenario.run_duration_s(args.duration)
    sim = SimServer(core, wire, server, speed=args.speed, duration_s=duration,
                    actuator_timeout_s=args.actuator_timeout, on_timeout=args.on_timeout,
                    pace_lead_s=args.pace_lead_ms * 1e-3)
    sim.spin_s = max(0.0, args.spin_us) * 1e-6
    sim.pair = args.pair == "auto" and args.cpu is None and sim.spin_s == 0.0
    try:
        settle_for_lockstep(args.cpu)
        if truth is not None:
            args.truth_log.parent.mkdir(parents=True, exist_ok=True)
            sim.truth = truth.open()
    except (ValueError, OSError) as exc:
        server.close()
        log(f"--truth-log: {exc}" if isinstance(exc, OSError) else str(exc))
        return 2
    stop_on_signals()
    code = 0
    wall0 = time.perf_counter()
    try:
        sim.serve()
    except Stop as exc:
        log(f"stopped: {exc}")
        code = 3 if str(exc) == "actuator timeout" else 0
    finally:
        server.close()
        if sim.truth is not None:
            sim.truth.close()
        wall = time.perf_counter() - wall0
        log(f"t = {core.t_s:.3f} s simulated in {wall:.2f} s wall; lockstep steps "
            f"{sim.lockstep_steps}, freewheel {sim.freewheel_steps}, timeouts {sim.timeouts}, "
            f"stalls {sim.stalls}, dropped frames {sim.parser.counters.dropped}")
        lat = sim.latency
        if lat.count:
            log(f"sensor->actuator latency median {lat.quantile(0.5) * 1e6:.0f} us, "
                f"p99 {lat.quantile(0.99) * 1e6:.0f} us over {lat.count} steps; "
                f"real-time factor {sim.lockstep_factor():.2f} in lockstep "
                f"({core.t_s / wall:.2f} overall, waits included)")
    return code


if __name__ == "__main__":
    sys.exit(main())
