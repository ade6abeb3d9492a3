"""PX4 parity of the flight modes (issue 14), on the in-memory perfect-tracking plant of
tests/gcs_surface (position = reference): takeoff in the air (PX4 v1.14 navigator
takeoff.cpp semantics), return to launch and its phases, the link failsafes' selectable actions,
DO_CHANGE_SPEED overrides, pause / continue, and the offboard step shaping targets (a 2 m step
within 10 cm in <= 3 s, a 5 m climb in <= 4 s, overshoot <= 10 cm)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from autopilot.commander.config import FlightConfig
from autopilot.commander.landed import Landed
from autopilot.commander.modes import FlightManager, Mode
from tests.gcs_surface import fly, meas, step


def hovering(alt=10.0, config=None):
    """Armed, taken off to ``alt`` and holding there; returns (fm, t, p)."""
    fm = FlightManager(config or FlightConfig())
    step(fm, meas(0.0))
    assert fm.arm(0.0).ok and fm.takeoff(0.0, alt).ok
    t, p, _, _ = fly(fm, 0.02, 30.0)
    assert fm.mode == Mode.HOLD and fm.landed == Landed.IN_AIR
    assert_allclose(p, (0.0, 0.0, -alt), atol=0.01)
    fm.pop_events()
    return fm, t, p


def texts(fm):
    return [e.text for e in fm.pop_events()]


def test_takeoff_nan_in_the_air_is_current_altitude_plus_takeoff_alt():
    fm, t, p = hovering(10.0)
    assert fm.takeoff(t, math.nan).ok
    t, p, refs, _ = fly(fm, t + 0.02, t + 20.0, p0=p)
    assert fm.mode == Mode.HOLD
    assert_allclose(p[2], -(10.0 + fm.config.takeoff_alt_m), atol=0.01)
    assert min(-r.p[0][2] for r in refs) >= 10.0 - 1e-9  # never below where it was
    assert "Using default takeoff altitude: 2.5 m" in texts(fm)


@pytest.mark.parametrize("alt", [2.5, 9.0, math.nan])
def test_takeoff_never_descends(alt):
    fm, t, p = hovering(10.0)
    fm.config = dataclasses.replace(fm.config)  # same config
    res = fm.takeoff(t, alt)
    assert res.ok
    t, p, refs, _ = fly(fm, t + 0.02, t + 15.0, p0=p)
    alts = [-r.p[0][2] for r in refs]
    assert min(alts) >= 10.0 - 1e-9, min(alts)
    if not math.isnan(alt):
        assert "Already higher than takeoff altitude" in texts(fm)
        assert_allclose(p[2], -10.0, atol=1e-6)
    assert fm.mode == Mode.HOLD


def test_takeoff_on_the_ground_nan_uses_the_parameter():
    fm = FlightManager(FlightConfig(takeoff_alt_m=3.0))
    step(fm, meas(0.0))
    assert fm.arm(0.0).ok and fm.takeoff(0.0, math.nan).ok
    _, p, _, _ = fly(fm, 0.02, 20.0)
    assert_allclose(p, (0.0, 0.0, -3.0), atol=0.01)


def rtl_flight(fm, t, p, t_end):
    """Fly until t_end, recording (t, p, mode, phase)."""
    log = []
    dt = 0.02
    v = (0.0, 0.0, 0.0)
    for k in range(int(round((t_end - t) / dt))):
        tk = t + (k + 1) * dt
        ref = step(fm, meas(tk, p, v))
        if ref is not None:
            p, v = ref.p[0], ref.p[1]
        log.append((tk, p, fm.mode, fm.rtl.phase, fm.armed()))
        if not fm.armed():
            break
    return log


def test_rtl_climbs_flies_home_descends_lands_and_disarms():
    cfg = FlightConfig(rtl_return_alt_m=12.0, rtl_land_alt_m=2.0)
    fm, t, p = hovering(5.0, cfg)
    assert fm.reposition(t, (20.0, -10.0, -5.0), None).ok
    t, p, _, _ = fly(fm, t + 0.02, t + 25.0, p0=p)
    assert_allclose(p, (20.0, -10.0, -5.0), atol=0.01)
    assert fm.return_to_launch(t).ok and fm.mode == Mode.RTL
    log = rtl_flight(fm, t, p, t + 6.0)
    assert fm.rtl.phase == "home"
    assert fm.set_mode(Mode.RTL, log[-1][0]).ok and fm.rtl.phase == "home"  # not restarted
    log += rtl_flight(fm, log[-1][0], log[-1][1], t + 120.0)
    phases = [x[3] for x in log]
    seen = [ph for k, ph in enumerate(phases) if ph and (k == 0 or ph != phases[k - 1])]
    assert seen == ["climb", "home", "descend", "land"]
    climb = np.array([x[1] for x in log if x[3] == "climb"])
    assert_allclose(climb[:, :2], np.tile((20.0, -10.0), (len(climb), 1)), atol=0.05)
    home = np.array([x[1] for x in log if x[3] == "home"])
    assert np.all(-home[:, 2] >= 12.0 - 0.5)  # at the return altitude (acceptance 0.5 m)
    t_end, p_end, mode, _, armed = log[-1]
    assert not armed and mode == Mode.HOLD  # landed and disarmed
    assert_allclose(p_end[:2], (0.0, 0.0), atol=0.05)
    ev = texts(fm)
    assert "Mode RTL" in ev and "Landing detected" in ev and "Disarmed: landed" in ev


def test_rtl_above_the_return_altitude_does_not_climb_or_descend_first():
    cfg = FlightConfig(rtl_return_alt_m=8.0)
    fm, t, p = hovering(15.0, cfg)
    assert fm.reposition(t, (30.0, 0.0, -15.0), None).ok
    t, p, _, _ = fly(fm, t + 0.02, t + 20.0, p0=p)
    assert fm.set_mode(Mode.RTL, t).ok
    log = rtl_flight(fm, t, p, t + 5.0)
    assert [x[3] for x in log][-1] == "home"
    assert_allclose([-x[1][2] for x in log], 15.0, atol=1e-6)
    assert 5.0 < log[-1][1][0] < 29.0  # on its way home


def test_rtl_on_the_ground_is_refused():
    fm = FlightManager()
    step(fm, meas(0.0))
    assert fm.arm(0.0).ok
    res = fm.return_to_launch(0.1)
    assert not res.ok and not res.bad_param and fm.mode == Mode.HOLD


def stream_then_stop(fm, t, p, sp, t_stream):
    """Enter OFFBOARD holding ``sp`` and stream it until ``t_stream``, then stop."""
    assert fm.offboard_setpoint(t, sp, None, None, 0.0, None).ok
    assert fm.set_mode(Mode.OFFBOARD, t).ok
    v = (0.0, 0.0, 0.0)
    dt = 0.02
    for k in range(int(round((t_stream - t) / dt))):
        tk = t + (k + 1) * dt
        fm.offboard_setpoint(tk, sp, None, None, 0.0, None)
        ref = step(fm, meas(tk, p, v))
        p, v = ref.p[0], ref.p[1]
    return tk, p


@pytest.mark.parametrize("code, mode", [(0.0, Mode.HOLD), (5.0, Mode.HOLD), (3.0, Mode.RTL),
                                        (4.0, Mode.LAND)])
def test_offboard_loss_action(code, mode):
    fm, t, p = hovering(5.0, FlightConfig(offb_loss_act=code, rtl_return_alt_m=10.0))
    t, p = stream_then_stop(fm, t, p, (3.0, 0.0, -5.0), t + 5.0)
    fly(fm, t + 0.02, t + fm.config.offboard_loss_s + 0.1, p0=p)
    assert fm.mode == mode
    ev = texts(fm)
    word = {Mode.HOLD: "holding", Mode.RTL: "returning", Mode.LAND: "landing"}[mode]
    assert f"Failsafe: offboard lost, {word}" in ev


@pytest.mark.parametrize("code, mode", [(1.0, Mode.HOLD), (2.0, Mode.RTL), (3.0, Mode.LAND)])
def test_gcs_loss_action(code, mode):
    fm, t, p = hovering(5.0, FlightConfig(gcs_timeout_s=1.0, gcs_loss_act=code))
    fm.gcs_heartbeat(t)
    fly(fm, t + 0.02, t + 1.2, p0=p)
    assert fm.mode == mode
    assert any(x.startswith("Failsafe: GCS link lost") for x in texts(fm))


@pytest.mark.parametrize("key, value", [("gcs_loss_act", 0.0), ("gcs_loss_act", 4.0),
                                        ("offb_loss_act", 1.0), ("offb_loss_act", 2.5)])
def test_loss_action_codes_are_validated(key, value):
    with pytest.raises(ValueError, match=key):
        FlightConfig(**{key: value}).validate()


def test_change_speed_overrides_the_cruise_speed_until_reset():
    fm, t, p = hovering(5.0)
    assert fm.change_speed(t, 1, 0.5).ok
    assert fm.reposition(t, (10.0, 0.0, -5.0), None).ok
    t, p, refs, _ = fly(fm, t + 0.02, t + 30.0, p0=p)
    speeds = [math.hypot(*r.p[1][:2]) for r in refs]
    assert max(speeds) <= 0.5 + 1e-9 and max(speeds) > 0.49
    assert fm.missions.limits.wp_speed_m_s == 0.5
    assert fm.config.max_speed_m_s == FlightConfig().max_speed_m_s  # the parameter is kept
    assert fm.change_speed(t, 1, -2.0).ok
    assert fm.glide.prefilter.max_speed_m_s == FlightConfig().max_speed_m_s
    assert fm.change_speed(t, 2, 1.0).ok and fm.glide.prefilter.max_climb_m_s == 1.0
    bad = [fm.change_speed(t, 1, 0.0), fm.change_speed(t, 1, 25.0), fm.change_speed(t, 7, 1.0),
           fm.change_speed(t, 1, math.nan)]
    assert all(not r.ok and r.bad_param for r in bad)


def test_pause_holds_and_continue_resumes_rtl():
    fm, t, p = hovering(5.0, FlightConfig(rtl_return_alt_m=20.0))
    assert fm.return_to_launch(t).ok
    t, p, _, _ = fly(fm, t + 0.02, t + 2.0, p0=p)
    assert fm.pause_continue(t, True).ok and fm.mode == Mode.HOLD
    t, p2, refs, _ = fly(fm, t + 0.02, t + 10.0, p0=p)
    assert max(abs(r.p[1][2]) for r in refs[-50:]) < 1e-3  # stopped
    assert fm.pause_continue(t, False).ok and fm.mode == Mode.RTL
    assert not fm.pause_continue(t, False).ok  # nothing paused any more


def settle_time(ts, ps, target, tol):
    """Time after which |p - target| stays below tol (inf if it never does)."""
    err = np.linalg.norm(np.asarray(ps) - np.asarray(target), axis=1)
    out = np.nonzero(err >= tol)[0]
    if len(out) == 0:
        return ts[0]
    if out[-1] + 1 >= len(ts):
        return math.inf
    return ts[out[-1] + 1]


@pytest.mark.parametrize("start, target, limit_s", [
    ((0.0, 0.0, -5.0), (2.0, 0.0, -5.0), 3.0),  # a 2 m step
    ((0.0, 0.0, -5.0), (2.0, 2.0, -5.0), 3.0),  # a 2.8 m diagonal
    ((0.0, 0.0, -5.0), (0.0, 0.0, -10.0), 4.0),  # a 5 m climb
    ((0.0, 0.0, -10.0), (0.0, 0.0, -5.0), 5.0),  # a 5 m descent at MAX_DESCENT_M_S 1.5 m/s
])
def test_offboard_step_shaping_meets_the_px4_like_targets(start, target, limit_s):
    """The default shaping (the reference, i.e. perfect tracking) reaches a 2 m step within 10 cm
    in <= 3 s and a 5 m climb in <= 4 s, overshooting by <= 10 cm, inside the speed limits."""
    fm, t, p = hovering(-start[2])
    assert fm.offboard_setpoint(t, target, None, None, 0.0, None).ok
    assert fm.set_mode(Mode.OFFBOARD, t).ok
    ts, ps, vs = [], [], []
    v = (0.0, 0.0, 0.0)
    t0 = t
    for k in range(int(8.0 / 0.02)):
        tk = t0 + (k + 1) * 0.02
        if k % 2 == 0:  # a 25 Hz stream
            fm.offboard_setpoint(tk, target, None, None, 0.0, None)
        ref = step(fm, meas(tk, p, v))
        p, v = ref.p[0], ref.p[1]
        ts.append(tk - t0)
        ps.append(p)
        vs.append(v)
    assert settle_time(ts, ps, target, 0.1) <= limit_s
    d = np.subtract(target, start)
    u = d / np.linalg.norm(d)
    overshoot = max(float(np.dot(np.subtract(x, target), u)) for x in ps)
    assert overshoot <= 0.1
    vs = np.array(vs)
    c = fm.config
    assert np.linalg.norm(vs, axis=1).max() <= c.max_speed_m_s + 1e-9
    assert -vs[:, 2].min() <= c.max_climb_m_s + 1e-9
    assert vs[:, 2].max() <= c.max_descent_m_s + 1e-9
    if target[2] > start[2]:  # the descent runs at its limit
        assert vs[:, 2].max() > 0.99 * c.max_descent_m_s


def grounded_rtl(fm, t, p, t_end, bias_up_m=0.0):
    """Perfect tracking over a ground at z = 0 (the vehicle stops there), the vehicle
    ``bias_up_m`` above its reference below 4 m (a hover offset, as in ground effect); returns
    the RTL's event (time, position) by text and the last position."""
    dt, v, times = 0.02, (0.0, 0.0, 0.0), {}
    for k in range(int(round((t_end - t) / dt))):
        tk = t + (k + 1) * dt
        ref = step(fm, meas(tk, p, v))
        if ref is not None:
            z = min(ref.p[0][2] - (bias_up_m if ref.p[0][2] > -4.0 else 0.0), 0.0)
            p = (ref.p[0][0], ref.p[0][1], z)
            v = (ref.p[1][0], ref.p[1][1], ref.p[1][2] if z < 0.0 else 0.0)
        for e in fm.pop_events():
            times.setdefault(e.text, (tk, p))
        if not fm.armed():
            break
    return times, p


