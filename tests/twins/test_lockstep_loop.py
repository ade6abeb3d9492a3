"""The simulator's lockstep steps over TCP many a compiled call (``sitl.lockstep_loop.serve``,
through ``SimServer._run_fused``) against the loop with Python around every step
(``SimServer.compiled_loop = False``: ``TcpStream.recv_wait`` -> ``FusedStep.advance`` ->
``TcpStream.send``), bit for bit.

Each test serves a flight through ``SimServer.run_lockstep`` over a real loopback TCP connection,
the other end a thread that answers what it receives the way the autopilot process does
(``AutopilotCore.handle_bytes``), in both forms; it compares every byte the simulator sent, the
core, wire and parser counters at the end, the lockstep step counts and the number of latencies
taken. Cases: a flight (its 10 Hz GPS steps and noise windows stop the compiled calls: the
Python route takes those steps), answers cut in two sends and sent twice (declined, the Python
route), a peer that leaves mid-flight (LinkClosed, the core where the Python loop leaves it),
a silence longer than the receive's bound (a stall, then the flight goes on), a paced flight
(``--speed``: the pacer's sleeps)."""

from __future__ import annotations

import dataclasses
import threading
import time

import pytest

from autopilot.control.gains import load_gains
from autopilot.navigation.flight_plan import load_flight_plan
from autopilot.vehicle import load_nominal_vehicle
from experiments.closed_loop import make_cores
from glmav.mav.codec import StreamParser
from glmav.mav.links import LinkClosed, TcpStream
from glmav.mav.simlink import TcpSimStream
from sitl import lockstep_loop
from sitl.lockstep import SocketSteps
from sitl.pacer import PACE_LEAD_S
from sitl.scenario import load_scenario
from sitl.server import SimServer
from sitl.vehicle import load_true_vehicle
from sitl.wire import SimWire
from tests.loopback import tcp_pair

pytestmark = pytest.mark.skipif(not lockstep_loop.AVAILABLE,
                                reason="the compiled socket loop needs Linux's C library")


class _Peer(threading.Thread):
    """The autopilot's end: every byte received kept; each receive handed to ``answer``,
    whose reply is sent in the pieces ``split(i, reply)`` gives (``i``: the receive's count);
    leaves (closes) after ``leave_at`` receives; sleeps ``pause_s`` before answering receive
    ``pause_at``."""

    def __init__(self, sock, answer, split=None, leave_at=None, pause_at=None, pause_s=0.0):
        super().__init__(daemon=True)
        self.sock, self.answer, self.split = sock, answer, split
        self.leave_at, self.pause_at, self.pause_s = leave_at, pause_at, pause_s
        self.got: list[bytes] = []

    def run(self) -> None:
        i = 0
        try:
            while True:
                data = self.sock.recv(65536)
                if not data:
                    return
                self.got.append(data)
                i += 1
                if i == self.leave_at:
                    return
                reply = self.answer(data)
                if i == self.pause_at:
                    time.sleep(self.pause_s)
                for part in (self.split(i, reply) if self.split else [reply]):
                    if part:
                        self.sock.sendall(part)
                        if self.split:
                            time.sleep(0.0005)  # the pieces apart, mostly
        except OSError:
            return
        finally:
            self.sock.close()


def _serve(compiled: bool, seconds: float, speed: float = 0.0, **peer):
    sc, plan = load_scenario("scenario2"), load_flight_plan("scenario2")
    core, ap = make_cores(sc, plan, load_gains("robust"), load_true_vehicle(),
                          load_nominal_vehicle())
    wire = SimWire(core.vehicle, core.home)
    sim = SimServer(core, wire, None, speed=speed, duration_s=seconds, actuator_timeout_s=0.05,
                    on_timeout="wait")
    assert sim.fused is not None
    sim.compiled_loop = compiled
    a, b = tcp_pair()
    parser = StreamParser()
    peer = _Peer(b, lambda data: ap.handle_bytes(parser, data)[1], **peer)
    peer.start()
    stream = TcpSimStream(TcpStream(a), "socketpair")
    closed = None
    try:
        sim.run_lockstep(stream)
    except LinkClosed as exc:
        closed = str(exc)
    finally:
        a.close()
        peer.join(5.0)
    c = stream.parser.counters
    summary = (core.x, tuple(core.u), core.k, core.on_ground, wire._seq, wire.actuator_clips,
               wire.bad_actuator_frames, dataclasses.astuple(c), sim.lockstep_steps,
               sim.lockstep_timed, sim.latency.count, sim.fused.steps, closed,
               core.rng_meas.take(3), core.rng_sensors.take(3))
    return b"".join(peer.got), summary, sim


