"""The telemetry's state streams framed by one compiled call (autopilot.mavlink.telemetry_kernel,
what an unsigned GcsSurface's tick runs) against the payload route it replaces (each stream's
``telemetry.*_payloads`` framed by FrameEncoder, itself held to pymavlink's pack by
tests/autopilot/mavlink/test_telemetry_payloads.py): the same frames, sequence numbers and
errors over drawn snapshots and runs of streams, and a flight's whole telemetry byte stream the
same bit for bit as the one recorded before the compiled encoder existed."""

from __future__ import annotations

import hashlib

from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.mavlink import telemetry_kernel as tk
from autopilot.mavlink.telemetry import DEFAULT_RATES_HZ
from tests.autopilot.mavlink.test_telemetry_payloads import _outcome, snapshots
from tests.gcs_surface import make

DUE_ORDER = tuple(DEFAULT_RATES_HZ)  # the order Streams.due yields the streams in


def _surfaces():
    fast, _ = make()
    slow, _ = make()
    fast.__init__(fast.fm, fast.params, fast.home, kernel="compiled")
    slow.__init__(slow.fm, slow.params, slow.home, kernel="reference")
    return fast, slow


FAST, SLOW = _surfaces()


def test_the_kernels_streams_are_in_the_order_the_streams_are_due():
    assert tuple(m for m in DUE_ORDER if m in tk.BIT) == tk.STREAMS
    assert FAST._tk is tk and SLOW._tk is None


@settings(max_examples=400, deadline=None)
@given(snapshots(), st.integers(0, 255), st.lists(st.sampled_from(DUE_ORDER), unique=True),
       st.booleans())
def test_a_ticks_due_streams_are_the_payload_route(snap, seq, due, sorted_due):
    """Any due list (in the tick's order, or shuffled: each run of state streams in the
    kernel's order is one call, anything else splits it): the frames, the error, the counter."""
    if sorted_due:
        due = [m for m in DUE_ORDER if m in due]
    FAST.mav.seq = SLOW.mav.seq = seq
    got = _outcome(lambda: FAST._encode_due(due, snap, snap.t_s))
    want = _outcome(lambda: [f for mid in due for f in SLOW._encode(mid, snap, snap.t_s) or []])
    assert got == want
    assert FAST.mav.seq == SLOW.mav.seq


def test_a_value_beyond_float32_raises_where_the_payload_route_does():
    """ATTITUDE's roll at 1e39: struct raises at ATTITUDE (HEARTBEAT went out before), so the
    tick's error STATUSTEXT takes the same sequence number either way."""
    from autopilot.mavlink.telemetry import Snapshot
    from glmav.signals import ActuatorCommand, Measurement

    m = Measurement(1.0, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0), (1e39, 0.0, 0.0), (0.0, 0.0, 0.0))
    snap = Snapshot(1.0, m, None, None, ActuatorCommand(1.0, 1.0, 0.0, 0.0), True, None, 0)
    fast, slow = _surfaces()
    fast.mav.seq = slow.mav.seq = 7
    assert fast.tick(1.0, snap) == slow.tick(1.0, snap)
    assert fast.mav.seq == slow.mav.seq
    assert fast.counters["internal_errors"] == slow.counters["internal_errors"] == 1


def flight_telemetry(seconds: float, kernel: str | None = None) -> tuple[bytes, int]:
    """scenario2 / robust over the sim-link frames, the ground-station links ticked after
    every step as the server ticks them: every datagram sent, joined, and their count."""
    from autopilot.control.gains import load_gains
    from autopilot.mavlink.links import GcsLinks
    from autopilot.mavlink.params import ParamSet
    from autopilot.mavlink.surface import GcsSurface
    from autopilot.navigation.flight_plan import load_flight_plan
    from autopilot.vehicle import load_nominal_vehicle
    from experiments.closed_loop import make_cores
    from glmav.mav.codec import StreamParser
    from sitl.scenario import load_scenario
    from sitl.vehicle import load_true_vehicle
    from sitl.wire import SimWire

    sc, plan, gains = load_scenario("scenario2"), load_flight_plan("scenario2"), load_gains(
        "robust")
    vt, vn = load_true_vehicle(), load_nominal_vehicle()
    sim, ap = make_cores(sc, plan, gains, vt, vn)
    params = ParamSet(gains, ap.flight.config, vn)
    extra = {} if kernel is None else {"kernel": kernel}
    surface = GcsSurface(ap.flight, params, ap.home, sysid=ap.sysid, compid=ap.compid, **extra)
    sent: list[bytes] = []

    class Port:
        def send(self, data: bytes) -> None:
            sent.append(data)

    links = GcsLinks(surface, ap, ports=[Port()])
    wire = SimWire(vt, sim.home)
    to_ap, to_sim = StreamParser(), StreamParser()
    for _ in range(int(round(seconds * 1000))):
        reply = ap.handle_bytes(to_ap, wire.step_frames(sim))[1]
        links.tick_sim(ap)
        cmd = wire.answer(to_sim, reply)[1]
        if cmd is not None:
            sim.u = cmd
        sim.step()
    return b"".join(sent), len(sent)


# recorded with the tree before the compiled encoder (every frame through the payload route):
# 4 s of scenario2, the datagrams' bytes joined
GOLDEN_4S = ("4b57d8c9dee87b72aba8a0062e97c2f0daad0f7c621bf0ef3b7668811ccd58de", 280, 63147)


def test_a_flights_telemetry_byte_stream_is_the_recorded_one():
    data, n = flight_telemetry(4.0)
    assert (hashlib.sha256(data).hexdigest(), n, len(data)) == GOLDEN_4S
    ref, n_ref = flight_telemetry(4.0, "reference")
    assert (ref, n_ref) == (data, n)
