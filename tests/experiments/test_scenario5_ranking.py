"""The scenario-5 ranking that docs/scenario5.md reports, where it is robust.

Every registered law flies Scenario 2 (the paper trajectory under the Eq. 47 loads: 1 N +
0.2 sin(0.5 t) N per NED axis, 1.5 + 0.3 sin(0.5 t) mN m per FRD axis) for 20 s in process
(experiments.closed_loop, the same loop as ``glmav-paper scenario5``), metrics over 10-20 s.
Measured (RMS / max position error, m): robust 0.0159 / 0.024, ftdo 0.0165 / 0.025,
indi 0.0156 / 0.023, leso 0.064 / 0.097, pid 0.52 / 0.78, se3 2.17 / 2.48, paper 3.63 / 4.46.

Asserted: the three laws that reject the loads (robust's extended observer, ftdo's finite-time
observer, indi's measured acceleration) within a few centimetres and with no mean offset; leso
behind them (its linear observer lags the 0.5 rad/s sine), the PID's integrators behind leso;
se3, which has no integral action and no disturbance estimate, at the linear offset of the
constant load, |F| / (m kx) per axis (a known answer); and the paper law with its published gains
further off still (never within 2 m: the published gains' offset, docs/paper-law.md), while the
same law with the project's gains (robust) is among the best.
"""

from __future__ import annotations

import numpy as np
import pytest

from autopilot.control import registry
from autopilot.navigation.flight_plan import load_flight_plan
from autopilot.vehicle import load_nominal_vehicle
from experiments.closed_loop import record_metrics, run_closed_loop
from sitl.scenario import load_scenario
from sitl.vehicle import load_true_vehicle

pytestmark = pytest.mark.slow

DURATION_S, AFTER_S = 20.0, 10.0
REJECTING = ("robust", "ftdo", "indi")
LAWS = ("paper", "robust", "leso", "ftdo", "pid", "indi", "se3")


@pytest.fixture(scope="module")
def flights():
    vn, vt = load_nominal_vehicle(), load_true_vehicle()
    out = {}
    for name in LAWS:
        rec = run_closed_loop(load_scenario("scenario2"), load_flight_plan("scenario2"),
                              registry.build(name, vn), duration_s=DURATION_S,
                              vehicle_true=vt, vehicle_nominal=vn)
        w = rec.t >= AFTER_S
        e = rec.p[w] - rec.p_d[w]
        out[name] = {"m": record_metrics(rec, after_s=AFTER_S), "e": e,
                     "finite": bool(np.isfinite(rec.x).all())}
    return out


def test_every_registered_law_is_in_the_comparison():
    assert set(registry.names()) == set(LAWS)


@pytest.mark.parametrize("name", LAWS)
def test_every_law_flies_scenario2_finite_unsaturated_unguarded(flights, name):
    f = flights[name]
    assert f["finite"]
    assert f["m"]["saturation_fraction"] == 0.0 and f["m"]["singular_fraction"] == 0.0


@pytest.mark.parametrize("name", REJECTING)
def test_the_rejecting_laws_hold_the_loads_within_centimetres_without_offset(flights, name):
    m, e = flights[name]["m"], flights[name]["e"]
    assert m["rms_position_error_m"] < 0.025
    assert m["max_position_error_m"] < 0.04
    assert np.abs(e.mean(axis=0)).max() < 0.01  # no steady offset per axis


def test_the_ranking(flights):
    rms = {n: flights[n]["m"]["rms_position_error_m"] for n in LAWS}
    best_three = max(rms[n] for n in REJECTING)
    # leso's linear observer lags the sine: measured 4x the rejecting laws
    assert rms["leso"] > 2.0 * best_three and rms["leso"] < 0.1
    # the PID rejects only through its integrators: measured 8x leso
    assert rms["pid"] > 4.0 * rms["leso"]
    assert rms["pid"] < rms["se3"] < rms["paper"]


def test_se3_sits_at_the_linear_offset_of_the_constant_load(flights):
    """No integral action: the constant 1 N per axis is balanced by m kx e, e = 1 / (m kx)."""
    vn = load_nominal_vehicle()
    kx = registry.build("se3", vn).gains.kx_per_s2
    offset = 1.0 / (vn.mass_kg * kx)  # 1.22 m per axis; measured mean 1.225, 1.257, 1.249
    np.testing.assert_allclose(flights["se3"]["e"].mean(axis=0), offset, rtol=0.06)


def test_the_published_gains_leave_metres_where_the_project_gains_leave_centimetres(flights):
    e = flights["paper"]["e"]
    assert np.linalg.norm(e, axis=1).min() > 2.0  # measured 2.6 m: an offset, not a transient
    assert flights["paper"]["m"]["rms_position_error_m"] > 100.0 * flights["robust"]["m"][
        "rms_position_error_m"]