def trapezoid_time(dist, s, v, a):
    """When a rest-to-rest trapezoidal profile over ``dist`` (speed v, acceleration a) first
    passes ``s``."""
    d_acc = min(v * v / (2 * a), dist / 2)
    v_top = math.sqrt(2 * a * d_acc)
    if s <= d_acc:
        return math.sqrt(2 * s / a)
    t_acc, d_brk_start = v_top / a, dist - d_acc
    if s <= d_brk_start:
        return t_acc + (s - d_acc) / v_top
    ds = s - d_brk_start  # v_top t - a t^2 / 2 = ds
    return t_acc + (d_brk_start - d_acc) / v_top + (v_top - math.sqrt(v_top ** 2 - 2 * a * ds)) / a


@pytest.mark.parametrize("descent, land_speed", [(1.5, 0.5), (3.0, 0.7), (1.0, 0.7)])
def test_rtl_descends_at_the_descent_limit_then_lands_at_the_land_speed(descent, land_speed):
    """PX4: down to RTL_DESCEND_ALT at MPC_Z_VEL_MAX_DN, then MPC_LAND_SPEED to the ground.
    Known answers: the descent phase lasts as a trapezoidal profile (MAX_DESCENT_M_S,
    MAX_ACCEL_M_S2) over the 7.5 m takes to come within the 0.5 m acceptance, plus the
    prefilter's smoother lag (< 0.4 s); the landing (altitude at its start) / land_speed plus
    the land detector's LAND_T_S (1 s), less what braking from the descent speed saves
    (d_brake / land_speed - t_brake) and plus at most the smoother's lag."""
    cfg = FlightConfig(rtl_return_alt_m=10.0, rtl_land_alt_m=2.5, max_descent_m_s=descent,
                       land_speed_m_s=land_speed)
    fm, t, p = hovering(10.0, cfg)
    assert fm.return_to_launch(t).ok
    times, p = grounded_rtl(fm, t, p, t + 120.0)
    assert not fm.armed()
    t_descend = times["RTL: land"][0] - times["RTL: descend"][0]
    a = cfg.max_accel_m_s2
    ideal = trapezoid_time(7.5, 7.5 - cfg.accept_radius_m, descent, a)
    assert ideal <= t_descend <= ideal + 0.4, (t_descend, ideal)
    alt_land = -times["RTL: land"][1][2]
    assert 2.5 <= alt_land <= 2.5 + cfg.accept_radius_m
    t_land = times["Landing detected"][0] - times["RTL: land"][0]
    t_brake = (descent - land_speed) / a
    saved = (descent ** 2 - land_speed ** 2) / (2 * a) / land_speed - t_brake
    ideal_land = alt_land / land_speed + cfg.land_t_s
    assert ideal_land - saved - 0.05 <= t_land <= ideal_land + 0.4, (t_land, ideal_land)
    assert_allclose(p, (0.0, 0.0, 0.0), atol=1e-6)


