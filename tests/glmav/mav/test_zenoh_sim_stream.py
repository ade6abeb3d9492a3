"""The zenoh sim link's receive against the reference route, over real zenoh sessions on
loopback: ``ZenohSimStream.recv_step`` (each sample through ``AutopilotCore.handle_bytes``, the
compiled scan and decode) against ``handle(recv_frames())``, and ``recv_answer`` (each sample
through ``SimWire.answer``) against ``actuator_command(recv_frames())``. Two receivers of the same
key, in their own sessions, get the same samples, one through each route; damaged samples are
mixed in (a flipped bit, garbage before the frames, a cut frame at the end, a false start whose
length runs past the sample, a step split across two samples, a signed frame and a foreign
message after). The answers, the measurement, the
counters and the parsers are equal, sample for sample."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from autopilot.control.gains import load_gains
from autopilot.navigation.flight_plan import load_flight_plan
from autopilot.vehicle import load_nominal_vehicle
from experiments.closed_loop import make_cores
from glmav.mav import zenoh_link as zl
from glmav.mav.codec import StreamParser, encode_frame
from glmav.mav.simlink import ZenohSimStream
from glmav.mav.zenoh_config import ZenohOptions
from sitl.scenario import load_scenario
from sitl.vehicle import load_true_vehicle
from sitl.wire import SimWire
from tests.procs import free_port

TIMEOUT = 10.0  # s, bound of every wait in this file
SYSID = 7
FALSE_START = bytes([0xFD, 254, 0, 0, 0, 1, 1, 110, 0, 0])  # a v2 header, no payload after it


def _damage(data: bytes, k: int, rng) -> list[bytes]:
    """The samples that carry step ``k``'s frames (most steps: one sample, as sent)."""
    kind = k % 13
    if kind == 3:  # a flipped bit somewhere
        b = bytearray(data)
        b[int(rng.integers(len(b)))] ^= 1 << int(rng.integers(8))
        return [bytes(b)]
    if kind == 5:  # split across two samples (each parsed on its own)
        cut = int(rng.integers(1, len(data)))
        return [data[:cut], data[cut:]]
    if kind == 7:  # garbage before
        return [bytes(rng.integers(0, 256, 17).astype(np.uint8)) + data]
    if kind == 9:  # a cut frame at the end: flush() finds nothing behind it
        return [data + data[:7]]
    if kind == 10:  # a false start (FILE_TRANSFER_PROTOCOL's header, 254 bytes) that runs past
        return [FALSE_START + data]  # the sample: the frames behind it come out of flush()
    if kind == 11:  # a signed frame and a foreign message after
        hb = encode_frame(0, bytes(9), 1)
        signed = hb[:2] + b"\x01" + hb[3:] + bytes(13)
        return [data + signed + encode_frame(30, bytes(28), 2)]
    return [data]


