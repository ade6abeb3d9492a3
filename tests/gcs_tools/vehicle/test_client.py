"""gcs_tools.vehicle.client without sockets: the pure pieces (gcs_tools.vehicle.messages), and the
protocols against the autopilot's real GcsSurface behind an in-memory link (a fake clock; messages
can be dropped on the way)."""

from __future__ import annotations

import json
import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from autopilot.commander.modes import Mode
from autopilot.mavlink.commands import PX4_MODES
from gcs_tools.plans.files import items_to_json, items_to_mavlink, load_plan
from gcs_tools.vehicle import client as gc
from gcs_tools.vehicle import messages as mm
from gcs_tools.vehicle.mission import plan_text
from tests.gcs_link import surface_client as _client
from tests.gcs_surface import HOME
from tests.procs import ROOT

M = mavlink
GOLDEN = ROOT / "tests" / "golden"


# --- pure pieces -------------------------------------------------------------------------------


def test_mode_names_match_px4_custom_mode_layout():
    # px4_custom_mode.h: main mode in bits 16-23, sub mode in bits 24-31
    assert mm.mode_custom("offboard") == 6 << 16
    assert mm.mode_custom("MISSION") == (4 << 16) | (4 << 24)
    assert mm.mode_custom("hold") == (4 << 16) | (3 << 24)
    for mode, (main, sub) in PX4_MODES.items():
        assert mm.mode_name(mm.mode_custom(mode.value)) == mode.value
        assert mm.set_mode_params(mode.value) == (1.0, float(main), float(sub))
    assert mm.mode_name(7 << 16).startswith("UNKNOWN")
    with pytest.raises(ValueError, match="unknown mode 'FOO'.*OFFBOARD"):
        mm.mode_custom("FOO")


def test_result_names_and_float32():
    assert mm.result_name(M.MAV_RESULT_TEMPORARILY_REJECTED) == "TEMPORARILY_REJECTED"
    assert mm.mission_result_name(M.MAV_MISSION_NO_SPACE) == "NO_SPACE"
    assert mm.command_name(M.MAV_CMD_NAV_TAKEOFF) == "NAV_TAKEOFF"
    assert mm.result_name(250) == "MAV_RESULT 250"
    assert mm.float32(0.1) == pytest.approx(0.1, rel=1e-7) and mm.float32(0.1) != 0.1
    assert mm.float32(1e39) == math.inf
    assert mm.f32_text(mm.float32(0.1)) == "0.1" and mm.f32_text(4.0) == "4"
    assert mm.f32_text(mm.float32(1.3962634)) == "1.3962634"
    assert mm.param_id_bytes(" wp_speed_m_s ") == b"WP_SPEED_M_S"
    with pytest.raises(ValueError):
        mm.param_id_bytes("X" * 17)


def _wire(msg):
    """Pack as the client does, parse as a vehicle would."""
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    return M.MAVLink(None).parse_buffer(msg.pack(mav))[0]


def test_command_long_and_setpoint_messages_on_the_wire():
    m = _wire(mm.command_long((7, 1), M.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, math.nan), 2))
    assert (m.target_system, m.target_component, m.command, m.confirmation) == (7, 1, 22, 2)
    assert math.isnan(m.param4) and m.param7 == 0.0 and m.get_srcSystem() == 255
    sp = _wire(mm.setpoint_local_ned((7, 1), 1234, (1.5, -2.0, -5.0), math.radians(90)))
    assert (sp.x, sp.y, sp.z) == (1.5, -2.0, -5.0) and sp.coordinate_frame == 1
    assert sp.yaw == pytest.approx(math.pi / 2)
    # position and yaw used; velocity, acceleration, yaw rate ignored (bits 3-8, 11)
    assert sp.type_mask == 0b0000_1001_1111_1000
    assert _wire(mm.setpoint_local_ned((7, 1), 0, (0, 0, -1))).type_mask & 1024


def test_statustext_chunks_are_reassembled():
    asm = mm.StatusTextAssembler()
    text = "Param refused: WP_SPEED_M_S: must be <= 20 m/s, got 50.0 (a long one)"
    chunks = [text[k:k + 50] for k in range(0, len(text), 50)]
    msgs = [M.MAVLink_statustext_message(3, c.encode(), 9, k) for k, c in enumerate(chunks)]
    assert asm.add(_wire(msgs[0])) is None
    assert asm.add(_wire(msgs[1])) == text
    assert asm.add(_wire(M.MAVLink_statustext_message(6, b"short"))) == "short"