def test_rtl_descent_ends_when_the_reference_arrives_though_the_vehicle_hovers_above():
    """A vehicle that hovers 0.8 m above its reference (more than the 0.5 m acceptance) still
    lands: the descent is over once its reference has arrived and stopped (it used to wait
    for the vehicle to come within the acceptance radius, i.e. forever)."""
    cfg = FlightConfig(rtl_return_alt_m=10.0, rtl_land_alt_m=2.5)
    fm, t, p = hovering(10.0, cfg)
    assert fm.return_to_launch(t).ok
    times, p = grounded_rtl(fm, t, (p[0], p[1], p[2] - 0.8), t + 120.0, bias_up_m=0.8)
    assert not fm.armed() and "Disarmed: landed" in times
    t_descend = times["RTL: land"][0] - times["RTL: descend"][0]
    full = trapezoid_time(7.5, 7.5, 1.5, cfg.max_accel_m_s2)  # the reference's whole profile
    assert full <= t_descend <= full + 1.5, t_descend  # + the smoother settling to 1 mm
    assert_allclose(-times["RTL: land"][1][2], 2.5 + 0.8, atol=1e-3)  # landed from where it was


def test_px4_named_parameters_are_aliases_sharing_the_value():
    """MAVSDK's set_takeoff_altitude / set_return_to_launch_altitude write MIS_TAKEOFF_ALT /
    RTL_RETURN_ALT: each PX4 name is its own entry (own index, in the list) with the value of
    the project's parameter; a set of either changes both, answered under the name asked for."""
    from autopilot.mavlink.params import PX4_ALIASES
    from tests.gcs_surface import Link, M, make, of_type

    s, fm = make()
    link = Link()
    values = of_type(link.send(s, M.MAVLink_param_request_list_message(1, 1)), "PARAM_VALUE")
    by_name = {v.param_id: v for v in values}
    assert [v.param_index for v in values] == list(range(len(values)))
    assert all(v.param_count == len(values) for v in values)
    for alias, field in PX4_ALIASES.items():
        assert by_name[alias].param_value == by_name[field.upper()].param_value, alias
    assert by_name["MIS_TAKEOFF_ALT"].param_value == 2.5
    assert by_name["RTL_RETURN_ALT"].param_value == 60.0

    def set_(name, value):
        return of_type(link.send(s, M.MAVLink_param_set_message(
            1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)), "PARAM_VALUE")

    got = set_("MIS_TAKEOFF_ALT", 4.0)
    assert got[0].param_id == "MIS_TAKEOFF_ALT" and got[0].param_value == 4.0
    assert got[0].param_index == s.params.names.index("MIS_TAKEOFF_ALT")
    assert [(v.param_id, v.param_value) for v in got[1:]] == [("TAKEOFF_ALT_M", 4.0)]
    assert fm.config.takeoff_alt_m == 4.0
    got = set_("RTL_RETURN_ALT_M", 7.0)
    assert got[0].param_id == "RTL_RETURN_ALT_M" and fm.config.rtl_return_alt_m == 7.0
    read = of_type(link.send(s, M.MAVLink_param_request_read_message(1, 1, b"RTL_RETURN_ALT", -1)),
                   "PARAM_VALUE")
    assert [(v.param_id, v.param_value) for v in read] == [("RTL_RETURN_ALT", 7.0)]
    got = set_("NAV_DLL_ACT", 0.0)  # PX4's "disabled": refused here (GCS_TIMEOUT_S 0 is off)
    assert [(v.param_id, v.param_value) for v in got] == [("NAV_DLL_ACT", 1.0)]
    assert fm.config.gcs_loss_act == 1.0
    # the new takeoff altitude is what a NaN takeoff climbs to
    from tests.gcs_surface import fly
    step(fm, meas(0.0))
    assert fm.arm(0.0).ok and fm.takeoff(0.0, math.nan).ok
    _, p, _, _ = fly(fm, 0.02, 20.0)
    assert_allclose(p, (0.0, 0.0, -4.0), atol=0.01)


