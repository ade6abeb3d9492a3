"""``glmav-paper``: the paper's scenarios in one process, no I/O, figures and metrics.

The simulator core (``sitl.runtime.SimCore``: the full model Eq. 1-11, loads, wind, noise) and the
autopilot core (``autopilot.runtime.AutopilotCore``: observer, controller, allocation) are joined
directly. With ``wire=True`` they exchange the very MAVLink frames the two processes exchange
over TCP in lockstep (quantisation included), so a process run must match it to round-off.

The controller is the paper law with ``--preset`` (paper, robust or a gain file), or any
registered law by name (``--controller NAME``, autopilot.control.registry; ``--preset FILE`` then
gives that law's gains). ``scenario5`` flies every controller (gcs_tools.launch.scenario5) and
``tune NAME`` runs the baselines' fair tuning procedure (gcs_tools.launch.tuning).

    glmav-paper scenario2 --preset robust --out runs/paper-s2
    glmav-paper scenario2 --controller leso
    glmav-paper scenario5 --out runs/scenario5
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from autopilot.commander.modes import FlightManager
from autopilot.control import registry
from autopilot.control.contract import ControlLaw
from autopilot.control.gains import Gains, load_gains
from autopilot.navigation.flight_plan import FlightPlan, load_flight_plan, plan_trajectory
from autopilot.runtime import AutopilotCore
from autopilot.vehicle import load_nominal_vehicle
from gcs_tools.logs.figures import tracking_figures
from gcs_tools.logs.metrics import tracking_metrics, write_metrics_json
from glmav.config import ConfigError
from glmav.frames import euler_from_quat
from glmav.mav.codec import StreamParser
from glmav.params import VehicleParams
from sitl.runtime import SimCore
from sitl.scenario import Scenario, load_scenario
from sitl.vehicle import load_true_vehicle
from sitl.wire import SimWire


@dataclass
class FlightRecord:
    """Per-step series of one closed-loop run (truth, reference, commands)."""

    t: np.ndarray  # (N,)
    p: np.ndarray  # (N, 3) true position NED
    v: np.ndarray  # (N, 3)
    eta: np.ndarray  # (N, 3) true Euler angles
    p_d: np.ndarray  # (N, 3)
    psi_d: np.ndarray  # (N,)
    command: np.ndarray  # (N, 4) Omega1, Omega2, delta_cx, delta_cy as applied
    saturated: np.ndarray  # (N,) 0/1
    singular: np.ndarray  # (N,) 0/1
    t_z: np.ndarray  # (N,) commanded thrust
    wall_s: float = 0.0

    @property
    def psi(self) -> np.ndarray:
        return self.eta[:, 2]

    def state_matrix(self) -> np.ndarray:
        """(N, 13) [p, v, eta, command] for exact comparisons between runs."""
        return np.column_stack([self.p, self.v, self.eta, self.command])


def make_cores(scenario: Scenario, plan: FlightPlan, controller: ControlLaw | Gains,
               vehicle_true: VehicleParams, vehicle_nominal: VehicleParams, dt_s: float
               ) -> tuple[SimCore, AutopilotCore]:
    """The two cores of a scenario file (its world and its flight plan), as the two processes
    build them. ``controller``: a ControlLaw at 1/dt_s, or paper-law Gains (built at 1/dt_s)."""
    sim = SimCore(scenario, vehicle_true, dt_s=dt_s)
    flight = FlightManager(trajectory=plan_trajectory(plan), airborne_start=plan.airborne_start)
    rate = 1.0 / dt_s if isinstance(controller, Gains) else None
    ap = AutopilotCore(vehicle_nominal, controller, flight, plan.home.geodetic_rad(),
                       rate_hz=rate)
    return sim, ap


def run_closed_loop(scenario: Scenario, plan: FlightPlan, controller: ControlLaw | Gains, *,
                    duration_s: float | None = None,
                    vehicle_true: VehicleParams | None = None,
                    vehicle_nominal: VehicleParams | None = None, wire: bool = False,
                    progress: Callable[[float, float], None] | None = None) -> FlightRecord:
    """Fly ``scenario`` (the world) and ``plan`` (the autopilot's flight plan, usually of the same
    scenario file) with ``controller`` (a ControlLaw, or paper-law Gains) in one process; one
    record row per control step."""
    vt = load_true_vehicle() if vehicle_true is None else vehicle_true
    vn = load_nominal_vehicle() if vehicle_nominal is None else vehicle_nominal
    dt = 1.0 / controller.rate_hz
    sim, ap = make_cores(scenario, plan, controller, vt, vn, dt)
    sim_wire = SimWire(vt, sim.home)  # the simulator's frames (sitl.server uses the same)
    dur = scenario.duration_s if duration_s is None else duration_s
    n = int(round(dur / dt)) + 1
    rows = []
    append = rows.append
    to_ap, to_sim = StreamParser(), StreamParser()
    report_every = max(1, n // 20)
    wall0 = time.perf_counter()
    for k in range(n):
        if wire:
            reply = ap.handle(to_ap.feed(sim_wire.sensor_frames(sim.sensors())))
            cmd = sim_wire.actuator_command(to_sim.feed(reply))
            if cmd is not None:
                sim.u = cmd
        else:
            sim.u = ap.control(sim.measurement())
        x, out, ref = sim.x, ap.output, ap.reference
        pd = ref.p[0] if ref is not None else (x[0], x[1], x[2])
        append((sim.t_s, x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9],
                pd[0], pd[1], pd[2], ref.psi[0] if ref is not None else 0.0, *sim.u,
                float(out is not None and out.saturation.any),
                float(out is not None and out.singular),
                out.t_z_N if out is not None else 0.0))
        if k + 1 < n:
            sim.step()
        if progress is not None and (k % report_every == 0 or k == n - 1):
            progress(sim.t_s, dur)
    wall = time.perf_counter() - wall0
    a = np.array(rows)
    eta = np.array([euler_from_quat(q) for q in a[:, 7:11]])
    return FlightRecord(a[:, 0], a[:, 1:4], a[:, 4:7], eta, a[:, 11:14], a[:, 14], a[:, 15:19],
                        a[:, 19], a[:, 20], a[:, 21], wall)


def record_metrics(rec: FlightRecord, after_s: float = 10.0) -> dict:
    """tracking_metrics of a record (the same keys as glmav-gcs review)."""
    m = tracking_metrics(rec.t, rec.p, rec.p_d, rec.psi, rec.psi_d, rec.eta, rec.saturated,
                         after_s=after_s)
    m["singular_fraction"] = float(np.mean(rec.singular))
    return m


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


def select_controller(name: str | None, preset: str | None, vehicle: VehicleParams
                      ) -> tuple[ControlLaw | Gains, str]:
    """(controller, label) from ``--controller`` / ``--preset`` (module doc); ValueError or
    ConfigError on a bad name or file."""
    if name is None:
        preset = "paper" if preset is None else preset
        return load_gains(preset), Path(preset).stem
    if preset is None:
        return registry.build(name, vehicle), name
    return (registry.build_with_gains(name, vehicle, registry.load_preset(name, preset)),
            f"{name}-{Path(preset).stem}")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["scenario5"]:
        from gcs_tools.launch.scenario5 import main as scenario5_main

        return scenario5_main(argv[1:])
    if argv[:1] == ["launch"]:
        from gcs_tools.launch.launch_run import main as launch_main

        return launch_main(argv[1:])
    if argv[:1] == ["tune"]:
        from gcs_tools.launch.tuning import main as tune_main

        return tune_main(argv[1:])
    ap = argparse.ArgumentParser(prog="glmav-paper", description=__doc__.split("\n")[0])
    ap.add_argument("scenario", help="scenario1..scenario4, hover, a scenario TOML file; or "
                                     "scenario5 (every controller), tune NAME or launch (the gun "
                                     "launch, gcs_tools.launch.launch_run)")
    ap.add_argument("--controller", default=None, choices=registry.names(),
                    help="control law by name (default: the paper law with --preset)")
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
        controller, label = select_controller(args.controller, args.preset, vn)
        if args.duration is not None and not args.duration > 0:
            raise ConfigError(f"--duration: must be > 0, got {args.duration}")
    except (ConfigError, ValueError) as exc:
        print(f"glmav-paper: {exc}", file=sys.stderr)
        return 2
    out = args.out or Path("runs") / f"paper-{scenario.name}-{label}"

    def progress(t: float, total: float) -> None:
        print(f"\r  simulated {t:6.1f} / {total:.1f} s", end="", file=sys.stderr, flush=True)

    rec = run_closed_loop(scenario, plan, controller, duration_s=args.duration, wire=args.wire,
                          vehicle_true=vt, vehicle_nominal=vn, progress=progress)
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
