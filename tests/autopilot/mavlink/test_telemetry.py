"""GcsSurface telemetry: heartbeat fields, custom_mode, SYS_STATUS bits, AUTOPILOT_VERSION,
stream rates and intervals, the review contract (ACTUATOR_OUTPUT_STATUS, targets), TIMESYNC."""

from __future__ import annotations

import math

import pytest
from numpy.testing import assert_allclose

from autopilot.commander.modes import Mode
from autopilot.mavlink.commands import mode_from_custom, px4_custom_mode
from autopilot.mavlink.telemetry import DEFAULT_RATES_HZ, Snapshot
from autopilot.navigation.reference import Hover
from glmav.signals import ActuatorCommand, Reference
from tests.gcs_surface import Link, M, command, fly, make, meas, of_type, step

STOPPED = ActuatorCommand(0.0, 0.0, 0.0, 0.0)


def tick(surface, fm, t, m=None, ref=None, cmd=STOPPED, out=None):
    snap = Snapshot(t, m, ref, out, cmd, fm.armed(), fm.mode, int(fm.landed))
    return Link.decode(surface.tick(t, snap))


@pytest.mark.parametrize("mode, main, sub", [(Mode.HOLD, 4, 3), (Mode.TAKEOFF, 4, 2),
                                             (Mode.LAND, 4, 6), (Mode.MISSION, 4, 4),
                                             (Mode.OFFBOARD, 6, 0), (Mode.TRAJECTORY, 4, 8)])
def test_custom_mode_encoding(mode, main, sub):
    cm = px4_custom_mode(mode)
    assert cm == main * 65536 + sub * 16777216 and mode_from_custom(cm) == mode


def test_heartbeat_fields_disarmed_and_armed():
    s, fm = make()
    step(fm, meas(0.0))
    hb = of_type(tick(s, fm, 0.0, meas(0.0)), "HEARTBEAT")[0]
    assert (hb.type, hb.autopilot) == (M.MAV_TYPE_COAXIAL, M.MAV_AUTOPILOT_PX4)
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert mode_from_custom(hb.custom_mode) == Mode.HOLD
    assert hb.system_status == M.MAV_STATE_STANDBY and hb.get_srcSystem() == 1
    fm.arm(0.0)
    hb = of_type(tick(s, fm, 1.0, meas(1.0)), "HEARTBEAT")[0]
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and hb.system_status == M.MAV_STATE_ACTIVE


def test_sys_status_prearm_bit():
    s, fm = make()
    st = of_type(tick(s, fm, 0.0), "SYS_STATUS")[0]
    bit = M.MAV_SYS_STATUS_PREARM_CHECK
    assert st.onboard_control_sensors_present & bit and not st.onboard_control_sensors_health & bit
    step(fm, meas(1.0))
    st = of_type(tick(s, fm, 1.0, meas(1.0)), "SYS_STATUS")[0]
    assert st.onboard_control_sensors_health & bit


@pytest.mark.parametrize("cmd, params", [(M.MAV_CMD_REQUEST_MESSAGE, (148,)),
                                         (M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, (1,))])
def test_autopilot_version(cmd, params):
    s, fm = make()
    result, msgs = command(Link(), s, cmd, *params)
    av = of_type(msgs, "AUTOPILOT_VERSION")
    assert result == M.MAV_RESULT_ACCEPTED and len(av) == 1
    caps = av[0].capabilities
    for bit in (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT, M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
                M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT, M.MAV_PROTOCOL_CAPABILITY_MAVLINK2,
                M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED):
        assert caps & bit


def airborne_surface():
    s, fm = make(trajectory=Hover((1.0, 2.0, -10.0), 0.5), airborne=True)
    return s, fm


def run(s, fm, t1, dt=0.001):
    """1 kHz ticks with a constant state; messages by type."""
    out = []
    ref = Reference.hold((1.0, 2.0, -10.0), 0.5)
    cmd = ActuatorCommand(225.8, 238.2, 0.01, -0.02)
    for k in range(int(round(t1 / dt))):
        t = k * dt
        m = meas(t, (1.0, 2.0, -10.0), (0.1, 0.0, -0.2), 0.5)
        out += tick(s, fm, t, m, ref, cmd)
    return out