def rally_item(seq, n, e, alt=8.0):
    from glmav.frames import ned_to_geodetic
    from tests.gcs_surface import HOME, M
    lat, lon, _ = ned_to_geodetic((n, e, -alt), HOME)
    return M.MAVLink_mission_item_int_message(
        1, 1, seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_RALLY_POINT, 0, 1, 0.0,
        0.0, 0.0, 0.0, int(round(math.degrees(lat) * 1e7)), int(round(math.degrees(lon) * 1e7)),
        alt, M.MAV_MISSION_TYPE_RALLY)


def upload_rally(s, points):
    from tests.gcs_surface import Link, M, of_type
    link = Link()
    msgs = link.send(s, M.MAVLink_mission_count_message(1, 1, len(points),
                                                        M.MAV_MISSION_TYPE_RALLY))
    for k, (n, e) in enumerate(points):
        assert of_type(msgs, "MISSION_REQUEST_INT")[-1].seq == k
        msgs = link.send(s, rally_item(k, n, e))
    assert of_type(msgs, "MISSION_ACK")[0].type == M.MAV_MISSION_ACCEPTED


@pytest.mark.parametrize("start, dest, name", [
    ((30.0, 0.0), (25.0, 5.0), "rally point 0"),  # 7.1 m to rally 0, 30 m home, 70 m rally 1
    ((-30.0, 0.0), (-40.0, 0.0), "rally point 1"),
    ((8.0, 0.0), (0.0, 0.0), "home"),  # home 8 m, rally 0 17.5 m
])
def test_rtl_returns_to_the_nearest_of_home_and_the_rally_points(start, dest, name):
    """PX4 v1.14 RTL_TYPE 0: the closest safe point (home or a rally point, horizontally),
    rally points uploaded over MAVLink (mission type RALLY); climbs, flies there, lands there,
    disarms."""
    from tests.gcs_surface import make
    s, fm = make(FlightConfig(rtl_return_alt_m=12.0))
    upload_rally(s, [(25.0, 5.0), (-40.0, 0.0)])
    assert_allclose(fm.rally_ned, [(25.0, 5.0, -8.0), (-40.0, 0.0, -8.0)], atol=0.02)
    step(fm, meas(0.0))
    assert fm.arm(0.0).ok and fm.takeoff(0.0, 10.0).ok
    t, p, _, _ = fly(fm, 0.02, 30.0)
    assert fm.reposition(t, (*start, -10.0), None).ok
    t, p, _, _ = fly(fm, t + 0.02, t + 40.0, p0=p)
    assert_allclose(p, (*start, -10.0), atol=0.01)
    fm.pop_events()
    assert fm.return_to_launch(t).ok
    times, p = grounded_rtl(fm, t, p, t + 200.0)
    assert not fm.armed() and "Disarmed: landed" in times
    assert f"RTL: to {name}" in times
    assert_allclose(p, (*dest, 0.0), atol=0.02)  # degE7 rounding of the rally point: ~1 cm
    assert -times["RTL: home"][1][2] >= 12.0 - 0.5  # climbed to the return altitude first


