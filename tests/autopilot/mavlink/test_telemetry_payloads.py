"""The telemetry frames the GcsSurface builds from payloads (telemetry's ``*_payloads``, issue
16) against the route they replace: the pymavlink message of the stream's encoder packed by
pymavlink (its own ``pack``) with the same sequence numbers. Over random snapshots (NaN, inf,
huge and boundary values), and over a closed-loop flight, where a surface that frames through
the messages must send exactly the same bytes."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.control.allocation import Saturation
from autopilot.control.controller import ControllerOutput
from autopilot.mavlink.telemetry import Snapshot
from glmav.signals import ActuatorCommand, Measurement, Reference
from tests.gcs_surface import M, make

STATE_STREAMS = (M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
                 M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                 M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
                 M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT)

NUM = st.one_of(st.floats(-1e4, 1e4), st.floats(width=32),
                st.sampled_from([0.0, -0.0, math.nan, math.inf, -math.inf, 3.5e38, 1e300]))
V3 = st.tuples(NUM, NUM, NUM)


def _outcome(fn):
    try:
        return fn()
    except (ValueError, OverflowError, TypeError) as exc:  # struct.error is a ValueError
        return f"{type(exc).__name__}: {exc}"


def _reference_frames(twin, mid, snap):
    """The frames of the stream's messages (GcsSurface._encode_state) packed in turn by
    ``twin.pack``, each also pymavlink's own pack of the message with that sequence number."""
    msgs = twin._encode_state(mid, snap)
    if msgs is None:
        return None
    mav = M.MAVLink(None, srcSystem=twin.sysid, srcComponent=twin.compid)
    out = []
    for m in msgs:
        mav.seq = twin.mav.seq
        frame = twin.pack(m)
        assert frame == bytes(m.pack(mav))
        out.append(frame)
    return out


@st.composite
def snapshots(draw):
    t = draw(st.one_of(st.floats(0.0, 5e6), st.sampled_from([0.0, 4294967.2955, 1e7])))
    meas = draw(st.one_of(st.none(), st.builds(Measurement, st.just(t), V3, V3, V3, V3)))
    ref = draw(st.one_of(st.none(), st.builds(
        Reference, st.tuples(V3, V3, V3, V3, V3), st.tuples(NUM, NUM, NUM))))
    cmd = draw(st.builds(ActuatorCommand, NUM, NUM, NUM, NUM))
    out = draw(st.one_of(st.none(), st.builds(
        ControllerOutput, st.just(cmd), NUM, NUM, V3, V3, V3, NUM, V3, V3, V3, NUM,
        st.builds(Saturation, *[st.booleans()] * len(Saturation._fields)), st.booleans())))
    return Snapshot(t, meas, ref, out, cmd, True, None, 0)


SURFACE, TWIN = make()[0], make()[0]
TWIN._payloads = {}  # every stream through the messages


@settings(max_examples=400, deadline=None)
@given(snapshots(), st.integers(0, 255))
def test_state_stream_frames_are_the_messages_packed(snap, seq):
    for mid in STATE_STREAMS:
        SURFACE.mav.seq = TWIN.mav.seq = seq
        want = _outcome(lambda mid=mid: _reference_frames(TWIN, mid, snap))
        got = _outcome(lambda mid=mid: SURFACE._encode(mid, snap, snap.t_s))
        assert got == want, M.mavlink_map[mid].msgname
        assert SURFACE.mav.seq == TWIN.mav.seq  # the counter advanced frame by frame


def test_a_frame_that_cannot_be_packed_stops_the_stream_where_the_messages_do():
    """NAMED_VALUE_FLOAT: the fourth value overflows a float32 (struct raises): the frames
    before it have taken their sequence numbers, as they do when the messages are packed in
    turn, so the tick's error STATUSTEXT carries the same number."""
    surface, _ = make()
    zero3 = (0.0, 0.0, 0.0)
    out = ControllerOutput(ActuatorCommand(0, 0, 0, 0), 1.0, 0.0, zero3, zero3, (0.0, 1e39, 0.0),
                           0.0, zero3, zero3, zero3, 0.0, Saturation(*[False] * 4), False)
    snap = Snapshot(1.0, None, None, out, out.command, True, None, 0)
    twin, _ = make()
    twin._payloads = {}
    surface.mav.seq = twin.mav.seq = 10
    assert _outcome(lambda: _reference_frames(twin, M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT, snap)
                    ).startswith("OverflowError")
    assert _outcome(lambda: surface._encode(M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT, snap, 1.0)
                    ).startswith("OverflowError")
    assert twin.mav.seq == 13
    assert surface.mav.seq == 13  # TZ, SAT, RPX went out


def test_a_signed_surface_packs_the_messages():
    surface, _ = make()
    assert surface._payloads  # unsigned: the payload route
    signed, _ = make(signing=_signing())
    snap = Snapshot(2.0, Measurement(2.0, (1.0, 2.0, -3.0), (0.1, 0.2, 0.3), (0.1, 0.2, 0.3),
                                     (0.0, 0.0, 0.0)), None, None,
                    ActuatorCommand(1.0, 2.0, 0.0, 0.0), True, None, 0)
    frames = signed._encode(M.MAVLINK_MSG_ID_ATTITUDE, snap, 2.0)
    assert frames[0][2] & 0x01  # signed: pymavlink's own pack


def _signing():
    from autopilot.mavlink.surface import SigningConfig

    return SigningConfig(bytes(range(32)), timestamp0=1)


def test_closed_loop_telemetry_is_the_message_route():
    """A flight of scenario2 (the GCS links of the server): every tick's frames from a surface
    on the payload route equal those of one whose state streams go through the messages."""
    from autopilot.control.gains import load_gains
    from autopilot.mavlink.params import ParamSet
    from autopilot.mavlink.surface import GcsSurface
    from autopilot.navigation.flight_plan import load_flight_plan
    from experiments.closed_loop import make_cores
    from glmav.params import load_vehicle
    from sitl.scenario import load_scenario

    sc, plan = load_scenario("scenario2"), load_flight_plan("scenario2")
    sim, ap = make_cores(sc, plan, load_gains("robust"), load_vehicle(),
                         load_vehicle(nominal=True))
    fm = ap.flight
    params = ParamSet(load_gains("robust"), fm.config, load_vehicle(nominal=True))
    fast, slow = (GcsSurface(fm, params, ap.home, sysid=1, compid=1) for _ in range(2))
    slow._payloads = {}  # every stream through _encode_state and self.pack
    n_frames = 0
    for k in range(1500):
        m = sim.measurement()
        sim.u = ap.control(m)
        ap.meas = m
        sim.step()
        if k % 5 == 0:
            snap = Snapshot.from_core(ap, m.t_s)
            got, want = fast.tick(m.t_s, snap), slow.tick(m.t_s, snap)
            assert got == want
            n_frames += len(got)
    assert n_frames > 500
    assert fast.counters["internal_errors"] == slow.counters["internal_errors"] == 0
