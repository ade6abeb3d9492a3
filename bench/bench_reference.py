"""Speed of the reference generators: sample() per kind, min-snap construction, prefilter step.

Target: a polynomial sample() well under 10 us (the controller runs at 1 kHz). Prints a table.
"""

from __future__ import annotations

import time
import timeit

import numpy as np

from autopilot.navigation.minsnap import Waypoint, min_snap_trajectory, waypoint_trajectory
from autopilot.navigation.prefilter import Prefilter
from autopilot.navigation.reference import build_trajectory

P0 = (0.0, 0.0, -100.0)


def per_call_us(fn, number: int = 5000, repeat: int = 5) -> float:
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def main() -> None:
    rows = []
    cases = {
        "paper (moving, deg 9)": (build_trajectory("paper", P0, 0.0), 14.0),
        "paper (hold)": (build_trajectory("paper", P0, 0.0), 5.0),
        "min-snap deg 7": (None, 0.0),
        "min-snap deg 9": (None, 0.0),
        "hover": (build_trajectory("hover", P0, 0.0), 1.0),
        "circle (tangent yaw)": (build_trajectory("circle", P0, 0.0), 12.0),
        "helix (fixed yaw)": (build_trajectory("helix", P0, 0.0, yaw="fixed"), 12.0),
        "figure8 gerono": (build_trajectory("figure8", P0, 0.0), 12.0),
        "figure8 bernoulli tangent": (build_trajectory("figure8", P0, 0.0, lemniscate="bernoulli",
                                                       yaw="tangent"), 12.0),
    }
    rng = np.random.default_rng(1)
    pts = np.cumsum(rng.normal(size=(21, 3)) * 3.0, axis=0)
    wps = [Waypoint(2.0 * i, tuple(p), float(rng.uniform(-3, 3))) for i, p in enumerate(pts)]
    cases["min-snap deg 7"] = (min_snap_trajectory(wps, 7), 17.3)
    cases["min-snap deg 9"] = (min_snap_trajectory(wps, 9), 17.3)
    for name, (traj, t) in cases.items():
        rows.append((f"sample: {name}", per_call_us(lambda traj=traj, t=t: traj.sample(t)), "us"))
    for n in (5, 20, 100):
        w = [Waypoint(2.0 * i, tuple(p), 0.0) for i, p in
             enumerate(np.cumsum(rng.normal(size=(n + 1, 3)), axis=0))]
        t0 = time.perf_counter()
        min_snap_trajectory(w, 9)
        rows.append((f"construct min-snap deg 9, {n} segments", (time.perf_counter() - t0) * 1e3,
                     "ms"))
    t0 = time.perf_counter()
    mission = [(tuple(p), None) for p in pts[:10]]
    waypoint_trajectory(0.0, P0, 0.0, mission, 3.0, 0.0)
    rows.append(("construct waypoint_trajectory, 10 waypoints", (time.perf_counter() - t0) * 1e3,
                 "ms"))
    filt = Prefilter(3.0, 1.5)
    state, _ = filt.update(filt.initial_state(P0, 0.0), (5.0, 0.0, -100.0), 1.0, 0.001)
    rows.append(("prefilter update", per_call_us(
        lambda: filt.update(state, (5.0, 1.0, -100.0), 1.0, 0.001)), "us"))
    width = max(len(r[0]) for r in rows)
    print(f"{'case':<{width}}  {'time':>9}")
    for name, val, unit in rows:
        print(f"{name:<{width}}  {val:9.2f} {unit}")


if __name__ == "__main__":
    main()