def test_statustext_texts_waiting_for_a_last_chunk_are_bounded():
    """Texts whose last chunk never comes (lost, or a sender of endless ids) are dropped oldest
    first beyond max_pending; a text among the newest still completes."""
    asm = mm.StatusTextAssembler(max_pending=16)
    first = "x" * 50  # a full chunk: more follows
    for ident in range(1, 1001):
        assert asm.add(_wire(M.MAVLink_statustext_message(6, first.encode(), ident, 0))) is None
        assert len(asm._parts) <= 16
    assert set(asm._parts) == set(range(985, 1001))
    # the newest waiting text completes with its last chunk; a dropped one restarts from it
    assert asm.add(_wire(M.MAVLink_statustext_message(6, b"end", 1000, 1))) == first + "end"
    assert asm.add(_wire(M.MAVLink_statustext_message(6, b"end", 3, 1))) == "end"


# --- the protocols against the real GcsSurface -------------------------------------------------


def test_connect_learns_the_target_and_times_out_clearly():
    c, link, surface, _ = _client()
    hb = c.wait_heartbeat(3.0)
    assert c.target == (1, 1) and hb.type == M.MAV_TYPE_COAXIAL and c.mode == "HOLD"
    assert not c.armed
    silent, *_ = _client(heartbeat=False)
    with pytest.raises(gc.NoVehicle, match=r"^no heartbeat on fake: within 1.5 s$"):
        silent.wait_heartbeat(1.5)
    assert silent.clock() >= 1.5


def test_command_is_retried_with_incremented_confirmation(gcs_client):
    c, link, surface, fm = gcs_client
    c.wait_heartbeat(3.0)
    link.drop(lambda m: m.get_type() == "COMMAND_LONG")  # the first try is lost
    assert c.command(M.MAV_CMD_DO_SET_MODE, mm.set_mode_params("HOLD")) == M.MAV_RESULT_ACCEPTED
    tries = [m for m in link.sent if m.get_type() == "COMMAND_LONG"]
    assert [m.confirmation for m in tries] == [0, 1]
    link.drop(lambda m: m.get_type() == "COMMAND_ACK")  # the answer is lost: asked again
    c.set_mode("HOLD")
    assert len([m for m in link.sent if m.get_type() == "COMMAND_LONG"]) == 4
    for _ in range(2):
        link.drop(lambda m: m.get_type() == "COMMAND_LONG")
    with pytest.raises(gc.ClientError, match="no COMMAND_ACK for DO_SET_MODE after 2 tries"):
        c.command(M.MAV_CMD_DO_SET_MODE, mm.set_mode_params("HOLD"), retries=1)


def test_refused_command_carries_the_vehicles_reason(gcs_client):
    c, *_ = gcs_client
    c.wait_heartbeat(3.0)
    with pytest.raises(gc.CommandRefused, match=r"mode OFFBOARD refused: TEMPORARILY_REJECTED "
                                                r"\(OFFBOARD rejected: no setpoint\)"):
        c.set_mode("offboard")
    with pytest.raises(gc.CommandRefused, match="takeoff refused.*disarmed"):
        c.takeoff(3.0)
    assert c.home() == pytest.approx(HOME, abs=1e-9)


def test_mission_upload_download_round_trip_with_losses(gcs_client):
    c, link, surface, fm = gcs_client
    c.wait_heartbeat(3.0)
    items = load_plan(GOLDEN / "mission_local.csv")
    # lose the first item once and the first request once: both sides retry
    link.drop(lambda m: m.get_type() == "MISSION_ITEM_INT" and m.seq == 0)
    link.drop(lambda m: m.get_type() == "MISSION_REQUEST_INT" and m.seq == 3)
    c.mission_upload(items_to_mavlink(items, 1, 1))
    assert len(fm.mission) == len(items) == 6
    seqs = [m.seq for m in link.sent if m.get_type() == "MISSION_ITEM_INT"]
    assert seqs == [0, 0, 1, 2, 3, 4, 5]  # 0 again on the vehicle's retry; 3 once
    link.drop(lambda m: m.get_type() == "MISSION_COUNT")
    got = c.mission_download()
    assert [m.seq for m in got] == list(range(6))
    sent = items_to_mavlink(items, 1, 1)
    for a, b in zip(got, sent, strict=True):
        assert (a.frame, a.command, a.x, a.y, a.z) == (b.frame, b.command, b.x, b.y, b.z)
    c.mission_clear()
    assert fm.mission == [] and c.mission_download() == []


