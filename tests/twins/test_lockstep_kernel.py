"""The simulator's lockstep step in one compiled call (``sitl.lockstep.FusedStep``, what
``SimServer.run_lockstep`` runs over TCP) against its Python route (``SimServer(kernel=
"reference")``: ``SimWire.answer`` -> ``SimCore.step`` -> ``SimWire.step_frames``), bit for bit.

Each test serves a whole flight through ``SimServer.run_lockstep`` twice, once in each form, over
an in-memory TCP stream whose other end answers every HIL_SENSOR the way the autopilot process
does (``AutopilotCore.handle_bytes``, or a scheduled command), with the same damage done to the
same answers in both runs; it compares every byte the simulator sent, the state, command and
step of the core after every send, and the counters at the end (parser, clips, steps, the
latencies' count). The flights cover the 10 Hz GPS steps, spans of damaged, split, late,
doubled and clipped answers, a deployment latched, a landing and a lift-off (ground contact),
a link lost in the middle of the fused steps, and the worlds the kernel does not take (the
launch world, a Kaimal wind), which serve through the Python route in both forms."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from autopilot.control.gains import load_gains
from autopilot.navigation.flight_plan import load_flight_plan
from autopilot.vehicle import load_nominal_vehicle
from experiments.closed_loop import make_cores
from glmav.mav import hil
from glmav.mav.codec import StreamParser
from glmav.mav.links import LinkClosed
from glmav.mav.simlink import TcpSimStream
from sitl import lockstep_kernel
from sitl.lockstep import FusedStep, fused_why_not
from sitl.runtime import SimCore
from sitl.scenario import LoadsConfig, NoiseConfig, WindConfig, load_scenario
from sitl.server import SimServer
from sitl.vehicle import load_true_vehicle
from sitl.wire import SimWire


def _answer(time_usec: int, controls, seq: int = 0) -> bytes:
    return hil.encode_hil_actuator_controls(hil.hil_actuator_controls(time_usec, controls, True),
                                            seq, 1, 1)


def _sensor_time(parser: StreamParser, data: bytes) -> int:
    """The time of the HIL_SENSOR among the frames ``data`` carries."""
    for f in parser.feed(data):
        if f.msgid == hil.MSG_ID_HIL_SENSOR:
            return hil.decode_hil_sensor(f.payload).time_usec
    raise AssertionError("no HIL_SENSOR in the step's frames")


def _damage(i: int, reply: bytes, t: int) -> list[bytes]:
    """What the simulator receives for its ``i``-th send, whose answer is ``reply`` (to the
    time ``t``): the answer, or from send 1500 on a span of damaged ones, each followed by
    what makes the step go on (lockstep waits for a good answer)."""
    if not 1500 <= i < 1560:
        return [reply]
    case = i % 10
    bad = bytearray(reply)
    if case == 0:  # a checksum error, then the answer
        bad[-1] ^= 0xFF
        return [bytes(bad), reply]
    if case == 1:  # garbage before the answer, in one receive
        return [b"\x00\x13\xfe" + reply]
    if case == 2:  # the answer cut in two receives
        return [reply[:7], reply[7:]]
    if case == 3:  # a stale answer, then the answer
        return [_answer(t - 1000, (0.5, 0.5, 0.0, 0.0)), reply]
    if case == 4:  # two frames in one receive: a stale answer and the answer
        return [_answer(t - 1000, (0.5, 0.5, 0.0, 0.0)) + reply]
    if case == 5:  # the answer split after its header and then a second copy
        return [reply[:11], reply[11:] + reply]
    if case == 6:  # the answer with its channels out of range (clipped)
        return [_answer(t, (1.2, -0.1, 1.5, -3.0))]
    if case == 7:  # another message alone, then the answer
        return [hil.encode_sim_ended(3, 1), reply]
    if case == 8:  # the answer and the start of a frame that never ends (held back, then
        return [reply + b"\xfd\x21"]  # dropped in front of the next answer)
    return [reply]


class _Pipe:
    """The TCP stream under a ``TcpSimStream``: each send is answered by ``answer(data)``
    (a list of receives) through ``damage``; the simulator's sends and its core after each are
    recorded."""

    sock = None

    def __init__(self, core: SimCore, answer, damage=None):
        self.core, self.answer, self.damage = core, answer, damage
        self.parser = StreamParser()
        self.sent: list[bytes] = []
        self.states: list[tuple] = []
        self.pending: list[bytes] = []

    fused: FusedStep | None = None

    def state(self) -> tuple:
        """The simulator's state now: the core's, or while the fused steps hold it (steps
        not yet written back), the kernel's arrays."""
        f, c = self.fused, self.core
        if f is not None and f.I[lockstep_kernel.I_STEPS]:
            F, i = f.F, lockstep_kernel.F_U
            return (tuple(F[0:15].tolist()), tuple(F[i:i + 4].tolist()),
                    int(f.I[lockstep_kernel.I_K]), False)
        return (c.x, tuple(c.u), c.k, c.on_ground)

    def send(self, data) -> None:
        data = bytes(data)
        self.sent.append(data)
        self.states.append(self.state())
        t = _sensor_time(self.parser, data)
        reply = self.answer(data, t)
        got = [reply] if self.damage is None else self.damage(len(self.sent), reply, t)
        self.pending.extend(got)

    close_at: int | None = None  # the peer leaves when this many sends were made

    def recv_wait(self, timeout: float) -> bytes:
        if len(self.sent) == self.close_at:
            raise LinkClosed("peer closed the connection")
        return self.pending.pop(0) if self.pending else b""

    recv_spin = recv_wait

    def wait(self, timeout: float) -> bool:
        return bool(self.pending)


