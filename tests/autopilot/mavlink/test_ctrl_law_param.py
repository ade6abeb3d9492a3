"""The CTRL_LAW parameter reports the running control law; a baseline's gains are parameters.

Known answers: CTRL_LAW is the law's index in autopilot.control.registry.names() and is
read-only (a PARAM_SET is refused with the old value and a STATUSTEXT, as PX4 does); with a
baseline the gain parameters are its preset fields, validated by the preset's validate().
"""

from __future__ import annotations

import struct

from autopilot.commander.config import FlightConfig
from autopilot.commander.modes import FlightManager
from autopilot.control import registry
from autopilot.mavlink.params import LAW_PARAM, ParamSet
from autopilot.mavlink.surface import GcsSurface
from glmav.params import load_vehicle
from tests.gcs_surface import HOME, Link, M, of_type

VEHICLE = load_vehicle(nominal=True)


def f32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", v))[0]


def _surface(name: str, changes: list):
    fm = FlightManager(FlightConfig())
    params = ParamSet(registry.load_preset(name), fm.config, VEHICLE, controller=name,
                      on_change=lambda *a: changes.append(a))
    return GcsSurface(fm, params, HOME, sysid=1, compid=1)


def _set(s, name, value):
    return Link().send(s, M.MAVLink_param_set_message(1, 1, name.encode(), value,
                                                      M.MAV_PARAM_TYPE_REAL32))


def test_ctrl_law_reports_the_registry_index_and_is_read_only():
    for k, name in enumerate(registry.names()):
        changes: list = []
        s = _surface(name, changes)
        values = of_type(Link().send(s, M.MAVLink_param_request_list_message(1, 1)),
                         "PARAM_VALUE")
        by = {v.param_id: v.param_value for v in values}
        assert values[0].param_id == LAW_PARAM and by[LAW_PARAM] == float(k)
        assert all(len(v.param_id) <= 16 for v in values)
        out = _set(s, LAW_PARAM, 2.0 if k != 2 else 3.0)
        texts = of_type(out, "STATUSTEXT")
        assert texts and "read-only" in texts[0].text
        assert of_type(out, "PARAM_VALUE")[0].param_value == float(k)
        assert changes == []


def test_baseline_gains_are_parameters_validated_by_their_preset():
    changes: list = []
    s = _surface("leso", changes)
    g = registry.load_preset("leso")
    by = {v.param_id: v.param_value
          for v in of_type(Link().send(s, M.MAVLink_param_request_list_message(1, 1)),
                           "PARAM_VALUE")}
    assert by["WO_POS_RAD_S"] == f32(g.wo_pos_rad_s) and "KP0_PER_S3" not in by
    out = _set(s, "K1_PER_S2", 3.0)
    assert of_type(out, "PARAM_VALUE")[0].param_value == 3.0
    assert changes and changes[-1][0] == "K1_PER_S2" and changes[-1][2].k1_per_s2 == 3.0
    law = registry.build_with_gains("leso", VEHICLE, changes[-1][2])
    assert law.gains.k1_per_s2 == 3.0
    out = _set(s, "TILTMAX_RAD", 2.0)  # >= pi/2: the preset's validate() refuses it
    assert "pi/2" in of_type(out, "STATUSTEXT")[0].text
    assert of_type(out, "PARAM_VALUE")[0].param_value == by["TILTMAX_RAD"]
