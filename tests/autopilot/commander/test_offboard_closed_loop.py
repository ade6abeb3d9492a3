"""The offboard shaping flown in the closed loop: the full model (sitl.runtime.SimCore, ground
scenario) and the autopilot core with the robust preset and the default FlightConfig, joined in
one process, a 20 Hz position stream. Issue 14's targets: a 2 m step within 10 cm in <= 3 s and
a 5 m climb within 10 cm in <= 4 s of simulated time, overshoot <= 10 cm - with the allocation
never saturating, the swashplate below half its 15 deg and the rotors below 60 % of their
maximum speed (the margins docs/mavlink.md "Setpoint shaping" states)."""

from __future__ import annotations

import numpy as np
import pytest

from autopilot.commander.config import FlightConfig
from autopilot.commander.modes import FlightManager, Mode
from autopilot.control.gains import load_gains
from autopilot.navigation.flight_plan import load_flight_plan
from autopilot.runtime import AutopilotCore
from glmav.params import load_vehicle
from sitl.runtime import SimCore
from sitl.scenario import load_scenario

pytestmark = pytest.mark.slow
STEPS = [((0.0, 0.0, -5.0), 7.0), ((2.0, 0.0, -5.0), 4.5), ((0.0, 0.0, -10.0), 5.0)]


@pytest.fixture(scope="module")
def flight():
    vt, vn = load_vehicle(), load_vehicle(nominal=True)
    gains = load_gains("robust")
    sim = SimCore(load_scenario("ground"), vt, dt_s=1.0 / gains.rate_hz)
    fm = FlightManager(FlightConfig())
    ap = AutopilotCore(vn, gains, fm, load_flight_plan("ground").home.geodetic_rad())
    rows, seg, t_seg, t_sp = [], 0, None, 0.0
    while True:
        m = sim.measurement()
        t = m.t_s
        if t_seg is None and t >= 0.5:
            fm.offboard_setpoint(t, STEPS[0][0], None, None, 0.0, None)
            assert fm.arm(t).ok and fm.set_mode(Mode.OFFBOARD, t).ok
            t_seg = t
        if t_seg is not None:
            if t - t_seg >= STEPS[seg][1]:
                seg, t_seg = seg + 1, t
                if seg == len(STEPS):
                    break
            if t >= t_sp:
                fm.offboard_setpoint(t, STEPS[seg][0], None, None, 0.0, None)
                t_sp = t + 0.05
        sim.u = ap.control(m)
        out = ap.output
        rows.append((t, seg if t_seg is not None else -1, *sim.x[0:3], *sim.u,
                     float(out is not None and out.saturation.any)))
        sim.step()
    return np.array(rows), vt


@pytest.mark.parametrize("seg, limit_s", [(1, 3.0), (2, 4.0)])
def test_step_and_climb_meet_the_targets_in_the_closed_loop(flight, seg, limit_s):
    a, _ = flight
    rows = a[a[:, 1] == seg]
    t = rows[:, 0] - rows[0, 0]
    p = rows[:, 2:5]
    target = np.array(STEPS[seg][0])
    start = np.array(STEPS[seg - 1][0])
    err = np.linalg.norm(p - target, axis=1)
    outside = np.nonzero(err >= 0.1)[0]
    assert outside[-1] + 1 < len(t)
    assert t[outside[-1] + 1] <= limit_s
    u = (target - start) / np.linalg.norm(target - start)
    assert float(np.max((p - target) @ u)) <= 0.1  # overshoot
    assert err[-1] < 0.02


def test_the_vehicle_stays_inside_its_margins(flight):
    a, vt = flight
    flying = a[a[:, 1] >= 0]
    assert flying[:, 9].max() == 0.0  # no allocation saturation
    assert np.abs(flying[:, 7:9]).max() <= 0.5 * vt.delta_max_rad
    assert flying[:, 5].max() <= 0.6 * vt.omega1_max_rad_s
    assert flying[:, 6].max() <= 0.6 * vt.omega2_max_rad_s
    assert np.isfinite(flying[:, 2:5]).all()
