"""The INDI law flies the paper's Scenarios 1 and 2 in one process (40 s each, 1 kHz).

Known answers: with no disturbance (Scenario 1) the flatness feedforward and the nominal inverse
leave nothing to the feedback but the initial 1.7 m step, so after it (t >= 10 s) the RMS
position error is at most 1 mm (0.15 mm measured), with the fair procedure's settling time
(the robust preset's 3.40 s within 10 %) and no actuator saturation. Under the Eq. 47 loads
(Scenario 2) the error stays bounded: 1.6 cm RMS measured, asserted below 3 cm (the residual is
the attitude loop's lag behind the tilt that the loads' 0.5 rad/s variation asks for, not an
offset: the constant part is removed, tests/autopilot/control/test_indi.py).
"""

from __future__ import annotations

import pytest

from autopilot.control import registry
from autopilot.navigation.flight_plan import load_flight_plan
from autopilot.vehicle import load_nominal_vehicle
from experiments.closed_loop import record_metrics, run_closed_loop
from sitl.scenario import load_scenario

pytestmark = pytest.mark.slow


def _fly(scenario: str) -> dict:
    law = registry.build("indi", load_nominal_vehicle())
    rec = run_closed_loop(load_scenario(scenario), load_flight_plan(scenario), law)
    return record_metrics(rec, after_s=10.0)


def test_scenario1_tracks_to_a_millimetre():
    m = _fly("scenario1")
    assert m["rms_position_error_m"] <= 1e-3, m
    assert m["settling_time_5pct_s"] == pytest.approx(3.40, rel=0.10)
    assert m["saturation_fraction"] == 0.0
    assert m["singular_fraction"] == 0.0


def test_scenario2_stays_bounded_under_the_eq47_loads():
    m = _fly("scenario2")
    print(f"indi, Scenario 2: RMS {m['rms_position_error_m'] * 100:.2f} cm, max "
          f"{m['max_position_error_m'] * 100:.2f} cm after 10 s")
    assert m["rms_position_error_m"] < 0.03, m
    assert m["max_position_error_m"] < 0.05, m
    assert m["saturation_fraction"] == 0.0
