"""Parameter protocol: list, read by name and index, set, refusals with the old value, the
validation through Gains / check_rate, persistence to the store and the next start."""

from __future__ import annotations

import math
import struct

import pytest
from numpy.testing import assert_allclose

from autopilot.commander.config import FlightConfig
from autopilot.control.gains import load_gains
from autopilot.mavlink.param_store import ParamStore
from glmav.config import ConfigError
from tests.gcs_surface import Link, M, make, of_type


def f32(v):
    return struct.unpack("<f", struct.pack("<f", v))[0]


def param_set(link, s, name, value):
    return link.send(s, M.MAVLink_param_set_message(1, 1, name.encode(), value,
                                                    M.MAV_PARAM_TYPE_REAL32))


def test_list_covers_gains_and_flight_limits():
    s, fm = make()
    values = of_type(Link().send(s, M.MAVLink_param_request_list_message(1, 1)), "PARAM_VALUE")
    g = load_gains("robust")
    assert [v.param_index for v in values] == list(range(len(values)))
    assert all(v.param_count == len(values) and len(v.param_id) <= 16 for v in values)
    by_name = {v.param_id: v.param_value for v in values}
    assert by_name["CP_PER_S"] == f32(g.cp_per_s) and by_name["H4_PER_S4"] == f32(g.h4_per_s4)
    assert by_name["LAND_SPEED_M_S"] == f32(FlightConfig().land_speed_m_s)
    assert "RATE_HZ" not in by_name and "OFFBOARD_LOSS_S" in by_name


@pytest.mark.parametrize("how", ["name", "index"])
def test_read(how):
    s, fm = make()
    names = s.params.names
    k = names.index("KPSI0_PER_S")
    msg = (M.MAVLink_param_request_read_message(1, 1, b"KPSI0_PER_S", -1) if how == "name"
           else M.MAVLink_param_request_read_message(1, 1, b"", k))
    v = of_type(Link().send(s, msg), "PARAM_VALUE")
    assert len(v) == 1 and v[0].param_id == "KPSI0_PER_S" and v[0].param_index == k
    assert not Link().send(s, M.MAVLink_param_request_read_message(1, 1, b"NOPE", -1))


def test_set_accepted_persisted_and_reloaded(tmp_path):
    changes = []
    path = tmp_path / "params.toml"
    s, fm = make(store_path=path, on_change=lambda *a: changes.append(a[:2]))
    link = Link()
    v = of_type(param_set(link, s, "CP_PER_S", 5.0), "PARAM_VALUE")[0]
    assert v.param_value == 5.0 and s.params.gains.cp_per_s == 5.0
    param_set(link, s, "LAND_SPEED_M_S", 0.25)
    assert fm.config.land_speed_m_s == 0.25  # the flight manager runs with the new limit
    assert changes == [("CP_PER_S", 5.0), ("LAND_SPEED_M_S", 0.25)]
    gains, flight = ParamStore(path).load(load_gains("robust"), FlightConfig())
    assert gains.cp_per_s == 5.0 and flight.land_speed_m_s == 0.25
    assert gains.kp0_per_s3 == load_gains("robust").kp0_per_s3
    assert "kp0_per_s3" not in path.read_text()  # only overrides are stored


@pytest.mark.parametrize("name, value, why", [
    ("CP_PER_S", -1.0, "outside"), ("KP0_PER_S3", 100.0, "Hurwitz"),
    ("H1_PER_S", math.nan, "finite"), ("H1_PER_S", 1e38, "outside"),
    ("EPSPSI_RAD_S", 1e-9, "unstable"), ("LAND_SPEED_M_S", 0.0, "> 0"),
    ("FENCE_MAX_ALT_M", 1.0, "takeoff_alt_m"), ("MAX_SPEED_M_S", 1e9, "<= 20"),
])
def test_set_refused_keeps_old_value(name, value, why, tmp_path):
    path = tmp_path / "params.toml"
    s, fm = make(store_path=path)
    old = s.params.value(name)
    msgs = param_set(Link(), s, name, value)
    v = of_type(msgs, "PARAM_VALUE")[0]
    assert v.param_value == f32(old) and s.params.value(name) == old
    text = "".join(m.text for m in of_type(msgs, "STATUSTEXT"))  # chunks, in order
    assert text.startswith(f"Param refused: {name}: ") and why in text
    assert not path.exists()


def test_unknown_param_set_and_corrupt_store(tmp_path):
    s, fm = make()
    msgs = param_set(Link(), s, "NOT_A_PARAM", 1.0)
    assert not of_type(msgs, "PARAM_VALUE") and of_type(msgs, "STATUSTEXT")
    bad = tmp_path / "p.toml"
    bad.write_text("[gains]\nnope = 1.0\n")
    with pytest.raises(ConfigError, match="nope"):
        ParamStore(bad).load(load_gains("robust"), FlightConfig())
    bad.write_text("[flight]\nland_speed_m_s = -1.0\n")
    with pytest.raises(ConfigError, match="land_speed_m_s"):
        ParamStore(bad).load(load_gains("robust"), FlightConfig())


def test_float32_round_trip_value():
    s, fm = make()
    v = of_type(param_set(Link(), s, "ACCEPT_RADIUS_M", 0.7), "PARAM_VALUE")[0]
    assert_allclose(v.param_value, 0.7, rtol=1e-7)
    assert s.params.flight.accept_radius_m == f32(0.7)
