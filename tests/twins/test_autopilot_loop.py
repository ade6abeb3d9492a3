"""The autopilot's steady lockstep steps over TCP in compiled calls
(``autopilot.lockstep_loop.serve``, through ``SimLinkClient._flow`` with an
``autopilot.lockstep.SocketSteps``) against the loop with Python around every step
(``_flow`` without it: ``TcpSimStream.recv_step`` -> ``AutopilotCore.handle_bytes`` ->
``send`` -> ``GcsLinks.tick_sim``), bit for bit.

Each test flies a flight over a real loopback TCP connection: the simulator's end is a thread
that sends each step's frames (``SimWire.step_frames``), waits for the answer, applies it
(``SimWire.answer``) and steps the simulated vehicle, and leaves after its last step (the
autopilot's end sees the connection closed, as when a simulator ends). It compares every byte
the autopilot sent, its telemetry's datagrams, and the core, law, flight logic, parser and
telemetry clock where the flight ends; and asserts what stopped the compiled calls."""

from __future__ import annotations

import dataclasses
import select
import socket
import threading
import time

import pytest

from autopilot import lockstep_loop
from autopilot.commander.modes import Mode
from autopilot.control.gains import load_gains
from autopilot.lockstep import SocketSteps
from autopilot.mavlink.links import GcsLinks
from autopilot.mavlink.params import ParamSet
from autopilot.mavlink.surface import GcsSurface
from autopilot.navigation.flight_plan import load_flight_plan
from autopilot.server import FLOW_WAIT_S, GCS_POLL_S, SimLinkClient
from autopilot.vehicle import load_nominal_vehicle
from experiments.closed_loop import make_cores
from glmav.mav.codec import StreamParser
from glmav.mav.hil import MSG_ID_HIL_SENSOR
from glmav.mav.links import LinkClosed, TcpStream
from glmav.mav.simlink import TcpSimStream
from sitl.scenario import load_scenario
from sitl.vehicle import load_true_vehicle
from sitl.wire import SimWire
from tests.loopback import tcp_pair

pytestmark = pytest.mark.skipif(not lockstep_loop.AVAILABLE,
                                reason="the compiled socket loop needs Linux's C library")

_ANSWER = lockstep_loop.ANSWER_BYTES


class _Sim(threading.Thread):
    """The simulator's end: ``steps`` lockstep steps of ``sim`` (a SimCore), the answers to
    each step's HIL_SENSOR frames awaited whole; every byte received kept; ``frames(k, data)``
    may change a step's bytes into the parts it sends (a short pause between them)."""

    def __init__(self, sock, sim, wire, steps: int, frames=None):
        super().__init__(daemon=True)
        self.sock, self.sim, self.wire, self.steps, self.frames = sock, sim, wire, steps, frames
        self.got: list[bytes] = []

    def run(self) -> None:
        parser = StreamParser()
        try:
            for k in range(self.steps):
                data = self.wire.step_frames(self.sim)
                parts = [data] if self.frames is None else self.frames(k, data)
                for i, part in enumerate(parts):
                    if i or not part:
                        time.sleep(0.001 if part else 0.01)
                    self.sock.sendall(part)
                sensors = sum(f.msgid == MSG_ID_HIL_SENSOR
                              for f in StreamParser().feed(b"".join(parts)))
                reply = b""
                while len(reply) < _ANSWER * sensors:
                    part = self.sock.recv(65536)
                    if not part:
                        return
                    reply += part
                self.got.append(reply)
                cmd = self.wire.answer(parser, reply)[1]
                if cmd is not None:
                    self.sim.u = cmd
                self.sim.step()
        except OSError:
            return
        finally:
            self.sock.close()


class _Port:
    def __init__(self) -> None:
        self.sent: list[bytes] = []

    def send(self, data: bytes) -> None:
        self.sent.append(data)