def _serve(core: SimCore, answer, kernel: str, seconds: float, damage=None,
           close_at: int | None = None):
    wire = SimWire(core.vehicle, core.home)
    sim = SimServer(core, wire, None, speed=0.0, duration_s=seconds, actuator_timeout_s=0.5,
                    on_timeout="wait", kernel=kernel)
    pipe = _Pipe(core, answer, damage)
    pipe.fused, pipe.close_at = sim.fused, close_at
    stream = TcpSimStream(pipe, "memory")
    if close_at is None:
        sim.run_lockstep(stream)
    else:
        with pytest.raises(LinkClosed):
            sim.run_lockstep(stream)
    c = stream.parser.counters
    summary = (core.x, tuple(core.u), core.k, core.on_ground, core.deploy, wire._seq,
               wire.actuator_clips, wire.bad_actuator_frames, wire.deploy,
               dataclasses.astuple(c), sim.lockstep_steps, sim.lockstep_timed,
               sim.latency.count, core.rng_meas.take(5), core.rng_sensors.take(5))
    return sim, pipe, summary


def _autopilot_flight(name: str, preset: str = "robust", **world):
    """A fresh (core, answer) of the scenario ``name`` (its world's fields ``world``
    replaced) flown by its autopilot."""
    sc, plan = dataclasses.replace(load_scenario(name), **world), load_flight_plan(name)
    core, ap = make_cores(sc, plan, load_gains(preset), load_true_vehicle(),
                          load_nominal_vehicle())
    parser = StreamParser()
    return core, lambda data, t: ap.handle_bytes(parser, data)[1]


def _assert_same(a, b) -> None:
    sim_a, pipe_a, sum_a = a
    sim_b, pipe_b, sum_b = b
    assert len(pipe_a.sent) == len(pipe_b.sent)
    for i, (x, y) in enumerate(zip(pipe_a.sent, pipe_b.sent, strict=True)):
        assert x == y, i
    for i, (x, y) in enumerate(zip(pipe_a.states, pipe_b.states, strict=True)):
        assert repr(x) == repr(y), i
    assert repr(sum_a) == repr(sum_b)


def test_a_flight_is_the_python_route_bit_for_bit():
    """scenario2 (Eq. 47 sine loads) flown by the robust autopilot for 3 s: GPS steps, and a
    span of damaged answers from send 1500 on."""
    fast = _serve(*_autopilot_flight("scenario2"), "auto", 3.0, _damage)
    ref = _serve(*_autopilot_flight("scenario2"), "reference", 3.0, _damage)
    assert fast[0].fused is not None and ref[0].fused is None
    _assert_same(fast, ref)
    assert fast[2][6] == 6  # the clipped answers, counted by both forms
    assert fast[0].fused.steps >= 2800  # the kernel took all but the GPS and damaged steps
    assert len(fast[1].sent) == 3001


_CONSTANT = {"loads": LoadsConfig("constant", (0.5, -0.2, 0.1), (1e-3, 0.0, -2e-3)),
             "wind": WindConfig("constant", speed_m_s=4.0, direction_rad=0.7, up_m_s=0.3),
             "noise": NoiseConfig(0.05, position_ref_ned_m=(0.0, 0.0, -100.0))}


def test_a_link_lost_mid_flight_leaves_the_core_where_the_python_route_does():
    """The autopilot leaves during the fused steps: the core, the wire and the parser are
    written back (the server then waits for the next autopilot and flies on from there)."""
    runs = [_serve(*_autopilot_flight("scenario2"), kernel, 2.0, close_at=1234)
            for kernel in ("auto", "reference")]
    _assert_same(*runs)
    assert runs[0][2][2] == 1233  # the core's step: the last answered one


@pytest.mark.parametrize("name,world", [("scenario1", {}), ("scenario3", {}), ("hover", {}),
                                        ("scenario2", _CONSTANT)],
                         ids=["scenario1", "scenario3", "hover", "constant loads and wind"])
