"""Mission parsing: golden files, every validation error, MISSION_ITEM_INT encoding."""

import json
import math
from pathlib import Path

import pytest
from numpy.testing import assert_allclose
from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.plans.files import (
    PlanError,
    items_to_json,
    items_to_mavlink,
    load_plan,
    main,
)
from glmav.frames import geodetic_to_ned
from glmav.mission import MAX_ITEMS

GOLDEN = Path(__file__).resolve().parents[2] / "golden"  # tests/golden
SOURCES = ["mission_global.plan", "mission_local.plan", "mission_local.csv", "mission_global.csv"]


@pytest.mark.parametrize("name", SOURCES)
def test_golden(name):
    items = load_plan(GOLDEN / name)
    expected = json.loads((GOLDEN / (name.replace(".", "_") + ".json")).read_text())
    assert items_to_json(items) == expected


def test_golden_values_by_hand():
    g = load_plan(GOLDEN / "mission_global.plan")
    assert [i.command for i in g] == ["NAV_TAKEOFF", "NAV_WAYPOINT", "NAV_WAYPOINT", "NAV_LAND"]
    assert_allclose(g[1].lat_rad, math.radians(47.3986), rtol=1e-15)
    assert_allclose(g[1].yaw_rad, math.pi / 2, rtol=1e-15)
    assert (g[1].hold_s, g[1].acceptance_radius_m, g[1].alt_m) == (2.5, 1.5, 30.0)
    assert math.isnan(g[0].yaw_rad) and g[2].autocontinue is False
    text = (GOLDEN / "mission_global.plan").read_text().splitlines()
    assert text[g[0].line - 1].strip() == "{" and '"command": 22' in text[g[0].line + 4]
    c = load_plan(GOLDEN / "mission_local.csv")
    assert [i.line for i in c] == [3, 4, 5, 6, 8, 9]  # comment and blank line skipped
    assert c[0].altitude_m == 100.0 and c[-1].command == "NAV_LAND"
    assert math.isnan(c[4].yaw_rad) and math.isnan(c[0].yaw_rad)
    assert_allclose(c[3].yaw_rad, math.pi, rtol=1e-15)


def _plan(items):
    return json.dumps({"fileType": "Plan", "mission": {"items": items, "version": 2}},
                      indent=1)


def _si(command=16, frame=3, params=(0, 0, 0, None, 47.0, 8.0, 20), **kw):
    return {"type": "SimpleItem", "command": command, "frame": frame, "params": list(params),
            **kw}