def test_rtl_without_rally_points_returns_home():
    fm, t, p = hovering(5.0, FlightConfig(rtl_return_alt_m=6.0))
    assert fm.reposition(t, (10.0, 10.0, -5.0), None).ok
    t, p, _, _ = fly(fm, t + 0.02, t + 30.0, p0=p)
    fm.pop_events()
    assert fm.return_to_launch(t).ok
    times, p = grounded_rtl(fm, t, p, t + 200.0)
    assert "RTL: to home" in times and not fm.armed()
    assert_allclose(p, (0.0, 0.0, 0.0), atol=1e-3)  # the landing converges on it


def home_position(s, t):
    from tests.gcs_surface import Link, M, of_type
    got = of_type(Link().send(s, M.MAVLink_command_long_message(
        1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0), t),
        "HOME_POSITION")
    assert len(got) == 1
    return got[0]


def assert_home_at(s, msg, ned):
    """HOME_POSITION says ``ned`` (x, y, z about the origin) and its geodetic position."""
    from glmav.frames import ned_to_geodetic
    lat, lon, alt = ned_to_geodetic(ned, s.home)
    assert_allclose((msg.x, msg.y, msg.z), ned, atol=1e-4)
    assert abs(msg.latitude - round(math.degrees(lat) * 1e7)) <= 1
    assert abs(msg.longitude - round(math.degrees(lon) * 1e7)) <= 1
    assert abs(msg.altitude - round(alt * 1e3)) <= 1