def _fly(compiled: bool, steps: int, scenario: str = "scenario2", preset: str = "robust",
         frames=None, calls=None, setup=None, quiet_s: float = 0.0, port=None):
    sc, plan = load_scenario(scenario), load_flight_plan(scenario)
    vt, vn = load_true_vehicle(), load_nominal_vehicle()
    sim, ap = make_cores(sc, plan, load_gains(preset), vt, vn)
    if setup is not None:
        setup(ap.flight)
    surface = GcsSurface(ap.flight, ParamSet(load_gains(preset), ap.flight.config, vn),
                         ap.home, sysid=ap.sysid, compid=ap.compid)
    port = _Port() if port is None else port
    gcs = GcsLinks(surface, ap, ports=[port])
    poller = None
    if hasattr(port, "fd"):  # a ground-station link the server looks at
        poller = select.poll()
        poller.register(port.fd(), select.POLLIN)
    a, b = tcp_pair()
    peer = _Sim(b, sim, SimWire(vt, sim.home), steps, frames)
    peer.start()
    stream = TcpSimStream(TcpStream(a), "socketpair")
    fds = [port.fd()] if poller is not None else []
    loop = (SocketSteps(ap, gcs, stream.stream, stream.parser, FLOW_WAIT_S, fds, GCS_POLL_S)
            if compiled else None)
    if loop is not None and calls is not None:
        real = loop.run

        def run():
            code = real()
            calls.append((code, int(loop.I[lockstep_loop.I_STEPS])))
            return code

        loop.run = run
    closed = None
    try:
        while True:  # _serve's part: the flow, and again after a silence
            SimLinkClient._flow(stream, ap, gcs, poller, time.monotonic(), 0.0, loop, quiet_s)
    except LinkClosed as exc:
        closed = str(exc)
    finally:
        a.close()
        peer.join(10.0)
    fm, ctrl = ap.flight, ap.controller
    summary = (ap.meas, ap.cstate, ap.output, ap.reference, ap.command, ap.counters(),
               ap.last_sensor_usec, ap.sensor_step_us, ap._seq, ap._state_payload,
               ap._state_wire, fm.meas, fm.nav.last_reference, fm.mode, fm.landed_state.state,
               fm.landed_state._since, fm.singular, fm.gcs.lost, ctrl._held.tolist(),
               ctrl._held_state is ap.cstate, ctrl._ref_last is ap.reference,
               ctrl._ref_filled, ctrl._ref_arrays, ctrl._ref_p.tolist(),
               dataclasses.astuple(stream.parser.counters), gcs._t_sim, gcs._next_tick,
               closed)
    return b"".join(peer.got), b"".join(port.sent), summary


def _same(fast, ref) -> None:
    assert len(fast[0]) == len(ref[0]) > 0
    assert fast[0] == ref[0]
    assert fast[1] == ref[1]
    assert repr(fast[2]) == repr(ref[2])


def test_a_flight_is_the_python_routes():
    """scenario 2's trajectory, 3 s: the compiled calls take every step, each stopping after
    a telemetry tick's (every 5 ms: the server ticks); nothing else stops them."""
    calls: list = []
    fast = _fly(True, 3000, calls=calls)
    ref = _fly(False, 3000)
    _same(fast, ref)
    taken = sum(n for _, n in calls)
    assert taken > 2900  # all but the first steps (the origin, the law's start) compiled
    assert {c for c, _ in calls} == {lockstep_loop.TICKED, lockstep_loop.CLOSED}
    assert fast[2][-1] == "peer closed the connection"


@pytest.mark.parametrize("preset", ["paper", "robust"])
def test_each_observer_size(preset):
    """The paper law's 9-state observer and the robust preset's 12."""
    _same(_fly(True, 600, preset=preset), _fly(False, 600, preset=preset))


def test_a_hover_is_the_python_routes():
    """The hover scenario's reference (``Hover``: one held Reference, its sample_tables)."""
    calls: list = []
    fast = _fly(True, 1000, scenario="hover", calls=calls)
    _same(fast, _fly(False, 1000, scenario="hover"))
    assert sum(n for _, n in calls) > 700


def test_frames_the_loop_hands_back():
    """A step sent twice (a repeat: out of order), a byte of garbage before a step (discarded),
    a step split over two sends (a part of a frame held back): the Python route takes each,
    the flights stay equal."""

    def frames(k, data):
        if k == 200:
            return [data + data]
        if k == 300:
            return [b"\x00" + data]
        if k == 400:
            return [data[:7], data[7:]]
        return [data]

    calls: list = []
    fast = _fly(True, 800, frames=frames, calls=calls)
    _same(fast, _fly(False, 800, frames=frames))
    assert fast[2][5].out_of_order == 1
    assert sum(n for _, n in calls) > 500


