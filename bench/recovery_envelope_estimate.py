"""A first estimate of the recovery envelope in plain Python, one vehicle at a time.

Samples deployment states, flies the launch world from the start of the deployment (rotors at
rest, arms unfolding, sitl.launch.step) with the recovery law (autopilot.control.recovery) at
1 kHz for 6 s, noise-free, and prints a table: the fraction stabilised (tilt < 5 deg,
|v| < 0.5 m/s, |omega| < 0.5 rad/s until the end) within 6 s with at most 20 m lost, and the
spread of both. Sampler: tilt 60-120 deg from hover about a random horizontal axis, random
heading, cross rates up to 5 rad/s in a random direction, shaft spin 0-12 rad/s, horizontal speed
0-30 m/s in a random direction, vertical speed +-2 m/s. The 1000-sample campaign belongs to the
batched engine; this is the reference it can be checked against (about 1 s per sample here).

    .venv/bin/python bench/recovery_envelope_estimate.py [--samples N] [--seed S]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from autopilot.control import recovery as R
from autopilot.vehicle import load_nominal_vehicle
from glmav import frames
from sitl import launch as L

DT = 1e-3
DURATION_S = 6.0
MAX_LOSS_M = 20.0


def sample_state(rng: np.random.Generator) -> tuple[float, ...]:
    tilt = math.radians(rng.uniform(60.0, 120.0))
    tdir, psi = rng.uniform(-math.pi, math.pi), rng.uniform(-math.pi, math.pi)
    qt = (math.cos(0.5 * tilt), math.cos(tdir) * math.sin(0.5 * tilt),
          math.sin(tdir) * math.sin(0.5 * tilt), 0.0)
    q = frames.quat_multiply((math.cos(0.5 * psi), 0.0, 0.0, math.sin(0.5 * psi)), qt)
    w = rng.normal(size=3)
    w *= rng.uniform(0.0, 5.0) / np.linalg.norm(w)
    spin = rng.uniform(0.0, 12.0)
    vh, vd = rng.uniform(0.0, 30.0), rng.uniform(-math.pi, math.pi)
    return (0.0, 0.0, -150.0, vh * math.cos(vd), vh * math.sin(vd), rng.uniform(-2.0, 2.0),
            *(float(a) for a in q), float(w[0]), float(w[1]), float(w[2] + spin), 0.0, 0.0)


def fly(x: tuple[float, ...], world: L.LaunchWorld, ctl: R.RecoveryController
        ) -> tuple[float, float]:
    """(time from which the vehicle stays stabilised, NaN if not at the end; altitude lost)."""
    def meas(t: float, x: tuple[float, ...]) -> R.RecoveryMeasurement:
        return R.RecoveryMeasurement(t, x[0:3], x[3:6], x[6:10], x[10:13])

    mode, t = L.LaunchMode(L.Phase.DEPLOYING, 0.0), 0.0
    st, ref = ctl.initial_state(meas(t, x)), R.RecoveryReference()
    z0 = z_max = x[2]
    since = None
    for i in range(int(round(DURATION_S / DT))):
        st, out = ctl.update(st, meas(t, x), ref)
        x, mode = L.step(t, x, mode, out.command, world, dt=DT)
        t = (i + 1) * DT
        z_max = max(z_max, x[2])
        since = (since or t) if R.stabilised(meas(t, x)) else None
    return (math.nan if since is None else since), z_max - z0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--seed", type=int, default=15)
    a = ap.parse_args()
    if a.samples < 1:
        ap.error("--samples must be >= 1")
    world = L.load_world()
    ctl = R.RecoveryController(load_nominal_vehicle())
    rng = np.random.default_rng(a.seed)
    t_stab, loss = [], []
    start = time.perf_counter()
    for k in range(a.samples):
        ts, dz = fly(sample_state(rng), world, ctl)
        t_stab.append(ts)
        loss.append(dz)
        if (k + 1) % 25 == 0 or k + 1 == a.samples:
            print(f"  {k + 1}/{a.samples} samples, {time.perf_counter() - start:.0f} s", flush=True)
    t_arr, l_arr = np.array(t_stab), np.array(loss)
    ok = ~np.isnan(t_arr) & (l_arr <= MAX_LOSS_M)
    print(f"\n| samples | seed | success (<= {DURATION_S:g} s, <= {MAX_LOSS_M:g} m) |")
    print("|---|---|---|")
    print(f"| {a.samples} | {a.seed} | {ok.mean():.1%} |\n")
    print("| quantity | median | p95 | max |")
    print("|---|---|---|---|")
    print(f"| time to stabilised (s) | {np.nanmedian(t_arr):.2f} | "
          f"{np.nanpercentile(t_arr, 95):.2f} | {np.nanmax(t_arr):.2f} |")
    print(f"| altitude lost (m) | {np.median(l_arr):.2f} | {np.percentile(l_arr, 95):.2f} | "
          f"{l_arr.max():.2f} |")


if __name__ == "__main__":
    main()
