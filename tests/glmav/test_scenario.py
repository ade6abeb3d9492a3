"""Scenario files: every packaged file loads, both parts (the simulator's world, sitl.scenario,
and the autopilot's flight plan, autopilot.navigation.flight_plan), and says what the paper says;
every error names the key and the file and comes from the side that owns the table, the other
side loading the same file; build_sources builds the documented sources."""

import math
import re

import numpy as np
import pytest
from numpy.testing import assert_allclose

from autopilot.navigation.flight_plan import FlightPlan, load_flight_plan
from glmav.config import ConfigError
from glmav.scenario_file import packaged_scenarios, scenarios_dir
from sitl.loads import NoLoads, SineLoads
from sitl.scenario import Scenario, build_sources, load_scenario
from sitl.wind import Gust, KaimalTurbulence, NoWind, SumWind

PAPER = ["scenario1", "scenario2", "scenario3", "scenario4"]
ALL = PAPER + ["ground", "hover"]


def test_all_expected_scenarios_are_packaged():
    assert set(ALL) <= set(packaged_scenarios())


@pytest.mark.parametrize("name", ALL)
def test_every_scenario_loads_and_builds(name):
    s = load_scenario(name)
    assert isinstance(s, Scenario) and s.name == name
    assert load_scenario(scenarios_dir() / f"{name}.toml") == s  # by path, the same
    plan = load_flight_plan(name)
    assert isinstance(plan, FlightPlan) and plan.name == name and plan.home == s.home
    assert load_flight_plan(scenarios_dir() / f"{name}.toml") == plan
    assert plan.start.mode == s.initial.mode  # the packaged plans start as the world does
    src = build_sources(s, np.random.default_rng(s.seed))
    f, m = src.loads.force_moment(1.0)
    w = src.wind.wind_ned(1.0, s.initial.position_ned_m)
    assert len(f) == len(m) == len(w) == 3
    assert src.noise.position_ref_ned_m == plan.reference.origin_ned_m


@pytest.mark.parametrize("name", PAPER)
def test_paper_scenarios_start_as_the_paper_says(name):
    s = load_scenario(name)
    assert s.initial.mode == "airborne"
    assert s.initial.position_ned_m == (0.0, 0.0, -100.0)  # 100 m altitude (ERRATA)
    assert s.initial.velocity_ned_m_s == s.initial.euler_rad == s.initial.omega_frd_rad_s \
        == (0.0, 0.0, 0.0)
    assert s.duration_s == 40.0
    plan = load_flight_plan(name)
    assert plan.reference.kind == "paper"
    assert plan.airborne_start


@pytest.mark.parametrize("name,loads,wind,level", [
    ("scenario1", NoLoads, NoWind, 0.0),
    ("scenario2", SineLoads, NoWind, 0.0),
    ("scenario3", SineLoads, NoWind, 0.03),
    ("scenario4", NoLoads, KaimalTurbulence, 0.0),
])
def test_paper_scenario_sources(name, loads, wind, level):
    s = load_scenario(name)
    src = build_sources(s, np.random.default_rng(s.seed))
    assert type(src.loads) is loads and type(src.wind) is wind
    assert src.noise.relative_level == level


@pytest.mark.parametrize("name", ["scenario2", "scenario3"])
@pytest.mark.parametrize("t,s", [(math.pi, 1.0), (3 * math.pi, -1.0), (2 * math.pi, 0.0)])
def test_eq47_loads_from_the_files(name, t, s):
    sc = load_scenario(name)
    f, m = build_sources(sc, np.random.default_rng(0)).loads.force_moment(t)
    assert_allclose(f, [1.0 + 0.2 * s] * 3, atol=1e-12)  # N
    assert_allclose(m, [1.5e-3 + 0.3e-3 * s] * 3, atol=1e-15)  # Eq. 47's mN m, in N m


def test_scenario3_is_scenario2_plus_noise():
    s2, s3 = load_scenario("scenario2"), load_scenario("scenario3")
    assert s3.loads == s2.loads and s3.wind == s2.wind and s3.initial == s2.initial
    assert s3.noise.relative_level == 0.03