@pytest.mark.parametrize("quiet_s", [0.0, 0.5])
def test_a_silence(quiet_s):
    """A step that comes 10 ms late (past the receive's 2 ms bound): the compiled call stops
    (NO_DATA) where the Python route's receive finds nothing; the server's loop takes over
    (``quiet_s`` 0), or the flow waits on in the compiled call (a pause shorter than
    ``quiet_s``); the flight goes on the same."""
    calls: list = []
    frames = (lambda k, data: [b"", data] if k == 500 else [data])
    fast = _fly(True, 700, frames=frames, calls=calls, quiet_s=quiet_s)
    _same(fast, _fly(False, 700, frames=frames))
    assert any(c == lockstep_loop.NO_DATA for c, _ in calls)
    assert sum(n for _, n in calls) > 690


def _gcs_watched(fm) -> None:
    """The GCS heartbeat's loss watched (1 s), the last heartbeat at 0.2013 s: it is lost at
    the step after 1.2013 s (not a telemetry tick's), and the failsafe leaves the
    trajectory."""
    fm.config = dataclasses.replace(fm.config, gcs_timeout_s=1.0)
    fm.gcs.last_heartbeat_s = 0.2013


def _land_timer(fm) -> None:
    """The landing timer's deadline at 0.7513 s (a failsafe's "hold, then land"; not at a
    telemetry tick's step)."""
    fm.land_timer.start(0.0, 0.7513)


def _land_alt(fm) -> None:
    """The land detector's altitude about the vehicle's (100.0-100.5 m above home in its first
    1.5 s): the vehicle below it, then above; slow enough (10 m/s) there for the detector to
    time a touchdown, which it detects after 0.4 s."""
    fm.config = dataclasses.replace(fm.config, land_alt_m=100.2, land_v_m_s=10.0, land_t_s=0.4)


@pytest.mark.parametrize("setup, mode, taken", [
    (_gcs_watched, Mode.HOLD, 1150), (_land_timer, Mode.LAND, 700), (_land_alt, Mode.HOLD, 0)])
def test_the_flight_logic_takes_its_steps(setup, mode, taken):
    """The steps where the flight logic acts (the GCS heartbeat's loss, the landing timer, the
    land detector: each then changes the mode) are the Python route's; the flights stay
    equal. Below the land detector's altitude every step is (it times the touchdown)."""
    calls: list = []
    fast = _fly(True, 1500, calls=calls, setup=setup)
    ref = _fly(False, 1500, setup=setup)
    _same(fast, ref)
    assert fast[2][13] == mode
    assert taken <= sum(n for _, n in calls) < taken + 100


class _UdpPort(_Port):
    """A ground-station link on a real UDP socket: what the server's look finds is read by
    ``poll`` (with the simulated time it was handled at)."""

    def __init__(self) -> None:
        super().__init__()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.got: list[tuple[float, bytes]] = []

    def fd(self) -> int:
        return self.sock.fileno()

    def poll(self, surface, t_s: float) -> None:
        while True:
            try:
                self.got.append((t_s, self.sock.recv(2048)))
            except BlockingIOError:
                return


def test_a_ground_station_message_is_found_by_the_calls_look():
    """A datagram on a ground-station link mid-flight: a compiled call's look at the links
    (every GCS_POLL_S of wall time, as the server's) finds it and stops (TICKED, the link
    ready), and the server reads it within a few steps of its arrival."""
    port = _UdpPort()
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    address = port.sock.getsockname()
    sent_at: list[float] = []

    def frames(k, data):
        if k == 400:
            sender.sendto(b"ping", address)
            sent_at.append(k * 1e-3)
        return [data]

    calls: list = []
    try:
        _fly(True, 800, frames=frames, calls=calls, port=port)
    finally:
        sender.close()
        port.sock.close()
    assert [d for _, d in port.got] == [b"ping"]
    assert -1e-9 < port.got[0][0] - sent_at[0] < 0.1  # within 100 steps (~2 ms of wall time)
    assert sum(n for _, n in calls) > 790
