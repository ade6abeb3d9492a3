"""A law flown directly against the simulator core (no flight manager): the law-bound tests.

``fly(law, scenario, reference, duration_s)`` steps sitl.runtime.SimCore (the full model, the
scenario's loads) and the law at the law's rate, holding each command over one step; returns
the time, the position error p - p_d (NED), the tilt and the saturation flags per step.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from autopilot.control.contract import ControlLaw
from autopilot.vehicle import load_nominal_vehicle
from glmav.signals import Reference
from sitl.runtime import SimCore
from sitl.scenario import LoadsConfig, Scenario, load_scenario
from sitl.vehicle import load_true_vehicle

VEHICLE_TRUE = load_true_vehicle()
VEHICLE_NOMINAL = load_nominal_vehicle()
#: the Scenario 2 start (airborne at 100 m, level, at rest)
START_NED = (0.0, 0.0, -100.0)


class Flight(NamedTuple):
    t: np.ndarray  # (N,)
    err: np.ndarray  # (N, 3) p - p_d, NED, m
    tilt: np.ndarray  # (N,) rad
    saturated: np.ndarray  # (N,) bool: any allocation limit active
    finite: bool  # every command finite


def scenario_with_loads(loads: LoadsConfig | None = None, base: str = "scenario2") -> Scenario:
    """Scenario ``base`` (default: the Eq. 47 loads) with other ``loads`` if given."""
    s = load_scenario(base)
    return s if loads is None else dataclasses.replace(s, loads=loads)


def constant_loads(force_ned_N, moment_frd_Nm) -> LoadsConfig:
    return LoadsConfig("constant", tuple(force_ned_N), tuple(moment_frd_Nm))


def fly(law: ControlLaw, scenario: Scenario, reference: Reference, duration_s: float) -> Flight:
    sim = SimCore(scenario, VEHICLE_TRUE, dt_s=law.dt)
    meas = sim.measurement()
    state = law.initial_state(meas, reference)
    n = int(round(duration_s / law.dt)) + 1
    t, err, tilt, sat = np.empty(n), np.empty((n, 3)), np.empty(n), np.zeros(n, bool)
    pd = reference.p[0]
    finite = True
    for k in range(n):
        meas = sim.measurement()
        state, out = law.update(state, meas, reference)
        p, eta = meas.p_ned_m, meas.eta_rad
        t[k] = meas.t_s
        err[k] = (p[0] - pd[0], p[1] - pd[1], p[2] - pd[2])
        tilt[k] = math.acos(max(-1.0, min(1.0, math.cos(eta[0]) * math.cos(eta[1]))))
        sat[k] = out.saturation.any
        if not all(math.isfinite(c) for c in out.command):
            finite = False
            break
        sim.u = out.command
        sim.step()
    return Flight(t[:k + 1], err[:k + 1], tilt[:k + 1], sat[:k + 1], finite)


def error_norm(f: Flight) -> np.ndarray:
    return np.linalg.norm(f.err, axis=1)