CSV_HEAD = "x_m,y_m,z_m,yaw_deg,hold_s\n"
PLAN_ERRORS = [
    (_plan([_si(), {"type": "ComplexItem", "complexItemType": "survey"}]), "type",
     "ComplexItem 'survey' stores no flight items (TransectStyleComplexItem.Items)"),
    (_plan([_si(), {"type": "ComplexItem", "complexItemType": "fwLandingPattern"}]),
     "complexItemType", "'fwLandingPattern' not supported (survey, CorridorScan, StructureScan)"),
    (_plan([_si(command=31)]), "command", "MAV_CMD 31 (MAV_CMD_NAV_LOITER_TO_ALT) not supported"),
    (_plan([_si(frame=4)]), "frame", "MAV_FRAME 4 (MAV_FRAME_LOCAL_ENU) not supported"),
    (_plan([_si(frame=10)]), "frame", "GLOBAL_TERRAIN_ALT (10) needs terrain data and this "
                                      "vehicle has none"),
    (_plan([_si(params=(0, 0, 0, None, None, 8.0, 20))]), "lat_deg", "missing"),
    (_plan([_si(params=(0, 0, 0, None, 95.0, 8.0, 20))]), "lat_deg", "outside [-90, 90]"),
    (_plan([_si(params=(0, 0, 0, None, 47.0, 181.0, 20))]), "lon_deg", "outside [-180, 180]"),
    (_plan([_si(params=(0, 0, 0, None, 47.0, 8.0, 501))]), "alt_m", "outside [0, 500] m"),
    (_plan([_si(params=(0, 0, 0, None, 47.0, 8.0, -1))]), "alt_m", "altitude -1 m above home"),
    (_plan([_si(command=22, params=(0, 0, 0, None, 47.0, 8.0, 0))]), "alt_m",
     "takeoff altitude must be above home"),
    (_plan([_si(params=(-1, 0, 0, None, 47.0, 8.0, 20))]), "hold_s", "must be >= 0"),
    (_plan([_si(params=(0, -2, 0, None, 47.0, 8.0, 20))]), "acceptance_radius_m", ">= 0"),
    (_plan([_si(), _si(frame=1, params=(0, 0, 0, 0, 1, 2, -5))]), "frame", "mixed with"),
    (_plan([_si(doJumpId=1), _si(doJumpId=2), _si(doJumpId=2)]), "seq",
     "duplicate sequence number 2"),
    (_plan([_si(params=(0, 0, 0))]), "params", "expected a list of 7 values"),
    (_plan([{"type": "SimpleItem", "frame": 3, "params": [0] * 7}]), "command", "missing"),
    (_plan([]), "items", "mission is empty"),
    (_plan([_si()] * (MAX_ITEMS + 1)), "items", "too many mission items (501 > 500)"),
    ('{"fileType": "Plan", "mission": {"items": [\n  {"type": "SimpleItem",,}]}}', "json",
     "Expecting property name"),
    (json.dumps({"fileType": "Plan"}), "mission", "missing"),
]
CSV_ERRORS = [
    (CSV_HEAD + "1,2,-10,,0\n1,2,,,0\n", 3, "z_m", "missing"),
    (CSV_HEAD + "1,nan,-10,,0\n", 2, "y_m", "NaN not allowed here"),
    (CSV_HEAD + "1,2,-10,,abc\n", 2, "hold_s", "not a number: 'abc'"),
    (CSV_HEAD + "1,2,-10,inf,0\n", 2, "yaw_deg", "must be finite or NaN"),
    (CSV_HEAD + "1,2,-600,,0\n", 2, "z_m", "altitude 600 m above home is outside"),
    (CSV_HEAD + "1,2,10,,0\n", 2, "z_m", "altitude -10 m above home"),
    (CSV_HEAD + "1,2,-10,,0,7\n", 2, "row", "expected 5 fields, got 6"),
    ("x_m,y_m,z_m,speed_m_s\n1,2,3,4\n", 1, "speed_m_s", "unknown column"),
    ("x_m,y_m,lat_deg\n1,2,3\n", 1, "header", "need exactly one of"),
    ("x_m,y_m\n1,2\n", 1, "header", "need exactly one of"),
    ("seq,x_m,y_m,z_m\n0,1,2,-3\n1,1,2,-3\n1,1,2,-3\n", 4, "seq",
     "duplicate sequence number 1 (first on line 3)"),
    ("seq,x_m,y_m,z_m\n0,1,2,-3\n2,1,2,-3\n1,1,2,-3\n", 4, "seq", "not increasing"),
    ("seq,x_m,y_m,z_m\n0.5,1,2,-3\n", 2, "seq", "must be an integer"),
    ("command,x_m,y_m,z_m\nRTL,1,2,-3\n", 2, "command", "unsupported 'RTL'"),
    ("command,x_m,y_m,z_m,hold_s\nLAND,1,2,0,3\n", 2, "hold_s", "NAV_LAND has no such"),
    ("# only a comment\n", 1, "header", "empty file"),
    ("x_m,y_m,z_m\n", 1, "items", "mission is empty"),
    ("x_m,y_m,z_m\n" + "1,2,-3\n" * (MAX_ITEMS + 1), MAX_ITEMS + 2, "items", "too many"),
]


@pytest.mark.parametrize("text,field,problem", PLAN_ERRORS)
def test_plan_errors(tmp_path, text, field, problem):
    path = tmp_path / "m.plan"
    path.write_text(text)
    with pytest.raises(PlanError) as info:
        load_plan(path)
    err = info.value
    assert err.field == field and problem in err.problem
    msg = str(err)
    assert "\n" not in msg and msg.startswith(f"{path}:{err.line}: {field}: ")
    if field not in ("json", "mission", "items"):  # item errors point at the item's line
        lines = text.splitlines()
        assert lines[err.line - 1].strip().startswith("{"), (err.line, lines[err.line - 1])


def test_plan_error_line_is_the_bad_item(tmp_path):
    path = tmp_path / "m.plan"
    path.write_text(_plan([_si(), _si(), _si(params=(0, 0, 0, None, 47.0, 8.0, 900))]))
    with pytest.raises(PlanError) as info:
        load_plan(path)
    lines = path.read_text().splitlines()
    starts = [k + 1 for k, s in enumerate(lines) if s.strip() == "{" and k > 3]
    assert info.value.line == starts[2]


@pytest.mark.parametrize("text,line,field,problem", CSV_ERRORS)
def test_csv_errors(tmp_path, text, line, field, problem):
    path = tmp_path / "m.csv"
    path.write_text(text)
    with pytest.raises(PlanError) as info:
        load_plan(path)
    assert (info.value.line, info.value.field) == (line, field)
    assert problem in info.value.problem
    assert str(info.value) == f"{path}:{line}: {field}: {info.value.problem}"


def test_unknown_suffix_and_missing_file(tmp_path):
    with pytest.raises(PlanError, match="not found"):
        load_plan(tmp_path / "nope.plan")
    (tmp_path / "m.txt").write_text("x")
    with pytest.raises(PlanError, match="unknown mission file type '.txt'"):
        load_plan(tmp_path / "m.txt")


