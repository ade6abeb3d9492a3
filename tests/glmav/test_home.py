"""Flying a plan where it was drawn: the ``--home LAT,LON,ALT_M`` argument (glmav.home), its
pass-through by glmav-stack to both processes, GLMAV_HOME in the compose entry point, and the
home check of ``glmav-gcs fly``."""

from __future__ import annotations

import argparse
import math

import pytest
from numpy.testing import assert_allclose

from gcs_tools.stack.stack import plan_services
from gcs_tools.vehicle.fly import home_distance_m
from glmav.frames import EARTH_RADIUS_M
from glmav.home import home_arg, parse_home, with_home
from glmav.scenario_file import HomeConfig
from tests.procs import free_port


@pytest.mark.parametrize("text, problem", [
    ("46.5,6.5", "expected LAT,LON,ALT_M"), ("46.5,6.5,x", "not numbers"),
    ("91,6.5,0", "latitude 91 outside [-90, 90]"), ("46,181,0", "longitude 181 outside"),
    ("46,6,nan", "must be finite"), ("46,6,20000", "altitude 20000 m AMSL outside"),
])
def test_home_argument_errors(text, problem):
    with pytest.raises(ValueError, match=problem.replace("[", r"\[").replace("]", r"\]")):
        parse_home(text)


def test_home_argument_moves_home_and_keeps_the_field():
    h = HomeConfig(47.0, 8.0, 400.0, (0.2, 0.0, 0.4))
    moved = with_home(h, " 46.5191, 6.5668 ,375")
    assert (moved.lat_deg, moved.lon_deg, moved.alt_m) == (46.5191, 6.5668, 375.0)
    assert moved.mag_field_ned_gauss == (0.2, 0.0, 0.4) and with_home(h, None) is h
    assert parse_home(home_arg(46.5191, 6.5668, 375.0)) == (46.5191, 6.5668, 375.0)


def test_stack_passes_home_to_both_processes(tmp_path):
    args = argparse.Namespace(scenario="ground", preset="robust", speed=1.0, vehicles=2,
                              first_instance=0, duration=None, no_log=True, transport="udp",
                              zenoh_port=free_port(), bridge_udp=None, no_bridge=True,
                              no_pin=True, truth_log=False, controller=None,
                              home="46.5191,6.5668,375")
    services = plan_services(args, tmp_path)
    for s in services:
        k = s.argv.index("--home")
        assert s.argv[k + 1] == "46.5191,6.5668,375", s.argv
    assert len(services) == 4


def test_home_distance_is_the_horizontal_distance():
    vh = (math.radians(47.0), math.radians(8.0), 400.0)
    # 0.001 deg of latitude north: R * dlat on the project's sphere
    d = home_distance_m((47.001, 8.0, 900.0), vh)
    assert_allclose(d, EARTH_RADIUS_M * math.radians(0.001), rtol=1e-6)
