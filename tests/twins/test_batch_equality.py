"""One source of truth: the batched engine flies what the scalar closed loop flies.

The batched world (sitl.batch: the noise, loads and wind over arrays, each vehicle stepped by the
scalar compiled step) and controller (autopilot.control.batch) fly many runs at once; these tests
pin them to the
scalar path the processes use (sitl.runtime.SimCore + autopilot.runtime.AutopilotCore, joined
directly without wire quantisation: experiments.closed_loop):

- the controller update on random inputs, saturating and singular ones included: the batched
  loop (the scalar controller's compiled update, autopilot.control.controller_kernel.update,
  for each run) gives the reference update's bits;
- whole flights of several scenarios with model mismatch, rotor lag, loads, noise, Kaimal wind
  and a gust, Dryden wind: the trajectories [p, v, eta, command] agree to relative 1e-9 of each
  column's range (the 10 s flights are marked slow; a 1 s subset runs always);
- the streaming metrics equal gcs_tools.logs.metrics.tracking_metrics of the scalar record.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from autopilot.control.batch import BatchController
from autopilot.control.controller import Controller
from autopilot.control.gains import load_gains
from autopilot.navigation.flight_plan import load_flight_plan
from autopilot.vehicle import load_nominal_vehicle
from experiments.campaign.engine import METRIC_KEYS, RunInput, fly_batch, fly_scalar_one
from glmav.signals import Measurement, Reference
from sitl.scenario import GustConfig, WindConfig, load_scenario
from sitl.vehicle import load_true_vehicle

RTOL = 1e-9


def _variants(name: str, k: int) -> list[RunInput]:
    """k runs of scenario ``name``: nominal != true (mass, inertia, rotor and drag
    coefficients), rotor lag, initial offsets, seeds, load phases, noise level, a gust."""
    sc0, plan = load_scenario(name), load_flight_plan(name)
    vt0, vn = load_true_vehicle(), load_nominal_vehicle()
    runs = []
    for i in range(k):
        f = 1.0 + 0.04 * (i - 1)
        vt = dataclasses.replace(
            vt0, mass_kg=vt0.mass_kg * f, jxx_kg_m2=vt0.jxx_kg_m2 / f,
            jzz_kg_m2=vt0.jzz_kg_m2 * f, alpha_N_s2_per_rad2=vt0.alpha_N_s2_per_rad2 * (2 - f),
            beta_N_s2_per_rad2=vt0.beta_N_s2_per_rad2 * f, cx_drag=vt0.cx_drag * f,
            rotor_time_constant_s=0.01 * i)
        ini = dataclasses.replace(sc0.initial, position_ned_m=(0.1 * i, -0.2 * i, -100.0 + i),
                                  euler_rad=(0.01 * i, -0.02 * i, 0.05 * i))
        sc = dataclasses.replace(sc0, seed=1000 + i, initial=ini)
        if sc.loads.kind == "sine":
            sc = dataclasses.replace(sc, loads=dataclasses.replace(sc.loads, phase_rad=0.3 * i))
        if sc.noise.relative_level > 0.0:
            sc = dataclasses.replace(sc, noise=dataclasses.replace(
                sc.noise, relative_level=sc.noise.relative_level * f))
        if sc.wind.kind == "kaimal":
            gust = GustConfig(2.0 + i, 0.3, 0.5, 0.4 * i, 0.1)
            sc = dataclasses.replace(sc, wind=dataclasses.replace(
                sc.wind, series_duration_s=60.0, gusts=(gust,)))
        runs.append(RunInput(sc, plan, vt, vn))
    return runs


def _compare(runs, controller: str, duration_s: float) -> None:
    res = fly_batch(runs, controller, duration_s, record=True)
    assert not res.crashed.any()
    for i, run in enumerate(runs):
        m, crashed, rec = fly_scalar_one(run, controller, duration_s)
        a = rec.state_matrix()
        b = res.record[:, :, i]
        assert a.shape == b.shape
        scale = np.maximum(np.max(np.abs(a), axis=0), 1e-12)  # each column's magnitude
        np.testing.assert_allclose(b / scale, a / scale, rtol=0.0, atol=RTOL,
                                   err_msg=f"run {i} of {run.scenario.name}, {controller}")
        assert not crashed
        for key in METRIC_KEYS:
            np.testing.assert_allclose(res.metrics[key][i], m[key], rtol=1e-9, atol=1e-12,
                                       err_msg=key)


@pytest.mark.parametrize("name", ["scenario1", "scenario2", "scenario3", "scenario4"])
def test_flights_agree_1s(name):
    _compare(_variants(name, 2), "robust", 1.0)


def test_dryden_wind_flights_agree():
    runs = []
    for i, r in enumerate(_variants("scenario2", 2)):
        wind = WindConfig(kind="dryden", speed_m_s=6.0 + 4 * i, direction_rad=0.3 * i,
                          wind20_m_s=15.4, hub_height_m=100.0, series_duration_s=30.0)
        runs.append(dataclasses.replace(r, scenario=dataclasses.replace(r.scenario, wind=wind)))
    _compare(runs, "robust", 1.0)


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["robust", "paper"])
@pytest.mark.parametrize("name", ["scenario1", "scenario2", "scenario3", "scenario4"])
def test_flights_agree_10s(name, controller):
    _compare(_variants(name, 3), controller, 10.0)


@pytest.mark.parametrize("preset", ["robust", "paper"])
def test_controller_update_matches_scalar_including_guard(preset):
    vn = load_nominal_vehicle()
    gains = load_gains(preset)
    rng = np.random.default_rng(11)
    n = 200
    vs = [dataclasses.replace(vn, mass_kg=vn.mass_kg * f, jyy_kg_m2=vn.jyy_kg_m2 * f)
          for f in rng.uniform(0.9, 1.1, n)]
    p = rng.normal(0, 1, (3, n)) + np.array([[0.0], [0.0], [-100.0]])
    v = rng.normal(0, 1, (3, n))
    eta = rng.normal(0, 0.3, (3, n))
    eta[0, :20] = 1.45  # beyond tiltmax: the guard trips
    w = rng.normal(0, 0.5, (3, n))
    ref = Reference(((1.0, -1.0, -101.0), (0.1, 0.0, 0.0), (0.0, 0.2, 0.0), (0.0, 0.0, 0.1),
                     (0.01, 0.0, 0.0)), (0.4, 0.1, 0.0))
    bm = Measurement(0.0, tuple(p), tuple(v), tuple(eta), tuple(w))
    bc = BatchController(vs, gains)
    st = bc.initial_state(bm, ref)
    tz = st.t_z_N * rng.uniform(0.5, 1.5, n)
    tz[20:25] = -0.1  # |T_z| below tzmin: singular
    st = st._replace(t_z_N=tz, t_z_dot_N_s=rng.normal(0, 1, n),
                     obs_p=st.obs_p + rng.normal(0, 0.1, st.obs_p.shape))
    nst, out = bc.update(st, bm, ref)
    assert out.singular[:25].all() and not out.singular[25:].all()
    # the allocation's saturating branch and its unsaturated one both run (per-run limits)
    assert 10 < int(out.saturated[25:].sum()) < n - 35
    for i in range(n):
        c = Controller(vs[i], gains)
        m = Measurement(0.0, tuple(p[:, i]), tuple(v[:, i]), tuple(eta[:, i]), tuple(w[:, i]))
        s0 = c.initial_state(m, ref)._replace(
            t_z_N=float(tz[i]), t_z_dot_N_s=float(st.t_z_dot_N_s[i]),
            obs_p=tuple(st.obs_p[:, i]), obs_psi=tuple(st.obs_psi[:, i]))
        s1, o = c.update_reference(s0, m, ref)
        assert bool(out.singular[i]) == o.singular
        assert bool(out.saturated[i]) == o.saturation.any
        # the scalar controller's own compiled update: the same bits
        np.testing.assert_array_equal(out.command[:, i], o.command)
        np.testing.assert_array_equal(out.t_z_N[i], o.t_z_N)
        np.testing.assert_array_equal(nst.t_z_N[i], s1.t_z_N)
        np.testing.assert_array_equal(nst.t_z_dot_N_s[i], s1.t_z_dot_N_s)
        np.testing.assert_array_equal(nst.obs_p[:, i], s1.obs_p)
        np.testing.assert_array_equal(nst.obs_psi[:, i], s1.obs_psi)