def test_scenario4_wind_is_the_errata_kaimal():
    s = load_scenario("scenario4")
    a = build_sources(s, np.random.default_rng(s.seed)).wind
    b = build_sources(s, np.random.default_rng(s.seed)).wind
    assert_allclose(a.series_uvw.std(axis=1), (2.4, 1.92, 1.2), rtol=1e-12)
    assert np.array_equal(a.series_uvw, b.series_uvw)  # reproducible from the seed
    assert (a.mean_speed_m_s, a.intensity, a.hub_height_m) == (20.0, 0.12, 100.0)


def test_ground_scenario():
    s = load_scenario("ground")
    assert s.initial.mode == "ground"
    assert s.initial.position_ned_m == (0.0, 0.0, 0.0)
    plan = load_flight_plan("ground")
    assert plan.reference.kind == "hover"
    assert not plan.airborne_start


@pytest.mark.parametrize("load", [load_scenario, load_flight_plan])
def test_unknown_name_lists_the_packaged_scenarios(load):
    with pytest.raises(ConfigError, match="scenario1") as exc:
        load("scenario99")
    assert "scenario99" in str(exc.value)


BASE = "scenario2"


def _sub(pattern, repl):
    return lambda t: re.sub(pattern, repl, t, count=1, flags=re.M)


# (edit of scenario2.toml, key the message must name, fragment of the message, whose error:
# the simulator's world, the autopilot's plan or both; the other side loads the file)
ERRORS = [
    (lambda t: t + '\nmood = "calm"\n', "mood", "unknown key", "plan"),
    (_sub(r"^omega_rad_s = 0.5$", "omega_rad_s = 0.5\nomega_typo = 1.0"), "omega_typo",
     "unknown key", "world"),
    (_sub(r"^duration_s.*\n", ""), "duration_s", "missing", "world"),
    (_sub(r"^lat_deg.*\n", ""), "lat_deg", "missing", "both"),
    (_sub(r"^omega_rad_s.*\n", ""), "omega_rad_s", "missing", "world"),
    (_sub(r'^kind = "sine"$', 'kind = "square"'), "kind", "must be one of", "world"),
    (_sub(r'^kind = "none"$', 'kind = "hurricane"'), "kind", "must be one of", "world"),
    (_sub(r'^mode = "airborne"$', 'mode = "orbit"'), "mode", "must be one of", "world"),
    (_sub(r'^kind = "sine"$', 'kind = "constant"'), "force_amplitude_N", "not used by kind",
     "world"),
    (_sub(r'^kind = "none"$', 'kind = "kaimal"\nspeed_m_s = 20.0'), "direction_rad", "missing",
     "world"),
    (_sub(r'^kind = "none"$', 'kind = "none"\nspeed_m_s = 3.0'), "speed_m_s", "not used by kind",
     "world"),
    (_sub(r'^kind = "none"$', 'kind = "gust"'), "gusts", "at least one", "world"),
    (_sub(r"^duration_s = 40.0$", "duration_s = -1.0"), "duration_s", "must be > 0", "world"),
    (_sub(r"^duration_s = 40.0$", 'duration_s = "long"'), "duration_s", "expected a number",
     "world"),
    (_sub(r"^position_ned_m = .*$", "position_ned_m = [0.0, 0.0, 5.0]"), "position_ned_m",
     "z < 0", "world"),
    (_sub(r"^position_ned_m = .*$", "position_ned_m = [0.0, 0.0]"), "position_ned_m",
     "expected 3 elements", "world"),
    (_sub(r'^mode = "airborne"$', 'mode = "ground"'), "position_ned_m", "on the ground", "world"),
    (_sub(r"^lat_deg = .*$", "lat_deg = 123.0"), "lat_deg", "[-90, 90]", "both"),
    (_sub(r"^relative_level = .*$", "relative_level = -0.03"), "relative_level", ">= 0", "world"),
    (_sub(r'^kind = "paper"$', 'kind = " "'), "kind", "must name a trajectory", "plan"),
    (lambda t: t + "\n[sensors]\nbaro_noise_std_Pa = -1.0\n", "baro_noise_std_Pa", ">= 0", "world"),
    (_sub(r"^seed = 2$", 'seed = 2\nmood = "calm"'), "mood", "unknown key", "both"),
    (_sub(r"^\[reference\]$", "[referenc]"), "referenc", "unknown key", "both"),
    (_sub(r'^mode = "airborne"(?=\n\n\[reference\])', 'mode = "orbit"'), "mode",
     "must be one of", "plan"),
    (_sub(r"^\[start\]\n(#.*\n)?mode.*\n", ""), "start", "missing", "plan"),
    (lambda t: _sub(r"^position_ref_ned_m = .*\n", "")(
        _sub(r"^relative_level = .*$", "relative_level = 0.03")(t)), "position_ref_ned_m",
     "required when relative_level > 0", "world"),
]


