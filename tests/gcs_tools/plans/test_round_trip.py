"""Each mission-file writer against its reader, without a vehicle: a file read, converted to
MISSION_ITEM_INT (as upload sends it), written by the format's writer and read again gives the
same messages field by field (REAL32 fields compared as the float32 the wire carries, x/y as the
integers), the same fence, rally points and home; and the writer's text is a fixed point (writing
what was read back gives the same bytes). The CSV and YAML readers' missions go through the
``.plan`` writer, the format a download writes them in."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gcs_tools.plans.load import load_plan_file
from gcs_tools.plans.qgc_plan import plan_text
from gcs_tools.plans.to_mavlink import fence_to_mavlink, items_to_mavlink, rally_to_mavlink
from gcs_tools.plans.waypoints import waypoints_text

GOLDEN = Path(__file__).resolve().parents[2] / "golden"  # tests/golden
REAL32 = ("param1", "param2", "param3", "param4", "z")
EXACT = ("seq", "frame", "command", "current", "autocontinue", "x", "y", "mission_type")
NO_HOME = (math.radians(47.397742), math.radians(8.545594), 488.0)  # for files without one


def wire(msgs) -> list[tuple]:
    """The fields of MISSION_ITEM_INT messages as the wire carries them (NaN as a string, so
    that equal NaNs compare equal)."""
    def f32(v):
        x = float(np.float32(v))
        return "nan" if math.isnan(x) else x
    return [tuple(getattr(m, f) for f in EXACT) + tuple(f32(getattr(m, f)) for f in REAL32)
            for m in msgs]


def home_of(plan):
    if plan.home is None:
        return NO_HOME
    lat, lon, alt = plan.home
    return math.radians(lat), math.radians(lon), alt


def lists(plan):
    return (items_to_mavlink(plan.items, 1, 1), fence_to_mavlink(plan.fence, 1, 1),
            rally_to_mavlink(plan.rally, 1, 1))


def write_plan(plan) -> str:
    items, fence, rally = lists(plan)
    return plan_text(items, home_of(plan), fence, rally)


def write_waypoints(plan) -> str:
    return waypoints_text(lists(plan)[0], home_of(plan))


WRITERS = {".plan": write_plan, ".waypoints": write_waypoints}
CASES = [(name, ".plan") for name in (
    "corridor_scan.plan", "gcs_roundtrip_global.plan", "gcs_roundtrip_local.plan",
    "loop_jump.plan", "mission_global.plan", "mission_local.plan", "survey_camera.plan",
    "mission_global.csv", "mission_local.csv", "mission_local.yaml", "takeoff_here.waypoints")]
CASES += [(name, ".waypoints") for name in (
    "takeoff_here.waypoints", "mission_global.plan", "gcs_roundtrip_global.plan",
    "loop_jump.plan", "mission_global.csv")]


@pytest.mark.parametrize(("name", "fmt"), CASES)
def test_writer_output_reads_back_as_the_same_plan(tmp_path, name, fmt):
    first = load_plan_file(GOLDEN / name)
    out = tmp_path / ("back" + fmt)
    out.write_text(WRITERS[fmt](first))
    again = load_plan_file(out)
    for a, b in zip(lists(first), lists(again), strict=True):
        assert wire(a) == wire(b)
    assert len(again.items) == len(first.items) > 0
    if fmt == ".plan":  # a .waypoints file holds no fence or rally points
        assert [(s.kind, s.inclusion, s.points, s.radius_m) for s in again.fence] == \
            [(s.kind, s.inclusion, s.points, s.radius_m) for s in first.fence]
        assert [(p.lat_deg, p.lon_deg, p.alt_m) for p in again.rally] == \
            [(p.lat_deg, p.lon_deg, p.alt_m) for p in first.rally]
    lat, lon, alt = home_of(first)
    np.testing.assert_allclose(again.home[:2], (math.degrees(lat), math.degrees(lon)),
                               rtol=0, atol=5e-8)  # written to 1e-7 deg
    np.testing.assert_allclose(again.home[2], alt, rtol=0, atol=5e-4)  # and 1e-3 m
    assert out.read_text() == WRITERS[fmt](again)  # a fixed point


def test_the_waypoints_golden_file_is_the_writers_own_text():
    path = GOLDEN / "takeoff_here.waypoints"
    assert write_waypoints(load_plan_file(path)) == path.read_text()
