"""The fair tuning procedure of the Scenario 5 baselines (docs/baselines.md), as code.

Every baseline is tuned to the SAME nominal response as the paper law, in Scenario 1 only, and
flown with those gains everywhere else:

1. target: the 5 % settling time of the ``robust`` preset in Scenario 1 (``target_s``);
2. each baseline's gains are a function of two bandwidths (:func:`scaled_gains`): the outer
   (position) loop's w_n and the inner (attitude) loop's w_i, all damping ratios 1, observer
   bandwidths tied to them (LESO: w_o = 5 w_n on position, 4 w_i on the rates; FTDO: the bounds
   L are physical and stay as in the preset; se3: the hierarchical map per unit mass/inertia);
3. for w_i from the fastest candidate down, w_n is bisected until the settling time is within
   1 % of the target (acceptance: 10 %); the first w_i whose Scenario 1 flight has NO actuator
   saturation (``saturation_fraction == 0``) is kept (a w_i whose flight diverges is skipped).

``glmav-paper tune NAME`` runs it and prints the trials and the resulting keys.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from collections.abc import Callable
from typing import Any, NamedTuple

from autopilot.control import registry
from autopilot.navigation.flight_plan import load_flight_plan
from autopilot.vehicle import load_nominal_vehicle
from experiments.closed_loop import record_metrics, run_closed_loop
from glmav.config import dump_toml, to_table
from glmav.params import VehicleParams
from sitl.scenario import load_scenario

INNER_CANDIDATES_RAD_S = (20.0, 16.0, 12.5, 10.0, 8.0)
SETTLING_ACCEPT = 0.10  # the procedure's acceptance band around the target
SETTLING_AIM = 0.01  # where the bisection stops


def scaled_gains(name: str, base: Any, wn: float, wi: float) -> Any:
    """``base`` (a preset of controller ``name``) with the loops set by (w_n, w_i), rad/s."""
    if name in ("leso", "ftdo", "indi"):
        g = dataclasses.replace(base, k1_per_s2=wn * wn, k2_per_s=2.0 * wn,
                                katt_per_s2=wi * wi, krate_per_s=2.0 * wi,
                                kyaw_per_s2=0.25 * wi * wi, kyawrate_per_s=wi)
        if name == "leso":
            g = dataclasses.replace(g, wo_pos_rad_s=5.0 * wn, wo_rate_rad_s=4.0 * wi)
        return g
    if name == "se3":  # the hierarchical map, per unit mass / inertia
        return dataclasses.replace(base, kx_per_s2=wn * wn, kv_per_s=2.0 * wn,
                                   kr_per_s2=wi * wi, kw_per_s=2.0 * wi,
                                   kr_yaw_per_s2=0.25 * wi * wi, kw_yaw_per_s=wi)
    if name == "pid":
        return dataclasses.replace(base, pos_p_per_s=0.5 * wn, vel_p_per_s=2.0 * wn,
                                   vel_i_per_s2=0.25 * wn * wn, att_p_per_s=0.5 * wi,
                                   rate_p_per_s=2.0 * wi, rate_i_per_s2=0.25 * wi * wi,
                                   yaw_p_per_s=0.25 * wi, yawrate_p_per_s=wi,
                                   yawrate_i_per_s2=wi * wi / 16.0)
    raise ValueError(f"controller {name!r} is not tuned by this procedure "
                     f"(baselines: {', '.join(registry.RECONSTRUCTIONS)})")


class Trial(NamedTuple):
    wn: float
    wi: float
    settling_s: float
    saturation: float
    rms_m: float


def tune(name: str, target_s: float, fly: Callable[[Any], dict], *,
         inner: tuple[float, ...] = INNER_CANDIDATES_RAD_S, wn0: float = 2.0,
         log: Callable[[Trial], None] | None = None) -> tuple[Any, list[Trial]]:
    """(gains, trials): the procedure of the module doc. ``fly(gains) -> metrics`` flies
    Scenario 1 with controller ``name`` and those gains (tracking_metrics keys)."""
    base = registry.load_preset(name)
    trials: list[Trial] = []

    def run(wn: float, wi: float) -> Trial:
        try:
            m = fly(scaled_gains(name, base, wn, wi))
        except ArithmeticError:  # the flight diverged (e.g. a NaN attitude): not settled
            m = {"settling_time_5pct_s": math.inf, "saturation_fraction": 1.0,
                 "rms_position_error_m": math.inf}
        ts = m["settling_time_5pct_s"]
        tr = Trial(wn, wi, ts if ts == ts else math.inf, m["saturation_fraction"],
                   m["rms_position_error_m"])
        trials.append(tr)
        if log is not None:
            log(tr)
        return tr

    best = None
    for wi in inner:
        lo, hi = wn0 / 4.0, wn0 * 4.0  # settling time falls as w_n grows
        wn, tr = wn0, run(wn0, wi)
        for _ in range(12):
            if math.isinf(tr.rms_m) or abs(tr.settling_s / target_s - 1.0) <= SETTLING_AIM:
                break  # diverged (this inner bandwidth is out), or on target
            if tr.settling_s > target_s:
                lo = wn
            else:
                hi = wn
            wn = math.sqrt(lo * hi)
            tr = run(wn, wi)
        ok = abs(tr.settling_s / target_s - 1.0) <= SETTLING_ACCEPT
        if ok and tr.saturation == 0.0:
            return scaled_gains(name, base, wn, wi), trials
        if ok and best is None:
            best = (wn, wi)
    raise RuntimeError(f"{name}: no inner bandwidth in {inner} meets the target without "
                       f"saturation (first in band: {best})")


def fly_scenario1(name: str, gains: Any, vehicle: VehicleParams) -> dict:
    """Scenario 1 flown in one process by controller ``name`` with ``gains``: its metrics."""
    law = registry.build_with_gains(name, vehicle, gains)
    rec = run_closed_loop(load_scenario("scenario1"), load_flight_plan("scenario1"), law)
    return record_metrics(rec)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="glmav-paper tune",
                                 description="the baselines' fair tuning procedure")
    ap.add_argument("controller", choices=registry.RECONSTRUCTIONS)
    ap.add_argument("--target", type=float, default=None,
                    help="5 %% settling target, s (default: the robust preset's in Scenario 1)")
    args = ap.parse_args(argv)
    vehicle = load_nominal_vehicle()
    target = args.target
    if target is None:
        target = fly_scenario1("robust", registry.load_preset("robust"), vehicle)[
            "settling_time_5pct_s"]
    elif not target > 0:
        print(f"glmav-paper tune: --target must be > 0, got {target}", file=sys.stderr)
        return 2
    print(f"target 5 % settling in Scenario 1: {target:.3f} s")
    print(f"{'w_n rad/s':>10} {'w_i rad/s':>10} {'settling s':>11} {'saturation':>11} "
          f"{'rms m':>8}")

    def show(tr: Trial) -> None:
        print(f"{tr.wn:10.4f} {tr.wi:10.2f} {tr.settling_s:11.3f} {tr.saturation:11.5f} "
              f"{tr.rms_m:8.4f}", flush=True)

    try:
        gains, _ = tune(args.controller, target,
                        lambda g: fly_scenario1(args.controller, g, vehicle), log=show)
    except RuntimeError as exc:
        print(f"glmav-paper tune: {exc}", file=sys.stderr)
        return 1
    print(f"# {args.controller} preset keys")
    print(dump_toml(to_table(gains)), end="")
    return 0
