"""``glmav-paper``: the paper's scenarios in one process, no I/O, figures and metrics.

The simulator core and the autopilot core are joined in one process by
:mod:`experiments.closed_loop`; with ``--wire`` they exchange the very MAVLink frames the two
processes exchange over TCP in lockstep (quantisation included).

The controller is the paper law with ``--preset`` (paper, robust or a gain file), or any
registered law by name (``--controller NAME``; ``--preset FILE`` then gives that law's gains):
``autopilot.control.registry.select``. ``scenario5`` flies every controller
(experiments.scenario5), ``tune NAME`` runs the baselines' fair tuning procedure
(experiments.tuning) and ``launch`` the gun launch (experiments.gun_launch).

    glmav-paper scenario2 --preset robust --out runs/paper-s2
    glmav-paper scenario2 --controller leso
    glmav-paper scenario5 --out runs/scenario5
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from autopilot.control import registry
from autopilot.control.contract import ContractError
from autopilot.navigation.flight_plan import load_flight_plan
from autopilot.vehicle import load_nominal_vehicle
from experiments import gun_launch, scenario5, tuning
from experiments.closed_loop import FlightRecord, record_metrics, run_closed_loop
from gcs_tools.logs.figures import tracking_figures
from gcs_tools.logs.metrics import write_metrics_json
from glmav.config import ConfigError
from glmav.params import VehicleParams
from sitl.scenario import Scenario, load_scenario
from sitl.vehicle import load_true_vehicle


def write_outputs(rec: FlightRecord, out_dir: Path, scenario: Scenario, preset: str,
                  vehicle: VehicleParams, metrics: dict) -> dict[str, Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    limits = {"omega1": (vehicle.omega1_min_rad_s, vehicle.omega1_max_rad_s),
              "omega2": (vehicle.omega2_min_rad_s, vehicle.omega2_max_rad_s),
              "delta": (-vehicle.delta_max_rad, vehicle.delta_max_rad)}
    figs = tracking_figures(out_dir, rec.t, rec.p, rec.p_d, rec.psi, rec.psi_d,
                            inputs=tuple(rec.command.T), limits=limits,
                            title=f"{scenario.name}, preset {preset}")
    figs["metrics"] = write_metrics_json(out_dir / "metrics.json", metrics, preset=preset,
                                         scenario=scenario.name)
    return figs


def format_metrics(m: dict) -> str:
    keys = ("settling_time_5pct_s", "rms_position_error_m", "max_position_error_m",
            "rms_yaw_error_rad", "max_tilt_rad", "saturation_fraction", "duration_s")
    return "\n".join(f"  {k:<24} {m[k]:.4g}" for k in keys if k in m)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    subcommands = {"scenario5": scenario5.main, "launch": gun_launch.main, "tune": tuning.main}
    if argv[:1] and argv[0] in subcommands:
        return subcommands[argv[0]](argv[1:])
    ap = argparse.ArgumentParser(prog="glmav-paper", description=__doc__.split("\n")[0])
    ap.add_argument("scenario", help="scenario1..scenario4, hover, a scenario TOML file; or "
                                     "scenario5 (every controller), tune NAME or launch (the gun "
                                     "launch, experiments.gun_launch)")
    ap.add_argument("--controller", default=None, metavar="NAME",
                    help=f"control law by name ({', '.join(registry.names())}, or a law of your "
                         "own as module:Class or an entry point of glmav.controllers; default: "
                         "the paper law with --preset)")
    ap.add_argument("--preset", default=None,
                    help="gains: paper, robust or a file for the paper law (default paper); "
                         "with --controller, a gain file of that law")
    ap.add_argument("--out", type=Path, default=None, help="output directory (default runs/...)")
    ap.add_argument("--duration", type=float, default=None, help="seconds (default: scenario)")
    ap.add_argument("--wire", action="store_true", help="exchange real MAVLink frames")
    ap.add_argument("--vehicle-true", type=Path, default=None,
                    help="the simulator's vehicle TOML (default: sitl/data/vehicle.toml)")
    ap.add_argument("--vehicle-nominal", type=Path, default=None,
                    help="the autopilot's vehicle TOML (default: autopilot/data/vehicle.toml)")
    args = ap.parse_args(argv)
    try:
        scenario, plan = load_scenario(args.scenario), load_flight_plan(args.scenario)
        vt = load_true_vehicle(args.vehicle_true)
        vn = load_nominal_vehicle(args.vehicle_nominal)
        selected = registry.select(args.controller, args.preset)
        controller, label = selected.build(vn), selected.label
        if args.duration is not None and not args.duration > 0:
            raise ConfigError(f"--duration: must be > 0, got {args.duration}")
    except (ConfigError, ValueError) as exc:
        print(f"glmav-paper: {exc}", file=sys.stderr)
        return 2
    out = args.out or Path("runs") / f"paper-{scenario.name}-{label}"

    def progress(t: float, total: float) -> None:
        print(f"\r  simulated {t:6.1f} / {total:.1f} s", end="", file=sys.stderr, flush=True)

    try:
        rec = run_closed_loop(scenario, plan, controller, duration_s=args.duration,
                              wire=args.wire, vehicle_true=vt, vehicle_nominal=vn,
                              progress=progress)
    except ContractError as exc:  # a user's law, at its first update
        print(f"\nglmav-paper: {exc}", file=sys.stderr)
        return 2
    print(file=sys.stderr)
    m = record_metrics(rec)
    files = write_outputs(rec, out, scenario, label, vt, m)
    sim_s = rec.t[-1] - rec.t[0]
    print(f"{scenario.name} / {label}: {sim_s:.1f} s simulated in {rec.wall_s:.1f} s "
          f"({sim_s / rec.wall_s:.1f}x real time)")
    print(format_metrics(m))
    print(f"figures and metrics.json in {out}/ ({len(files)} files)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