def test_default_stream_rates_over_one_second():
    s, fm = airborne_surface()
    msgs = run(s, fm, 1.0)
    for mid, hz in DEFAULT_RATES_HZ.items():
        name = M.mavlink_map[mid].msgname
        if name in ("NAMED_VALUE_FLOAT", "MISSION_CURRENT"):
            continue  # no controller output here; MISSION_CURRENT also sent on change
        n = len(of_type(msgs, name)) / (3 if name == "NAMED_VALUE_INT" else 1)
        assert n == max(1, round(hz)), name


def test_review_contract_values():
    s, fm = airborne_surface()
    msgs = run(s, fm, 0.1)
    act = of_type(msgs, "ACTUATOR_OUTPUT_STATUS")[-1]
    assert act.active == 4
    assert_allclose(act.actuator[:4], (225.8, 238.2, 0.01, -0.02), rtol=1e-6)
    tgt = of_type(msgs, "POSITION_TARGET_LOCAL_NED")[-1]
    assert_allclose((tgt.x, tgt.y, tgt.z, tgt.yaw), (1.0, 2.0, -10.0, 0.5), rtol=1e-6)
    lp = of_type(msgs, "LOCAL_POSITION_NED")[-1]
    assert_allclose((lp.x, lp.y, lp.z, lp.vx, lp.vz), (1.0, 2.0, -10.0, 0.1, -0.2), rtol=1e-6)
    gp = of_type(msgs, "GLOBAL_POSITION_INT")[-1]
    assert gp.relative_alt == 10000 and gp.alt == 498000 and gp.vx == 10 and gp.vz == -20
    assert_allclose(gp.lat * 1e-7, 47.397742 + math.degrees(1.0 / 6371000.0), atol=2e-7)
    att = of_type(msgs, "ATTITUDE")[-1]
    assert_allclose(att.yaw, 0.5, rtol=1e-6)
    assert of_type(msgs, "EXTENDED_SYS_STATE")[-1].landed_state == M.MAV_LANDED_STATE_IN_AIR


@pytest.mark.parametrize("mid, interval_us, expect", [
    (M.MAVLINK_MSG_ID_ATTITUDE, 10000, 100), (M.MAVLINK_MSG_ID_ATTITUDE, -1, 0),
    (M.MAVLINK_MSG_ID_ATTITUDE, 0, 50), (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 4000, 250)])
def test_set_and_get_message_interval(mid, interval_us, expect):
    s, fm = airborne_surface()
    link = Link()
    result, _ = command(link, s, M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, interval_us)
    assert result == M.MAV_RESULT_ACCEPTED
    result, msgs = command(link, s, M.MAV_CMD_GET_MESSAGE_INTERVAL, mid)
    mi = of_type(msgs, "MESSAGE_INTERVAL")[0]
    assert mi.message_id == mid and mi.interval_us == (
        -1 if interval_us == -1 else round(1e6 / expect))
    assert len(of_type(run(s, fm, 1.0), M.mavlink_map[mid].msgname)) == expect


@pytest.mark.parametrize("params", [(30, 10.0), (30, -5), (30, math.nan), (99999, 1000),
                                    (30, 10.5)])
def test_bad_message_interval_denied(params):
    s, fm = make()
    result, msgs = command(Link(), s, M.MAV_CMD_SET_MESSAGE_INTERVAL, *params)
    assert result == M.MAV_RESULT_DENIED and of_type(msgs, "STATUSTEXT")


def test_named_values_and_statustext_events():
    s, fm = make()
    step(fm, meas(0.0))
    fm.arm(0.0)
    msgs = tick(s, fm, 0.0, meas(0.0))
    assert "Armed" in [m.text for m in of_type(msgs, "STATUSTEXT")]
    ints = {m.name: m.value for m in of_type(msgs, "NAMED_VALUE_INT")}
    assert ints == {"SIG_REJ": 0, "BAD_MSG": 0, "SP_DROP": 0}


def test_timesync_answer():
    s, fm = make()
    msgs = Link().send(s, M.MAVLink_timesync_message(0, 123456789), 2.5)
    ts = of_type(msgs, "TIMESYNC")[0]
    assert (ts.tc1, ts.ts1) == (2_500_000_000, 123456789)
    assert not Link().send(s, M.MAVLink_timesync_message(5, 1), 2.5)


