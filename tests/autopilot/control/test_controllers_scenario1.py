"""Every registered controller settles in Scenario 1 (no loads), in one process.

Known answer: the fair tuning procedure (experiments.tuning, docs/controllers.md) set every
baseline's 5 % settling time to the robust preset's (3.40 s) within its 10 % acceptance band,
with no actuator saturation; flown here over the first 15 s (settled for good means inside the
band to the last sample). The paper law's presets settle too, faster or slower.
"""

from __future__ import annotations

import pytest

from autopilot.control import registry
from autopilot.navigation.flight_plan import load_flight_plan
from experiments.closed_loop import record_metrics, run_closed_loop
from glmav.params import load_vehicle
from sitl.scenario import load_scenario

pytestmark = pytest.mark.slow

ROBUST_SETTLING_S = 3.40  # the tuning target (robust preset, Scenario 1, 40 s flight)


def _fly(name: str) -> dict:
    law = registry.build(name, load_vehicle(nominal=True))
    rec = run_closed_loop(load_scenario("scenario1"), load_flight_plan("scenario1"), law,
                          duration_s=15.0)
    return record_metrics(rec)


@pytest.mark.parametrize("name", registry.names())
def test_controller_settles_in_scenario1(name):
    m = _fly(name)
    ts = m["settling_time_5pct_s"]
    assert ts == ts and 0.0 < ts < 10.0, ts  # settled (not NaN), within the first 10 s
    assert m["singular_fraction"] == 0.0
    if name in registry.RECONSTRUCTIONS or name == "robust":
        assert ts == pytest.approx(ROBUST_SETTLING_S, rel=0.10)
        assert m["saturation_fraction"] == 0.0
        assert m["rms_position_error_m"] < 0.05
