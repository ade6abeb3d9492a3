"""gcs_tools.plans.yaml_missions.parse_yaml on its own (load_plan dispatches .yaml files to it;
its errors are tested through load_plan in test_files.py): the bare list and the ``items``
mapping are one format, YAML's spellings of NaN and infinity are the CSV's, null is an empty
cell, and line numbers are the items' YAML lines."""

from __future__ import annotations

import math

import pytest

from gcs_tools.plans.files import items_to_json, load_plan
from gcs_tools.plans.table import PlanError
from gcs_tools.plans.yaml_missions import parse_yaml
from tests.procs import ROOT

GOLDEN = ROOT / "tests" / "golden"
ITEMS = """\
- {command: TAKEOFF, x_m: 0, y_m: 0, z_m: -5}
- {x_m: 2, y_m: 0, z_m: -5, yaw_deg: 90, hold_s: 1}
- {command: LAND, x_m: 2, y_m: 0, z_m: 0, yaw_deg: null}
"""


def test_the_golden_file_is_what_load_plan_reads():
    path = GOLDEN / "mission_local.yaml"
    assert items_to_json(parse_yaml(path)) == items_to_json(load_plan(path))
    assert len(parse_yaml(path)) == 6


def test_a_bare_list_and_the_items_mapping_are_the_same_mission(tmp_path):
    bare, mapped = tmp_path / "a.yaml", tmp_path / "b.yaml"
    bare.write_text(ITEMS)
    mapped.write_text("items:\n" + "".join("  " + line + "\n" for line in ITEMS.splitlines()))
    a, b = parse_yaml(bare), parse_yaml(mapped)
    assert [it.line for it in a] == [1, 2, 3] and [it.line for it in b] == [2, 3, 4]
    strip = [{k: v for k, v in d.items() if k != "line"} for d in items_to_json(a)]
    assert strip == [{k: v for k, v in d.items() if k != "line"} for d in items_to_json(b)]
    assert [it.command for it in a] == ["NAV_TAKEOFF", "NAV_WAYPOINT", "NAV_LAND"]
    assert (a[1].x_m, a[1].z_m, a[1].hold_s) == (2.0, -5.0, 1.0)
    assert a[1].yaw_rad == pytest.approx(math.pi / 2) and math.isnan(a[2].yaw_rad)


@pytest.mark.parametrize("spelling", [".nan", ".NaN", ".NAN"])
def test_yaml_nan_is_the_csv_nan(tmp_path, spelling):
    f = tmp_path / "m.yaml"
    f.write_text(f"- {{x_m: 1, y_m: 2, z_m: -3, yaw_deg: {spelling}}}\n")
    assert math.isnan(parse_yaml(f)[0].yaw_rad)


@pytest.mark.parametrize("spelling", [".inf", "+.inf", "-.Inf"])
def test_yaml_infinity_is_refused_as_in_csv(tmp_path, spelling):
    f = tmp_path / "m.yaml"
    f.write_text(f"- {{x_m: {spelling}, y_m: 2, z_m: -3}}\n")
    with pytest.raises(PlanError) as info:
        parse_yaml(f)
    assert (info.value.line, info.value.field) == (1, "x_m") and "finite" in info.value.problem