def test_other_worlds_are_the_python_route(name, world):
    """No loads (scenario1, hover), measurement noise (scenario3), constant loads and wind."""
    fast = _serve(*_autopilot_flight(name, **world), "auto", 1.6, _damage)
    ref = _serve(*_autopilot_flight(name, **world), "reference", 1.6, _damage)
    assert fast[0].fused is not None
    _assert_same(fast, ref)


def _scheduled(core: SimCore, schedule):
    """An answer of the command ``schedule(t_s)`` (controls 0..4) to each step."""
    def answer(data, t):
        return _answer(t, schedule(t * 1e-6))
    return core, answer


def test_ground_contact_landing_lift_off_and_deployment():
    """The ground world: resting, throttle (lift-off at 0.1 s), rotors off at 0.2 s (a hop
    that lands at ~0.7 s), throttle again from 1.2 s; controls[4] asks for the deployment from
    0.9 s (latched: once by the Python route)."""
    def schedule(t):
        up = 0.9 if (0.1 <= t < 0.2 or t >= 1.2) else 0.0
        return (up, up, 0.01, -0.01, 1.0 if t >= 0.9 else 0.0)

    runs = [_serve(*_scheduled(SimCore(load_scenario("ground"), load_true_vehicle()), schedule),
                   kernel, 1.6) for kernel in ("auto", "reference")]
    _assert_same(*runs)
    grounded = [s[3] for s in runs[0][1].states]
    assert grounded[0] and not grounded[400] and grounded[800] and not grounded[1500]
    assert runs[0][2][4]  # the deployment latched


@pytest.mark.parametrize("name", ["launch", "scenario4"])
def test_worlds_the_kernel_does_not_take_serve_the_python_route(name):
    """The launch world (sitl.launch_sim's phases) and a Kaimal wind (scenario4)."""
    core, answer = _autopilot_flight(name)
    assert fused_why_not(core, SimWire(core.vehicle, core.home)) is not None
    fast = _serve(core, answer, "auto", 0.5)
    assert fast[0].fused is None
    core, answer = _autopilot_flight(name)
    _assert_same(fast, _serve(core, answer, "reference", 0.5))
    with pytest.raises(ValueError, match="kernel 'compiled'"):
        SimServer(core, SimWire(core.vehicle, core.home), None, speed=0.0, duration_s=1.0,
                  actuator_timeout_s=0.5, on_timeout="wait", kernel="compiled")


def test_advance_declines_what_it_does_not_take_and_leaves_the_core_as_it_was():
    """Straight calls: a good answer is one compiled step; a damaged one, a stale one and one
    that lands on the ground are declined with the core, wire and parser untouched."""
    core = SimCore(load_scenario("scenario2"), load_true_vehicle())
    wire = SimWire(core.vehicle, core.home)
    ref_core = SimCore(load_scenario("scenario2"), load_true_vehicle())
    ref_wire = SimWire(ref_core.vehicle, ref_core.home)
    for c, w in ((core, wire), (ref_core, ref_wire)):
        w.step_frames(c)
    fused = FusedStep(core, wire)
    parser, ref_parser = StreamParser(), StreamParser()
    fused.bind(parser)
    fused.load()
    good = _answer(core.time_usec, (0.6, 0.6, 0.0, 0.0))
    frames = fused.advance(good)
    assert fused.I[lockstep_kernel.I_STEPS] == 1
    ref_core.u = ref_wire.answer(ref_parser, good, ref_core.time_usec)[1]
    ref_core.step()
    assert frames == ref_wire.step_frames(ref_core)
    fused.commit()
    assert repr((core.x, core.u, core.k)) == repr((ref_core.x, ref_core.u, ref_core.k))
    before = (core.x, core.u, core.k, wire._seq, dataclasses.astuple(parser.counters))
    fused.load()
    bad = bytearray(_answer(core.time_usec, (0.6, 0.6, 0.0, 0.0)))
    bad[-2] ^= 1
    for data in (bytes(bad), _answer(core.time_usec - 1000, (0.6, 0.6, 0.0, 0.0))):
        assert fused.advance(data) is None
        assert (core.x, core.u, core.k, wire._seq,
                dataclasses.astuple(parser.counters)) == before
    x = list(core.x)
    x[2] = -1e-6  # just above the ground, falling: the step ends on it
    x[5] = 1.0
    core.x = tuple(x)
    fused.load()
    assert fused.advance(_answer(core.time_usec, (0.0, 0.0, 0.0, 0.0))) is None
    assert core.x == tuple(x) and core.k == before[2]
    assert np.all(fused.I[lockstep_kernel.I_CLIPS:lockstep_kernel.I_DESC] == 0)
