"""Control-law update time (us, median and p99), one row per registered controller.

Runs each controller (autopilot.control.registry: the paper law's presets and the baselines) in
closed loop on the Eq. 13 test plant (Scenario 2 loads, lateral thrust) and times only its
``update`` (law + observer + allocation). Prints a table; speed targets live here, not in unit
tests. Target: <= 40 us median for every controller (they share the 1 kHz lockstep loop).
``min_rate_Hz`` is the paper law's start-up rate check (gains.min_stable_rate_hz); the
baselines have no such check (-). The paper law's presets are timed twice: ``compiled`` (the
numba form ``Controller.update`` runs by default, autopilot.control.controller_kernel.update)
and ``reference`` (``kernel='reference'``, ``Controller.update_reference``; the same numbers,
see tests/twins/test_controller_kernel.py).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from autopilot.control import registry  # noqa: E402
from autopilot.control.allocation import forward_exact  # noqa: E402
from autopilot.control.controller import Controller  # noqa: E402
from autopilot.control.gains import Gains, min_stable_rate_hz  # noqa: E402
from glmav.params import load_vehicle  # noqa: E402
from glmav.signals import Reference  # noqa: E402
from tests.plant_eq13 import derivative, hover_state, measure, rk4, scenario2_loads  # noqa: E402

N_STEPS = 5000


def bench(name: str, kernel: str | None = None) -> tuple[float, float, float]:
    vp = load_vehicle(nominal=True)
    gains = registry.load_preset(name)
    c = (registry.build_with_gains(name, vp, gains) if kernel is None
         else Controller(vp, gains, name=name, kernel=kernel))
    ref = Reference.hold((0.0, 0.0, -100.0))
    x = hover_state()
    st = c.initial_state(measure(0.0, x), ref)
    times = np.empty(N_STEPS)
    clock = time.perf_counter_ns
    d = vp.rotor2_offset_d_m
    for k in range(N_STEPS):
        t = k * c.dt
        m = measure(t, x)
        t0 = clock()
        st, out = c.update(st, m, ref)
        times[k] = clock() - t0
        tz, el, em, en = forward_exact(vp, out.command)

        def f(ts, xs, tz=tz, tau=(el, em, en), lat=(-em / d, el / d)):
            fe, me = scenario2_loads(ts)
            return derivative(xs, tz, tau, fe, me, vp, lat)

        x = rk4(f, t, x, c.dt)
    us = times[100:] / 1e3
    rate = min_stable_rate_hz(vp, gains) if isinstance(gains, Gains) else float("nan")
    return float(np.median(us)), float(np.percentile(us, 99)), rate


def main() -> None:
    print(f"{'controller':<10} {'kernel':<9} {'median_us':>10} {'p99_us':>8} {'min_rate_Hz':>12}"
          "  target")
    for name in registry.names():
        paper_law = isinstance(registry.load_preset(name), Gains)
        for kernel in (("compiled", "reference") if paper_law else (None,)):
            med, p99, rate = bench(name, kernel)
            r = f"{rate:>12.0f}" if rate == rate else f"{'-':>12}"
            print(f"{name:<10} {kernel or '-':<9} {med:>10.1f} {p99:>8.1f} {r}  "
                  f"{'ok' if med <= 40.0 else 'SLOW'}")


if __name__ == "__main__":
    main()