def test_do_set_home_command_current_position_and_location_moves_home_and_rtl():
    """MAV_CMD_DO_SET_HOME: param1 1 = here, 0 = lat/lon/alt (param5/6/7 AMSL). HOME_POSITION
    follows at once and on request; RTL returns to the new home. The local origin stays:
    LOCAL_POSITION_NED keeps its values (PX4 moves home, not the EKF origin)."""
    from glmav.frames import ned_to_geodetic
    from tests.gcs_surface import Link, M, command, make, of_type
    s, fm = make(FlightConfig(rtl_return_alt_m=8.0))
    link = Link()
    assert_home_at(s, home_position(s, 0.0), (0.0, 0.0, 0.0))
    step(fm, meas(0.0))
    assert fm.arm(0.0).ok and fm.takeoff(0.0, 5.0).ok
    t, p, _, _ = fly(fm, 0.02, 20.0)
    assert fm.reposition(t, (20.0, -10.0, -5.0), None).ok
    t, p, _, _ = fly(fm, t + 0.02, t + 30.0, p0=p)
    res, msgs = command(link, s, M.MAV_CMD_DO_SET_HOME, 1, 0, 0, 0, 0, 0, 0, t=t)
    assert res == M.MAV_RESULT_ACCEPTED
    assert_home_at(s, of_type(msgs, "HOME_POSITION")[0], (20.0, -10.0, -5.0))
    assert_allclose(fm.meas.p_ned_m, (20.0, -10.0, -5.0), atol=1e-6)  # the origin stays
    # a location: 15 m south, 5 m east of the origin, at the origin's altitude (AMSL)
    lat, lon, alt = ned_to_geodetic((-15.0, 5.0, 0.0), s.home)
    res, _ = command(link, s, M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, math.degrees(lat),
                     math.degrees(lon), alt, t=t)
    assert res == M.MAV_RESULT_ACCEPTED
    assert_home_at(s, home_position(s, t), fm.home_ned)
    # COMMAND_LONG's float32 degrees: 1 ulp at 47 deg is 3.8e-6 deg = 0.42 m
    assert_allclose(fm.home_ned, (-15.0, 5.0, 0.0), atol=0.45)
    acks = of_type(link.send(s, M.MAVLink_command_int_message(
        1, 1, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 0, 0,
        round(math.degrees(lat) * 1e7), round(math.degrees(lon) * 1e7), alt), t), "COMMAND_ACK")
    assert acks[0].result == M.MAV_RESULT_ACCEPTED
    assert_allclose(fm.home_ned, (-15.0, 5.0, 0.0), atol=0.02)  # degE7: ~1 cm
    res, _ = command(link, s, M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, math.nan, math.nan, 500.0, t=t)
    assert res == M.MAV_RESULT_DENIED
    assert_allclose(fm.home_ned, (-15.0, 5.0, 0.0), atol=0.02)  # unchanged
    fm.pop_events()
    assert fm.return_to_launch(t).ok
    times, p = grounded_rtl(fm, t, p, t + 200.0)
    assert "RTL: to home" in times and not fm.armed()
    assert_allclose(p, (*fm.home_ned[:2], 0.0), atol=1e-3)