FUSED_STEPS = 11  # the summary's sim.fused.steps


def _same(fast, ref, skip: tuple[int, ...] = ()) -> None:
    """The same bytes sent and the same summary, but for the fields of ``skip``."""
    assert len(fast[0]) == len(ref[0])
    assert fast[0] == ref[0]
    keep = [i for i in range(len(fast[1])) if i not in skip]
    assert repr([fast[1][i] for i in keep]) == repr([ref[1][i] for i in keep])


@pytest.fixture
def calls(monkeypatch):
    """(code, steps) of every compiled call the tests' first (compiled) flight makes."""
    out = []
    real = SocketSteps.run

    def run(self, *args):
        code = real(self, *args)
        out.append((code, int(self.S[lockstep_loop.S_STEPS])))
        return code

    monkeypatch.setattr(SocketSteps, "run", run)
    return out


def test_a_flight_is_the_python_loop_bit_for_bit(calls):
    fast = _serve(True, 1.5)
    n = len(calls)
    ref = _serve(False, 1.5)
    assert len(calls) == n  # the reference made none
    _same(fast, ref)
    assert fast[1][8] == 1500 and fast[1][12] is None
    # the compiled calls took the fused steps, stopped at the GPS steps (STEPPED) and the end
    assert sum(k for _, k in calls) >= 1400
    codes = {c for c, _ in calls}
    assert lockstep_loop.STEPPED in codes
    assert codes <= {lockstep_loop.STEPPED, lockstep_loop.DONE, lockstep_loop.FULL}


def _cut(i: int, reply: bytes) -> list[bytes]:
    """From receive 300 on, every 7th answer cut in two sends, every 11th sent twice."""
    if i >= 300 and i % 7 == 0:
        return [reply[:9], reply[9:]]
    if i >= 300 and i % 11 == 0:
        return [reply + reply]
    return [reply]


def test_cut_and_doubled_answers_take_the_python_route_as_before(calls):
    fast = _serve(True, 0.8, split=_cut)
    ref = _serve(False, 0.8, split=_cut)
    # which steps the fused step takes (rather than the Python route's step for an answer that
    # came in pieces) depends on whether the pieces came in one receive or two, which is the
    # scheduler's: under load they merge. The flight's bits do not depend on it.
    _same(fast, ref, skip=(FUSED_STEPS,))
    assert fast[1][8] == 800
    assert any(c == lockstep_loop.DECLINED for c, _ in calls)


def test_a_peer_that_leaves_mid_flight_leaves_the_core_where_the_python_loop_does(calls):
    fast = _serve(True, 2.0, leave_at=1234)
    ref = _serve(False, 2.0, leave_at=1234)
    _same(fast, ref)
    assert fast[1][12] == "peer closed the connection"
    assert fast[1][2] == 1233
    assert calls[-1][0] == lockstep_loop.CLOSED


def test_a_silence_past_the_receive_bound_is_a_stall_and_the_flight_goes_on(calls):
    fast = _serve(True, 0.6, pause_at=250, pause_s=0.12)
    ref = _serve(False, 0.6, pause_at=250, pause_s=0.12)
    _same(fast, ref)
    assert fast[2].stalls == ref[2].stalls == 1
    assert any(c == lockstep_loop.NO_DATA for c, _ in calls)


def test_a_paced_flight_sleeps_where_the_python_loop_does(calls):
    """--speed 4: the compiled calls stop at each step that leads the wall clock by more than
    the pacer's lead (PACE), whose frames go after the pacer's sleep."""
    t0 = time.perf_counter()
    fast = _serve(True, 0.6, speed=4.0)
    wall = time.perf_counter() - t0
    ref = _serve(False, 0.6, speed=4.0)
    _same(fast, ref)
    assert any(c == lockstep_loop.PACE for c, _ in calls)
    assert wall >= 0.6 / 4.0 - PACE_LEAD_S  # paced: no faster than 4x real time (its lead)


def test_the_loop_is_compiled_before_the_first_step():
    """FusedStep loads the loop with the argument types a flight calls it with: a flight adds
    no compiled signature (no lockstep step waits for numba)."""
    from sitl.lockstep import load_kernel

    load_kernel()
    n = len(lockstep_loop.serve.signatures)
    assert n >= 1
    _serve(True, 0.3)
    assert len(lockstep_loop.serve.signatures) == n
