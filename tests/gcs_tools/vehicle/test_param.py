"""gcs_tools.vehicle.param (glmav-gcs param list | get | set) against the autopilot's real
GcsSurface in memory (the gcs_client fixture): the aligned listing in index order, a read, an
accepted and a refused set, and the usage errors that exit 2 before any link is opened."""

from __future__ import annotations

import pytest

from gcs_tools.vehicle import commands as cm
from gcs_tools.vehicle import param as gp
from gcs_tools.vehicle.messages import f32_text, float32

SPEC = "udpin:127.0.0.1:45998"  # never opened: connect is the in-memory vehicle here


@pytest.fixture
def vehicle(gcs_client, monkeypatch):
    c, link, surface, fm = gcs_client
    calls = []

    def connect(spec, timeout, *, target_system=None):
        calls.append(spec)
        c.wait_heartbeat(timeout)
        return c

    monkeypatch.setattr(cm, "connect", connect)
    return surface, fm, calls


def test_format_params_pads_names_and_prints_real32():
    assert gp.format_params({"A": 1.0, "LONG_NAME": float32(0.1), "B": -2.5}) == [
        "A         1", "LONG_NAME 0.1", "B         -2.5"]
    assert gp.format_params({}) == []


def test_list_prints_every_parameter_in_index_order(vehicle, capsys):
    surface, _, _ = vehicle
    assert gp.main(["list", "--connect", SPEC]) == 0
    lines = capsys.readouterr().out.splitlines()
    names = surface.params.names
    assert [line.split()[0] for line in lines] == names
    width = max(map(len, names))
    for line, name in zip(lines, names, strict=True):
        assert line == f"{name:<{width}} {f32_text(float32(surface.params.value(name)))}"


def test_get_and_set(vehicle, capsys):
    _, fm, _ = vehicle
    assert gp.main(["get", "wp_speed_m_s", "--connect", SPEC]) == 0
    assert capsys.readouterr().out == f"{f32_text(float32(fm.config.wp_speed_m_s))}\n"
    assert gp.main(["set", "wp_speed_m_s", "1.5", "--connect", SPEC]) == 0
    assert capsys.readouterr().out == "WP_SPEED_M_S = 1.5\n"
    assert fm.config.wp_speed_m_s == 1.5


def test_a_refused_set_exits_1_and_the_vehicle_keeps_its_value(vehicle, capsys):
    _, fm, _ = vehicle
    assert gp.main(["set", "WP_SPEED_M_S", "50", "--connect", SPEC]) == 1
    cap = capsys.readouterr()
    assert cap.out == "" and cap.err.count("\n") == 1
    assert cap.err.startswith("glmav-gcs: WP_SPEED_M_S = 50 refused, vehicle kept 1")
    assert "<= 20 m/s" in cap.err and fm.config.wp_speed_m_s == 1.0


@pytest.mark.parametrize("argv, message", [
    (["get"], "usage: param get NAME"),
    (["set", "X"], "usage: param set NAME VALUE"),
    (["list", "X"], "usage: param list"),
    (["show"], "invalid choice: 'show'"),
    (["set", "WP_SPEED_M_S", "nan"], "VALUE: must be finite, got 'nan'"),
    (["set", "WP_SPEED_M_S", "1e39"], "1e+39 does not fit a REAL32 parameter"),
    (["get", "X" * 17], "X" * 17),
])
def test_bad_usage_exits_2_and_opens_nothing(vehicle, capsys, argv, message):
    _, _, calls = vehicle
    assert gp.main([*argv, "--connect", SPEC]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and message in cap.err and cap.err.count("\n") == 1, cap.err
    assert calls == []
