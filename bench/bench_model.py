"""Speed of the 6-DOF model: RK4 steps per second for one vehicle (target >= 20 000, i.e. 20x real
time at 1 kHz before any I/O). Prints a table; the median of several runs per case. Each run
flies 5 s from the same state; the open-loop manoeuvre stays airborne with tilt below ~0.45 rad.

    .venv/bin/python bench/bench_model.py [--steps N] [--runs R] [--profile]
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import math
import pstats
import statistics
import time

from glmav.signals import ActuatorCommand
from sitl import model
from sitl.ground import step
from sitl.vehicle import load_true_vehicle

TARGET = 20_000.0


def _cases():
    p = load_true_vehicle()
    w1, w2 = p.hover_omegas()
    hover = model.hover_command(p)
    x_hover = model.initial_state((0, 0, -100.0), (0, 0, 0), (0, 0, 0), (0, 0, 0), p)
    x_move = model.initial_state((0, 0, -1000.0), (2.0, -1.0, 0.5), (0.1, -0.05, 0.3),
                                 (0.0, 0.0, 0.0), p)
    wind = model.Environment((0.3, -0.2, 0.1), (0.0, 0.0, 0.0), (6.0, -3.0, 0.5))

    def manoeuvre(k):  # a new command every step, as from a controller; attitude stays bounded
        a = 2.0 * math.pi * k * model.DT_S  # 1 Hz swashplate circle, 0.5 Hz thrust
        s = 1.0 + 0.05 * math.cos(0.5 * a)
        return ActuatorCommand(s * w1, s * w2, 0.05 * math.cos(a), 0.05 * math.cos(1.3 * a))

    lagged = dataclasses.replace(p, rotor_time_constant_s=0.02)
    return [
        ("hover, still air (rk4_step)", p, x_hover, lambda k: hover, model.ZERO_ENV, False),
        ("hover, still air (ground.step)", p, x_hover, lambda k: hover, model.ZERO_ENV, True),
        ("manoeuvre + wind + force", p, x_move, manoeuvre, wind, True),
        ("manoeuvre + wind, rotor lag", lagged, x_move, manoeuvre, wind, True),
    ]


def _run(params, x, command, env, grounded, n):
    cmds = [command(k) for k in range(n)]  # built outside the timed loop
    dt = model.DT_S
    t0 = time.perf_counter()
    if grounded:
        for k in range(n):
            x, _ = step(k * dt, x, cmds[k], params, env, dt)
    else:
        for k in range(n):
            x = model.rk4_step(k * dt, x, cmds[k], params, env, dt)
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=5_000)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--profile", action="store_true", help="cProfile the manoeuvre case")
    args = ap.parse_args()
    cases = _cases()
    print(f"{'case':34s} {'steps/s (median)':>17s} {'min':>9s} {'max':>9s} {'x real time':>12s}"
          f" {'target':>7s}")
    for name, params, x, command, env, grounded in cases:
        rates = [_run(params, x, command, env, grounded, args.steps) for _ in range(args.runs)]
        med = statistics.median(rates)
        ok = "ok" if med >= TARGET else "MISSED"
        print(f"{name:34s} {med:17,.0f} {min(rates):9,.0f} {max(rates):9,.0f}"
              f" {med * model.DT_S:12.1f} {ok:>7s}")
    if args.profile:
        _, params, x, command, env, grounded = cases[2]
        prof = cProfile.Profile()
        prof.runcall(_run, params, x, command, env, grounded, args.steps)
        pstats.Stats(prof).sort_stats("tottime").print_stats(8)


if __name__ == "__main__":
    main()
