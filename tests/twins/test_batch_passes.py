"""The paper law's batched update in vectorised passes (autopilot.control.batch: the libm calls
in scalar passes, the arithmetic between them in loops the compiler vectorises, the runs off the
common path flown again by the scalar update) against the loop of one scalar update a run
(BatchController(passes=False), itself held to Controller.update_reference by
test_batch_equality.py): the same bytes for every output and state, on every branch.

The batch is drawn so that each path is taken: regular runs, the guard (tilt beyond tiltmax,
|T_z| below tzmin), the allocation saturating, an infinite angle (the kernel declines: the
batch raises KernelDeclined naming the first such run, in both forms), NaN measurements (not
finite: the scalar path's NaNs); every preset variant the compiled update covers (paper /
extended observer, tanh / sgn, elementwise / scalar Theta_p bound, with and without the yaw
observer); spans of runs split inside the batch; serial and over the threads.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from autopilot.control import batch as control_batch
from autopilot.control.batch import BatchController
from autopilot.control.batch_law import KernelDeclined
from autopilot.control.gains import load_gains
from autopilot.vehicle import load_nominal_vehicle
from glmav import jit
from glmav.signals import Measurement, Reference

REF = Reference(((1.0, -1.0, -101.0), (0.1, 0.0, 0.0), (0.0, 0.2, 0.0), (0.0, 0.0, 0.1),
                 (0.01, 0.0, 0.0)), (0.4, 0.1, 0.0))


def _variants():
    robust, paper = load_gains("robust"), load_gains("paper")
    assert robust.yaw_observer and robust.extended and not paper.yaw_observer
    return {"robust": robust, "paper": paper,
            "robust-sgn": dataclasses.replace(robust, robust_fn="sgn"),
            "paper-scalar-bound": dataclasses.replace(paper, theta_p_bound="scalar"),
            "robust-no-yaw-observer": dataclasses.replace(robust, lpsi1_per_s=0.0,
                                                          lpsi2_per_s2=0.0)}


VARIANTS = _variants()


def _batch(gains, n, rng, *, bad=True):
    vn = load_nominal_vehicle()
    vs = [dataclasses.replace(vn, mass_kg=vn.mass_kg * f, jyy_kg_m2=vn.jyy_kg_m2 * f)
          for f in rng.uniform(0.9, 1.1, n)]
    p = rng.normal(0, 1, (3, n)) + np.array([[0.0], [0.0], [-100.0]])
    v = rng.normal(0, 1, (3, n))
    eta = rng.normal(0, 0.3, (3, n))
    w = rng.normal(0, 0.5, (3, n))
    eta[0, 3:300:37] = 1.45  # beyond tiltmax: the guard trips
    if bad:
        v[1, 7:300:53] = np.nan  # not finite: the scalar update's NaNs
    bm = Measurement(0.0, tuple(p), tuple(v), tuple(eta), tuple(w))
    a = BatchController(vs, gains)
    st = a.initial_state(bm, REF)
    tz = st.t_z_N * rng.uniform(0.5, 1.5, n)
    tz[11:300:41] = -0.1  # |T_z| below tzmin: singular
    st = st._replace(t_z_N=tz, t_z_dot_N_s=rng.normal(0, 1, n),
                     obs_p=st.obs_p + rng.normal(0, 0.1, st.obs_p.shape),
                     obs_psi=st.obs_psi + rng.normal(0, 0.1, st.obs_psi.shape))
    return vs, bm, st


def _same(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("parallel", [False, True])
@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_passes_give_the_per_run_update_bytes_on_every_branch(variant, parallel, monkeypatch):
    if parallel:
        monkeypatch.setattr(jit, "PARALLEL_MIN_RUNS", 2)
    gains = VARIANTS[variant]
    rng = np.random.default_rng(17)
    n = 2 * control_batch.SPAN + 45  # three spans, the last one short
    vs, bm, st = _batch(gains, n, rng)
    a, b = BatchController(vs, gains, passes=True), BatchController(vs, gains, passes=False)
    sa, oa = a.update(st, bm, REF)
    sb, ob = b.update(st, bm, REF)
    for x, y in zip(list(sa) + list(oa), list(sb) + list(ob), strict=True):
        assert _same(x, y)
    # every path was taken: the guard, saturation, NaN, and the regular exact allocation
    assert oa.singular.any() and not oa.singular.all()
    assert oa.saturated.any() and not oa.saturated.all()
    assert np.isnan(oa.command).any(axis=0).any()
    regular = ~oa.singular & ~oa.saturated & np.isfinite(oa.command).all(axis=0)
    assert regular.sum() > n // 4


@pytest.mark.parametrize("passes", [True, False])
def test_an_infinite_angle_declines_the_same_run_in_both_forms(passes):
    gains = VARIANTS["robust"]
    rng = np.random.default_rng(3)
    n = 300
    vs, bm, st = _batch(gains, n, rng, bad=False)
    eta = np.array(bm.eta_rad)
    eta[2, [130, 250]] = np.inf
    bm = bm._replace(eta_rad=tuple(eta))
    with pytest.raises(KernelDeclined, match="130"):
        BatchController(vs, gains, passes=passes).update(st, bm, REF)