def test_downloaded_plan_reads_back_as_the_same_items(tmp_path):
    """plan_text of what a vehicle stores -> load_plan gives the uploaded items back."""
    for name in ("mission_local.csv", "mission_global.plan"):
        items = load_plan(GOLDEN / name)
        c, link, surface, fm = _client()
        c.wait_heartbeat(3.0)
        c.mission_upload(items_to_mavlink(items, 1, 1))
        out = tmp_path / (name + ".plan")
        out.write_text(plan_text(c.mission_download(), c.home()))
        back = load_plan(out)
        strip = [{k: v for k, v in d.items() if k != "line"} for d in items_to_json(back)]
        want = [{k: v for k, v in d.items() if k != "line"} for d in items_to_json(items)]
        for b, w in zip(strip, want, strict=True):
            assert b.keys() == w.keys()
            for k in b:
                if isinstance(w[k], float):
                    assert b[k] == pytest.approx(w[k], rel=1e-6, abs=1e-9), k
                else:
                    assert b[k] == w[k], k
        doc = json.loads(out.read_text())
        assert doc["mission"]["plannedHomePosition"] == [47.397742, 8.545594, 488]


def test_mission_refusal_is_reported(gcs_client):
    c, *_ = gcs_client
    c.wait_heartbeat(3.0)
    far = items_to_mavlink(load_plan(GOLDEN / "mission_local.csv"), 1, 1)
    far[2].x = int(5000 * 1e4)  # 5 km away: outside the 200 m geofence
    with pytest.raises(gc.MissionError, match="vehicle refused the mission: DENIED"):
        c.mission_upload(far)


def test_params_longer_than_the_per_type_window_arrive_whole(gcs_client):
    """A parameter list longer than the client's per-type window, in one burst: nothing is
    re-requested (each PARAM_VALUE is collected as it is decoded, not from the window)."""
    from gcs_tools.vehicle.client import KEEP_PER_TYPE

    c, link, surface, _ = gcs_client
    assert len(surface.params) > KEEP_PER_TYPE  # the case this test is about
    c.wait_heartbeat(3.0)
    got = c.params()
    assert list(got) == surface.params.names
    assert [m for m in link.sent if m.get_type() == "PARAM_REQUEST_READ"] == []


def test_params_collects_everything_despite_losses(gcs_client):
    c, link, surface, _ = gcs_client
    c.wait_heartbeat(3.0)
    for idx in (3, 7, len(surface.params) - 1):
        link.drop(lambda m, i=idx: m.get_type() == "PARAM_VALUE" and m.param_index == i)
    got = c.params()
    names = surface.params.names
    assert list(got) == names
    for n in names:
        assert got[n] == mm.float32(surface.params.value(n))
    reads = [m.param_index for m in link.sent if m.get_type() == "PARAM_REQUEST_READ"]
    assert sorted(reads) == [3, 7, len(names) - 1]


def test_param_set_accepted_and_refused(gcs_client):
    c, link, surface, fm = gcs_client
    c.wait_heartbeat(3.0)
    assert c.param_set("wp_speed_m_s", 1.5) == 1.5
    assert fm.config.wp_speed_m_s == 1.5
    with pytest.raises(gc.ParamError, match=r"WP_SPEED_M_S = 50 refused, vehicle kept 1.5 "
                                            r"\(Param refused: .*<= 20 m/s"):
        c.param_set("WP_SPEED_M_S", 50)
    assert fm.config.wp_speed_m_s == 1.5
    assert c.param_get("WP_SPEED_M_S") == 1.5
    with pytest.raises(gc.ParamError, match="no PARAM_VALUE for NOPE.*unknown"):
        c.param_set("NOPE", 1, retries=0)


def test_mode_enum_covers_the_cli_names():
    assert set(mm.MODE_NAMES) == {m.value for m in Mode}


def test_garbage_on_the_link_is_skipped():
    c, link, surface, _ = _client(heartbeat=False)  # only the heartbeat queued below
    hb = surface.pack(surface.heartbeat())
    bad_crc = hb[:-1] + bytes([hb[-1] ^ 0xFF])
    link.queue.append(b"\x00junk" + bytes(range(40)))
    link.queue.append(bad_crc)
    link.queue.append(hb)
    assert c.wait_heartbeat(0.5).type == M.MAV_TYPE_COAXIAL
    assert c.bad_data > 0 and c.target == (1, 1)
