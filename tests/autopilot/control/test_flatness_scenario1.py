"""Flatness feed-forward in Scenario 1 (no loads): the baselines track the reference to < 1 mm.

Known answer: the paper trajectory is C4 (jerk and snap continuous), so the flatness map
(autopilot.control.flatness) gives the attitude, rates and angular accelerations that fly it
exactly on the nominal model; what remains is the settling tail of the initial 1.73 m step and
the unmodelled drag (estimated by the leso/ftdo observers, fed forward from the nominal model
by se3; the PID holds its velocity integrator until it first reaches the reference and feeds the
nominal drag forward). RMS position error over 10-20 s (the first move and its hold; the whole
40 s flight: leso 0.54 mm, ftdo 0.22 mm, se3 0.66 mm, pid 0.8 mm, docs/baselines.md). The same
laws without the feed-forward (preset key ``feedforward = "none"``) lag by centimetres, as before
it existed.
"""

from __future__ import annotations

import dataclasses

import pytest

from autopilot.control import registry
from autopilot.navigation.flight_plan import load_flight_plan
from autopilot.vehicle import load_nominal_vehicle
from experiments.closed_loop import record_metrics, run_closed_loop
from sitl.scenario import load_scenario

pytestmark = pytest.mark.slow

VN = load_nominal_vehicle()


def _rms(law) -> float:
    rec = run_closed_loop(load_scenario("scenario1"), load_flight_plan("scenario1"), law,
                          duration_s=20.0)
    m = record_metrics(rec)
    assert m["saturation_fraction"] == 0.0
    return m["rms_position_error_m"]


@pytest.mark.parametrize("name", ["leso", "ftdo", "se3"])
def test_flatness_feedforward_tracks_scenario1_within_a_millimetre(name):
    assert _rms(registry.build(name, VN)) < 1e-3


@pytest.mark.parametrize("name", ["leso", "pid"])
def test_without_the_feedforward_the_lag_returns(name):
    g = dataclasses.replace(registry.load_preset(name), feedforward="none")
    assert _rms(registry.build_with_gains(name, VN, g)) > 1e-2


def _rms_40s(gains) -> float:
    """RMS position error after 10 s of the whole 40 s Scenario 1 (the scenario5 table's)."""
    rec = run_closed_loop(load_scenario("scenario1"), load_flight_plan("scenario1"),
                          registry.build_with_gains("pid", VN, gains))
    m = record_metrics(rec)
    assert m["saturation_fraction"] == 0.0
    return m["rms_position_error_m"]


def test_pid_tracks_scenario1_within_a_millimetre():
    """The PID with its start-up integrator hold and drag feed-forward (docs/baselines.md):
    measured 0.8 mm after 10 s."""
    assert _rms_40s(registry.load_preset("pid")) <= 1e-3


@pytest.mark.parametrize("changes, floor", [
    (dict(velint_hold_s=0.0), 2e-3),  # the initial convergence winds the integrator: 3.4 mm
    (dict(drag_feedforward=False), 1e-3),  # the integrator removes the drag slowly: 1.3 mm
])
def test_pid_needs_both_the_hold_and_the_drag_feedforward(changes, floor):
    g = dataclasses.replace(registry.load_preset("pid"), **changes)
    assert _rms_40s(g) > floor