def test_do_set_home_mission_item_moves_where_rtl_lands():
    """A DO_SET_HOME item (param1 1: here) in a mission, then NAV_RETURN_TO_LAUNCH: the RTL
    returns to where the item was passed, not to the origin; home's altitude (3 m, the
    vehicle's when it was set) is the reference of the return and descent altitudes."""
    from glmav.mission import MissionStep
    from tests.autopilot.navigation.test_mission_flight_items import run, wp
    steps = [MissionStep("TAKEOFF", (0.0, 0.0, -3.0)), wp(8.0, 0.0, -3.0),
             MissionStep("DO_SET_HOME", (math.nan,) * 3), wp(-6.0, 4.0, -3.0),
             MissionStep("RETURN_TO_LAUNCH", (math.nan,) * 3)]
    fm, events, refs = run(steps, 150.0, FlightConfig(rtl_return_alt_m=4.0))
    texts = [e.text for e in events]
    assert "Mission: home set" in texts and "RTL: to home" in texts
    assert_allclose(fm.home_ned, (8.0, 0.0, -3.0), atol=1e-6)
    assert "Landing detected" in texts and not fm.armed()
    assert_allclose(fm.meas.p_ned_m[:2], (8.0, 0.0), atol=1e-6)
    top = min(r.p[0][2] for _, r in refs if r is not None)
    # RTL_RETURN_ALT above the new home (+ the braking from 3 m/s past the 0.5 m acceptance)
    assert 3.0 + 4.0 - 1e-6 <= -top <= 3.0 + 4.0 + 3.0 ** 2 / (2 * 3.0) - 0.5


def velocity_run(fm, t, p, v_sp, t_end):
    """Stream an OFFBOARD velocity setpoint (no position: not fenced) over a perfect-tracking
    plant until t_end; returns (first (time, position) of each event text, last t, p)."""
    dt, v, times = 0.02, (0.0, 0.0, 0.0), {}
    tk = t
    for k in range(int(round((t_end - t) / dt))):
        tk = t + (k + 1) * dt
        fm.offboard_setpoint(tk, None, v_sp, None, 0.0, None)
        ref = step(fm, meas(tk, p, v))
        if ref is not None:
            p, v = ref.p[0], ref.p[1]
        for e in fm.pop_events():
            times.setdefault(e.text, (tk, p))
        if not fm.armed():
            break
    return times, tk, p