def test_takeoff_reference_reported_in_hold():
    s, fm = make()
    link = Link()
    step(fm, meas(0.0))
    assert command(link, s, 400, 1)[0] == M.MAV_RESULT_ACCEPTED
    assert command(link, s, 22, 0, 0, 0, math.nan, 0, 0, 488.0 + 3.0)[0] == 0
    _, _, _, msgs = fly(fm, 0.02, 10.0, surface=s)
    tgt = of_type(msgs, "POSITION_TARGET_LOCAL_NED")[-1]
    assert_allclose(tgt.z, -3.0, atol=0.02)
    hb = of_type(msgs, "HEARTBEAT")[-1]
    assert mode_from_custom(hb.custom_mode) == Mode.HOLD


def test_keepalive_sends_events_and_a_heartbeat_without_advancing_time():
    """The wall-clock keep-alive while the sim link is down (GcsSurface.keepalive)."""
    s, fm = make()
    step(fm, meas(2.0))
    s.tick(2.0)
    fm.set_link_healthy(False, 2.0)
    msgs = Link.decode(s.keepalive(heartbeat=True))
    assert [m.get_type() for m in msgs] == ["STATUSTEXT", "HEARTBEAT", "SYS_STATUS"]
    assert msgs[0].text == "Failsafe: sim link lost" and msgs[1].type == M.MAV_TYPE_COAXIAL
    assert not msgs[2].onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_GPS
    assert Link.decode(s.keepalive(heartbeat=False)) == []
    assert s._t == 2.0


def test_touchdown_sends_the_landed_state_before_the_disarmed_heartbeat():
    """A touchdown disarms in the step it is detected; EXTENDED_SYS_STATE must not lag the
    HEARTBEAT that says disarmed, or a client (MAVSDK's in_air) sees a disarmed vehicle in the
    air. It goes out in the tick the landed state changes, whatever its stream's rate (here
    one every 10 s, so that the 1 Hz HEARTBEAT would come first), and only then."""
    s, fm = make()
    step(fm, meas(0.0))
    fm.arm(0.0)
    fm.takeoff(0.0, 2.0)
    t, p, _, _ = fly(fm, 0.02, 8.0, surface=s)
    assert s.streams.set_interval(M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 10e6)
    assert fm.land(t).ok
    t, p, _, landing = fly(fm, t + 0.02, t + 12.0, dt=0.001, surface=s)
    assert not fm.armed()
    ext = [(i, m.landed_state) for i, m in enumerate(landing)
           if m.get_type() == "EXTENDED_SYS_STATE"]
    on_ground = next(i for i, state in ext if state == M.MAV_LANDED_STATE_ON_GROUND)
    disarmed = next(i for i, m in enumerate(landing) if m.get_type() == "HEARTBEAT"
                    and not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert on_ground < disarmed
    # the two changes (IN_AIR -> LANDING at land, LANDING -> ON_GROUND at touchdown) and the
    # 10 s stream's messages (rescheduled by set_interval: two in 12 s), nothing more
    states = [state for _, state in ext]
    changes = [a for k, a in enumerate(states) if k == 0 or a != states[k - 1]]
    assert changes == [M.MAV_LANDED_STATE_LANDING, M.MAV_LANDED_STATE_ON_GROUND]
    assert len(states) == 2 + 2


@pytest.mark.parametrize("signed", [False, True])
def test_every_frame_has_the_next_sequence_number(signed):
    """A ground station counts lost packets by the header's sequence number: every frame the
    vehicle packs (streams, answers, STATUSTEXT chunks) takes the next one, wrapping at 256,
    and pymavlink's own loss counter stays at zero."""
    from autopilot.mavlink.surface import SigningConfig

    key = bytes(range(32))
    surface, fm = make(signing=SigningConfig(key, timestamp0=1) if signed else None)
    link = Link(key=key if signed else None)
    frames = []
    for k in range(300):  # ~6 s of streams at 50 Hz ticks: well past one wrap of the counter
        t = 0.02 * k
        snap = Snapshot(t, meas(t), None, None, STOPPED, fm.armed(), fm.mode, int(fm.landed))
        frames += surface.tick(t, snap)
        if k % 50 == 0:  # an answer and a long STATUSTEXT between the streams
            frames += surface.handle(link.wire(M.MAVLink_command_long_message(
                1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                0, 0, 0, 0, 0, 0)), t, "gcs")
            frames.append(surface.statustext(6, "x" * 120))
    rx = M.MAVLink(None)
    if signed:
        rx.signing.secret_key = key
    seqs = []
    for f in frames:
        for msg in rx.parse_buffer(f) or []:
            seqs.append(msg.get_seq())
    assert len(seqs) > 600
    assert seqs == [(seqs[0] + i) % 256 for i in range(len(seqs))]