def _pair(sender_role: str):
    """A sender and two receivers of its key, each in its own session: (sender, receivers,
    the samples each receiver has taken so far: the probes)."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    send_opts = ZenohOptions(listen=(ep,), session="send")
    recv_opts = [ZenohOptions(connect=(ep,), session=f"recv{i}") for i in range(2)]
    if sender_role == "sitl":
        sender = zl.sitl_sim_link(send_opts, SYSID)
        receivers = [zl.autopilot_sim_link(o, SYSID) for o in recv_opts]
    else:
        sender = zl.autopilot_sim_link(send_opts, SYSID)
        receivers = [zl.sitl_sim_link(o, SYSID) for o in recv_opts]
    sender.open()
    for r in receivers:
        r.open()
    end = time.monotonic() + TIMEOUT
    ready = set()
    while len(ready) < 2:  # declarations take a moment to propagate
        assert time.monotonic() < end, "the receivers never heard the sender"
        sender.send(b"probe")
        ready |= {i for i, r in enumerate(receivers) if r.wait(0.02)}
    time.sleep(0.2)  # the probes still in flight
    for r in receivers:
        r.recv_payloads()
    return sender, receivers, [r.stats.samples_received for r in receivers]


def _collect(link, target: int, take) -> list:
    """``take()`` each time ``link`` has samples, until it has taken ``target`` in all."""
    out = []
    end = time.monotonic() + TIMEOUT
    while link.stats.samples_received < target:
        assert time.monotonic() < end, "samples lost on loopback"
        if link.wait(0.05):
            out.append(take())
    return out


def _cores():
    sc, plan, gains = load_scenario("hover"), load_flight_plan("hover"), load_gains("robust")
    vt, vn = load_true_vehicle(), load_nominal_vehicle()
    (sa, aa), (_, ab) = make_cores(sc, plan, gains, vt, vn), make_cores(sc, plan, gains, vt, vn)
    assert aa._receive is not None  # the compiled receive is there to be compared
    return sa, aa, ab, SimWire(vt, sa.home, sysid=SYSID), vt


def test_recv_step_is_handle_of_recv_frames():
    sim, fast, ref, wire, _ = _cores()
    sender, (la, lb), (base_a, base_b) = _pair("sitl")
    sa, sb = ZenohSimStream(la, "a"), ZenohSimStream(lb, "b")
    rng = np.random.default_rng(3)
    sent = 0
    try:
        for batch in range(12):
            for k in range(batch * 25, batch * 25 + 25):
                for sample in _damage(wire.step_frames(sim), k, rng):
                    sender.send(sample)
                    sent += 1
                sim.step()
            got = _collect(la, base_a + sent, lambda: sa.recv_step(fast))
            frames = [f for fs in _collect(lb, base_b + sent, sb.recv_frames) for f in fs]
            assert sum(n for n, _ in got) == len(frames), batch
            assert b"".join(r for _, r in got) == ref.handle(frames), batch
            assert fast.meas == ref.meas and fast.counters() == ref.counters(), batch
            assert dataclasses.astuple(sa.parser.counters) == \
                dataclasses.astuple(sb.parser.counters)
            assert sa.parser.buffered == sb.parser.buffered == 0
        assert sa.parser.counters.bytes_discarded > 0  # the damage reached the parsers
        assert fast.meas is not None
    finally:
        for link in (sender, la, lb):
            link.close()


def test_recv_answer_is_actuator_command_of_recv_frames():
    sim, ap, _, wire, vt = _cores()
    sender, (la, lb), (base_a, base_b) = _pair("autopilot")
    wa = SimWire(vt, sim.home, sysid=SYSID, kernel="compiled")
    wb = SimWire(vt, sim.home, sysid=SYSID, kernel="reference")
    sa, sb = ZenohSimStream(la, "a"), ZenohSimStream(lb, "b")
    rng = np.random.default_rng(5)
    sent = 0
    answered = 0
    try:
        pa = StreamParser()
        for k in range(200):
            want = sim.time_usec
            reply = ap.handle(pa.feed(wire.step_frames(sim)))
            for sample in _damage(reply, k, rng):
                sender.send(sample)
                sent += 1
            cmds = _collect(la, base_a + sent, lambda w=want: sa.recv_answer(wa, w)[1])
            got = next((c for c in reversed(cmds) if c is not None), None)
            frames = [f for fs in _collect(lb, base_b + sent, sb.recv_frames) for f in fs]
            expected = wb.actuator_command(frames, want)
            assert got == expected, k
            answered += expected is not None
            assert (wa.actuator_clips, wa.deploy, wa.bad_actuator_frames) == \
                (wb.actuator_clips, wb.deploy, wb.bad_actuator_frames)
            assert dataclasses.astuple(sa.parser.counters) == \
                dataclasses.astuple(sb.parser.counters)
            if expected is not None:
                sim.u = expected
            sim.step()
        assert answered > 150  # most steps were answered, through both routes alike
        assert sa.parser.counters.bytes_discarded > 0
    finally:
        for link in (sender, la, lb):
            link.close()