def fly_out(code, config=None, start=(15.0, 0.0), v_sp=(2.0, 0.0, 0.0), t_run=10.0):
    cfg = config or FlightConfig(fence_radius_m=20.0, fence_action=code, rtl_return_alt_m=6.0)
    fm, t, p = hovering(5.0, cfg)
    assert fm.reposition(t, (*start, -5.0), None).ok
    t, p, _, _ = fly(fm, t + 0.02, t + 25.0, p0=p)
    fm.offboard_setpoint(t, None, v_sp, None, 0.0, None)
    assert fm.set_mode(Mode.OFFBOARD, t).ok
    fm.pop_events()
    times, t, p = velocity_run(fm, t, p, v_sp, t + t_run)
    return fm, times, t, p


@pytest.mark.parametrize("code, mode", [(0.0, Mode.OFFBOARD), (1.0, Mode.OFFBOARD),
                                        (2.0, Mode.HOLD), (3.0, Mode.RTL), (5.0, Mode.LAND)])
def test_geofence_breach_by_the_vehicle_takes_gf_action(code, mode):
    """PX4 GF_ACTION: the vehicle (a velocity setpoint, which no fence check stops) crosses the
    20 m fence radius at 2 m/s: 0 nothing, 1 a warning only, 2 HOLD (stops within the braking
    distance v^2 / 2a = 0.67 m, + the smoother's lag), 3 RTL, 5 LAND; each breach reported
    once with the distance."""
    fm, times, t, p = fly_out(code)
    breach = [k for k in times if k.startswith("Geofence:")]
    assert fm.mode == mode
    if code == 0.0:
        assert not breach
        assert p[0] > 20.0 + 2.0  # went on
        return
    assert breach == [breach[0]] and "beyond the 20 m fence radius" in breach[0]
    t_b, p_b = times[breach[0]]
    # the first step out (p_b is the plant one step after the measurement that tripped it)
    assert 20.0 <= math.hypot(p_b[0], p_b[1]) <= 20.0 + 2 * 2.0 * 0.02 + 1e-9
    if code == 1.0:
        assert p[0] > 25.0  # only warned
    if code == 2.0:
        assert "Failsafe: geofence, holding" in times
        assert 20.0 < p[0] <= 20.0 + 4.0 / (2 * 3.0) + 0.5
        assert_allclose(p[1:], (0.0, -5.0), atol=1e-6)
    if code == 3.0:
        assert "Failsafe: geofence, returning" in times and "RTL: to home" in times
    if code == 5.0:
        assert "Failsafe: geofence, landing" in times and p[2] > -5.0 + 1.0  # descending


def test_geofence_breach_terminate_stops_the_motors():
    fm, times, t, p = fly_out(4.0)
    assert "Failsafe: geofence, terminating" in times and not fm.armed()
    assert "Disarmed: flight termination" in times


def test_geofence_breach_of_an_uploaded_exclusion_circle_holds_by_default():
    """The default (PX4 v1.14 GF_ACTION 2, hold) against an uploaded exclusion circle (centre
    10 m north, radius 3 m): flying east into it stops at its edge, within braking distance."""
    from glmav.fence import FenceArea
    assert FlightConfig().fence_action == 2.0
    cfg = FlightConfig(rtl_return_alt_m=6.0)
    fm, t, p = hovering(5.0, cfg)
    fm.set_fence_areas([FenceArea("circle", False, center=(10.0, 0.0), radius_m=3.0)])
    assert fm.reposition(t, (10.0, -8.0, -5.0), None).ok
    t, p, _, _ = fly(fm, t + 0.02, t + 25.0, p0=p)
    fm.offboard_setpoint(t, None, (0.0, 1.0, 0.0), None, 0.0, None)
    assert fm.set_mode(Mode.OFFBOARD, t).ok
    fm.pop_events()
    times, t, p = velocity_run(fm, t, p, (0.0, 1.0, 0.0), t + 12.0)
    assert fm.mode == Mode.HOLD and "Failsafe: geofence, holding" in times
    assert "Geofence: 0.0 m inside fence exclusion circle 0" in times
    assert -3.0 <= p[1] <= -3.0 + 1.0 / (2 * 3.0) + 0.3  # stopped just inside its edge
    # back out (a reposition outside the circle): re-armed, no new breach reported
    assert fm.reposition(t, (10.0, -6.0, -5.0), None).ok
    t, p, _, _ = fly(fm, t + 0.02, t + 10.0, p0=p)
    assert not any(e.text.startswith("Geofence:") for e in fm.pop_events())
    assert not fm.breach.outside