def test_main_exit_codes(tmp_path, capsys):
    assert main([str(GOLDEN / "mission_local.csv")]) == 0
    bad = tmp_path / "b.csv"
    bad.write_text("x_m,y_m,z_m\n1,2,\n")
    assert main([str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"{bad}:2: z_m: missing"


def test_mavlink_local_items_use_1e4_m():
    items = load_plan(GOLDEN / "mission_local.csv")
    msgs = items_to_mavlink(items, 1, 1, None)
    assert [m.seq for m in msgs] == list(range(len(items)))
    assert all(isinstance(m, mavlink.MAVLink_mission_item_int_message) for m in msgs)
    m = msgs[2]
    assert (m.frame, m.command) == (mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_CMD_NAV_WAYPOINT)
    assert (m.x, m.y, m.z) == (100000, 100000, -100.0)  # 10 m -> 10 * 1e4
    assert (m.param1, m.param2) == (2.0, 0.5)
    assert_allclose(m.param4, 90.0, rtol=1e-12)
    assert math.isnan(msgs[4].param4) and msgs[0].current == 1 and msgs[1].current == 0
    assert msgs[0].command == mavlink.MAV_CMD_NAV_TAKEOFF
    # the messages really encode: pack and decode through pymavlink
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    dec = mavlink.MAVLink(None).decode(bytearray(m.pack(mav)))
    assert (dec.x, dec.y, dec.target_system, dec.mission_type) == (100000, 100000, 1, 0)


def test_mavlink_global_items_use_degE7():
    items = load_plan(GOLDEN / "mission_global.plan")
    msgs = items_to_mavlink(items, 7, 1, None)
    assert msgs[1].frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
    assert (msgs[1].x, msgs[1].y, msgs[1].z) == (473986000, 85462000, 30.0)
    assert msgs[2].autocontinue == 0 and msgs[1].target_system == 7


def test_frame_conversion_about_home():
    home = (math.radians(47.3977419), math.radians(8.5455938), 488.0)
    items = load_plan(GOLDEN / "mission_global.plan")
    local = items_to_mavlink(items, 1, 1, home, frame="LOCAL_NED")
    for it, m in zip(items, local, strict=True):
        ned = geodetic_to_ned(it.lat_rad, it.lon_rad, home[2] + it.alt_m, home)
        assert_allclose([m.x / 1e4, m.y / 1e4, m.z], ned, atol=1e-4)
    assert (local[0].x, local[0].y) == (0, 0) and local[0].z == pytest.approx(-20.0)
    back = items_to_mavlink(load_plan(GOLDEN / "mission_local.plan"), 1, 1, home,
                            frame="GLOBAL_RELATIVE_ALT")
    assert back[0].x == 473977419 and back[0].z == pytest.approx(100.0)
    with pytest.raises(ValueError, match="needs home"):
        items_to_mavlink(items, 1, 1, None, frame="LOCAL_NED")


def _without_lines(items):
    return [{k: v for k, v in d.items() if k != "line"} for d in items_to_json(items)]


def test_yaml_mission_equals_its_csv_twin():
    """mission_local.yaml is mission_local.csv written as YAML (flow and block items, .nan,
    null): the same items; lines are the YAML item lines."""
    y = load_plan(GOLDEN / "mission_local.yaml")
    assert _without_lines(y) == _without_lines(load_plan(GOLDEN / "mission_local.csv"))
    assert [it.line for it in y] == [4, 5, 7, 15, 17, 19]


@pytest.mark.parametrize("text,line,field,problem", [
    ("", 1, "items", "empty file"),
    ("x_m: 1\n", 1, "items", "only the key 'items'"),
    ("items: 3\n", 1, "items", "list of items"),
    ("- [1, 2, 3]\n", 1, "item", "expected a mapping"),
    ("- {x_m: 1, y_m: 2, z_m: -3}\n- {x_m: 1, y_m: 2, zz: -3}\n", 2, "zz", "unknown column"),
    ("- {x_m: 1, y_m: 2, z_m: -3, x_m: 4}\n", 1, "x_m", "given twice"),
    ("- {x_m: 1, y_m: 2, z_m: [3]}\n", 1, "z_m", "plain value"),
    ("- {x_m: 1, y_m: 2}\n- {x_m: 1, y_m: 2, z_m: -3}\n", 1, "z_m", "missing"),
    ("- {x_m: 1, y_m: 2, z_m: .nan}\n", 1, "z_m", "NaN not allowed"),
    ("- {x_m: 1, y_m: 2, z_m: -.inf}\n", 1, "z_m", "finite"),
    ("- {x_m: 1, y_m: 2, z_m: yes}\n", 1, "z_m", "not a number"),
    ("- {x_m: 1, y_m: 2, z_m: -3, seq: 1}\n- {x_m: 1, y_m: 2, z_m: -3, seq: 1}\n", 2, "seq",
     "duplicate"),
    ("- {x_m: 1, y_m: 2, z_m: -3, command: FLIP}\n", 1, "command", "unsupported"),
    ("- {x_m: 1, y_m: 2, z_m: -3\n", 2, "yaml", "expected"),
])
def test_yaml_errors_name_the_line_and_field(tmp_path, text, line, field, problem):
    path = tmp_path / "m.yaml"
    path.write_text(text)
    with pytest.raises(PlanError) as info:
        load_plan(path)
    assert (info.value.line, info.value.field) == (line, field), str(info.value)
    assert problem in info.value.problem
