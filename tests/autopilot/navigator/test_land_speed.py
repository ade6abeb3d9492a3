"""LAND descends at PX4's MPC_LAND_SPEED default, 0.7 m/s (parameter LAND_SPEED_M_S, alias
MPC_LAND_SPEED): from a 5 m hover the reference's descent peaks at exactly that speed and passes
the land detector's 0.3 m after the distance over the speed plus at most the prefilter's lag
(< 0.4 s, as in tests/autopilot/commander/test_px4_parity.py)."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose

from autopilot.commander.config import FlightConfig
from autopilot.mavlink.params import PX4_ALIASES
from tests.autopilot.commander.test_px4_parity import hovering
from tests.gcs_surface import Link, M, make, meas, of_type, step

DT = 0.02


def test_land_speed_default_is_px4s_mpc_land_speed():
    assert FlightConfig().land_speed_m_s == 0.7
    assert PX4_ALIASES["MPC_LAND_SPEED"] == "land_speed_m_s"
    surface, fm = make()
    values = of_type(Link().send(surface, M.MAVLink_param_request_list_message(1, 1)),
                     "PARAM_VALUE")
    by_name = {v.param_id: v.param_value for v in values}
    assert by_name["MPC_LAND_SPEED"] == by_name["LAND_SPEED_M_S"] == np.float32(0.7)


def test_land_from_5_m_descends_at_0_7_m_s():
    fm, t, p = hovering(5.0)
    assert fm.land(t).ok
    v = (0.0, 0.0, 0.0)
    vz, t_low = [], None
    for k in range(int(30.0 / DT)):
        tk = t + (k + 1) * DT
        ref = step(fm, meas(tk, p, v))
        if ref is None:
            break
        p, v = ref.p[0], ref.p[1]
        vz.append(v[2])
        if t_low is None and p[2] >= -0.3:
            t_low = tk - t
    assert_allclose(max(vz), 0.7, rtol=1e-9)
    ideal = (5.0 - 0.3) / 0.7
    assert ideal <= t_low <= ideal + 0.4
    assert not fm.armed()  # touchdown detected, disarmed