OWNERS = {"world": (load_scenario,), "plan": (load_flight_plan,),
          "both": (load_scenario, load_flight_plan)}


@pytest.mark.parametrize("edit,key,fragment,owner", ERRORS)
def test_every_error_names_the_key_and_the_file(tmp_path, edit, key, fragment, owner):
    text = (scenarios_dir() / f"{BASE}.toml").read_text()
    edited = edit(text)
    assert edited != text, "the edit did not apply"
    path = tmp_path / "broken.toml"
    path.write_text(edited)
    for load in (load_scenario, load_flight_plan):
        if load not in OWNERS[owner]:
            load(path)  # the other side's table: not this loader's to judge
            continue
        with pytest.raises(ConfigError) as exc:
            load(path)
        msg = str(exc.value)
        assert str(path) in msg
        assert repr(key) in msg or f".{key}" in msg, msg
        assert fragment in msg, msg


@pytest.mark.parametrize("load", [load_scenario, load_flight_plan])


def test_missing_file_names_the_file(tmp_path, load):
    path = tmp_path / "nowhere.toml"
    with pytest.raises(ConfigError, match="nowhere.toml"):
        load(path)


def test_gusts_add_to_the_turbulence(tmp_path):
    text = (scenarios_dir() / "scenario4.toml").read_text() + """
[[wind.gusts]]
amplitude_m_s = 6.0
start_s = 10.0
duration_s = 4.0
direction_rad = 1.5707963267948966
"""
    path = tmp_path / "gusty.toml"
    path.write_text(text)
    s = load_scenario(path)
    wind = build_sources(s, np.random.default_rng(s.seed)).wind
    plain = build_sources(load_scenario("scenario4"), np.random.default_rng(s.seed)).wind
    assert isinstance(wind, SumWind) and isinstance(wind.sources[1], Gust)
    p = (0.0, 0.0, -100.0)
    assert_allclose(np.subtract(wind.wind_ned(12.0, p), plain.wind_ned(12.0, p)),
                    (0.0, 6.0, 0.0), atol=1e-12)  # gust peak, toward east
    assert_allclose(wind.wind_ned(20.0, p), plain.wind_ned(20.0, p), atol=1e-12)


def test_gust_only_wind(tmp_path):
    text = (scenarios_dir() / "scenario1.toml").read_text().replace(
        '[wind]\nkind = "none"',
        '[wind]\nkind = "gust"\n\n[[wind.gusts]]\namplitude_m_s = 2.0\nstart_s = 0.0\n'
        'duration_s = 2.0\ndirection_rad = 0.0')
    path = tmp_path / "gust.toml"
    path.write_text(text)
    wind = build_sources(load_scenario(path), np.random.default_rng(0)).wind
    assert isinstance(wind, Gust)
    assert_allclose(wind.wind_ned(1.0, (0.0, 0.0, -100.0)), (2.0, 0.0, 0.0), atol=1e-12)
