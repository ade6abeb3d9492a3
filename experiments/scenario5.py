"""``glmav-paper scenario5``: the paper's §4.5 comparison with numbers, every controller.

Every registered controller (autopilot.control.registry: the paper law with presets ``paper``
and ``robust``, and the reconstructed baselines ``leso``, ``ftdo``, ``pid``, ``se3``) flies the
Scenario 2 loads (Eq. 47) with the gains of its preset, then Scenarios 1-4 for a second table.
Outputs in ``--out``: ``fig8_paths3d.png`` (3-D paths, one panel per controller, like Fig. 8),
``fig9_topview.png`` (top view, like Fig. 9), ``error_norms.png`` (|p - p_d| over time, all
controllers), ``metrics.json`` and ``scenario5.md`` (the tables; baselines marked as
reconstructions).

Metrics per flight: :func:`gcs_tools.logs.metrics.tracking_metrics` (RMS and max position error
after 10 s, 5 % settling, RMS yaw error, saturation fraction, worst tilt) plus
:func:`effort_metrics`: ``control_effort`` (RMS over the same window of the actuator deviation
from hover, each actuator divided by its range: sqrt(mean(sum_i ((u_i - u_hover,i) / range_i)^2))),
and ``chatter_delta_rad`` (RMS of the per-step change of the swashplate angles, the signature of
a discrete sign function).

    glmav-paper scenario5 --out runs/scenario5
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from autopilot.control import registry
from autopilot.control.contract import ContractError
from autopilot.navigation.flight_plan import load_flight_plan
from autopilot.vehicle import load_nominal_vehicle
from experiments.closed_loop import FlightRecord, record_metrics, run_closed_loop
from gcs_tools.logs.metrics import write_metrics_json
from glmav.config import ConfigError
from glmav.params import VehicleParams
from sitl.scenario import load_scenario
from sitl.vehicle import load_true_vehicle

SCENARIOS = ("scenario1", "scenario2", "scenario3", "scenario4")
MAIN_SCENARIO = "scenario2"
#: table columns: (metric key, header, format)
COLUMNS = (
    ("rms_position_error_m", "RMS pos. err. after 10 s [m]", "{:.4f}"),
    ("max_position_error_m", "max pos. err. after 10 s [m]", "{:.4f}"),
    ("settling_time_5pct_s", "5 % settling [s]", "{:.2f}"),
    ("rms_yaw_error_rad", "RMS yaw err. [rad]", "{:.2e}"),
    ("control_effort", "control effort [-]", "{:.4f}"),
    ("saturation_fraction", "saturated [%]", "pct"),
    ("max_tilt_rad", "worst tilt [deg]", "deg"),
    ("chatter_delta_rad", "delta chatter [rad/step]", "{:.1e}"),
)


def effort_metrics(rec: FlightRecord, vehicle: VehicleParams, after_s: float = 10.0) -> dict:
    """``control_effort`` and ``chatter_delta_rad`` of a record (module doc), over t >= after_s."""
    win = (rec.t - rec.t[0]) >= after_s
    u = rec.command[win]
    w1h, w2h = vehicle.hover_omegas()
    hover = np.array([w1h, w2h, 0.0, 0.0])
    span = np.array([vehicle.omega1_max_rad_s - vehicle.omega1_min_rad_s,
                     vehicle.omega2_max_rad_s - vehicle.omega2_min_rad_s,
                     2.0 * vehicle.delta_max_rad, 2.0 * vehicle.delta_max_rad])
    if u.shape[0] < 2:
        return {"control_effort": math.nan, "chatter_delta_rad": math.nan}
    dev = (u - hover) / span
    step = np.diff(u[:, 2:4], axis=0)
    return {"control_effort": float(np.sqrt(np.mean(np.sum(dev * dev, axis=1)))),
            "chatter_delta_rad": float(np.sqrt(np.mean(np.sum(step * step, axis=1))))}


def flight_metrics(rec: FlightRecord, vehicle: VehicleParams, name: str) -> dict:
    """Everything the tables show for one flight, with the controller's name and kind."""
    m = record_metrics(rec)
    m.update(effort_metrics(rec, vehicle))
    m["controller"] = name
    m["reconstruction"] = name in registry.RECONSTRUCTIONS
    return m


def label(name: str) -> str:
    """The table label: baselines marked as reconstructions."""
    if not registry.is_builtin(name):
        return f"{name} (user law)"
    return f"{name} (reconstruction)" if name in registry.RECONSTRUCTIONS else f"{name} (paper law)"


def _fmt(key: str, spec: str, m: dict) -> str:
    v = m.get(key, math.nan)
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "never" if key == "settling_time_5pct_s" else "n/a"
    if spec == "pct":
        return f"{100.0 * v:.2f}"
    if spec == "deg":
        return f"{math.degrees(v):.1f}"
    return spec.format(v)


def markdown_table(rows: dict[str, dict]) -> str:
    """A Markdown table, one row per controller (``rows``: name -> flight_metrics)."""
    head = "| controller | " + " | ".join(h for _, h, _ in COLUMNS) + " |"
    sep = "|---|" + "---:|" * len(COLUMNS)
    lines = [head, sep]
    for name, m in rows.items():
        lines.append(f"| {label(name)} | "
                     + " | ".join(_fmt(k, f, m) for k, _, f in COLUMNS) + " |")
    return "\n".join(lines)


def scenario_table(results: dict[str, dict[str, dict]]) -> str:
    """Scenarios 1-4 side by side: RMS position error after 10 s (m), per controller."""
    scen = [s for s in SCENARIOS if s in results] + [s for s in results if s not in SCENARIOS]
    names = list(next(iter(results.values())))
    lines = ["| controller | " + " | ".join(f"{s} RMS [m]" for s in scen)
             + " | " + " | ".join(f"{s} max [m]" for s in scen) + " |",
             "|---|" + "---:|" * (2 * len(scen))]
    for n in names:
        rms = [_fmt("rms_position_error_m", "{:.4f}", results[s][n]) for s in scen]
        mx = [_fmt("max_position_error_m", "{:.4f}", results[s][n]) for s in scen]
        lines.append(f"| {label(n)} | " + " | ".join(rms + mx) + " |")
    return "\n".join(lines)


# --- figures -----------------------------------------------------------------------------------


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=100)
    return path


def figure_paths_3d(path: Path, recs: dict[str, FlightRecord]) -> Path:
    """Fig. 8 style: one 3-D panel per controller, path solid, reference dashed."""
    n = len(recs)
    fig = Figure(figsize=(4.2 * n, 4.4), layout="constrained")
    for i, (name, rec) in enumerate(recs.items()):
        a = fig.add_subplot(1, n, i + 1, projection="3d")
        a.plot(rec.p[:, 0], rec.p[:, 1], -rec.p[:, 2], linewidth=1.0, label="flown")
        a.plot(rec.p_d[:, 0], rec.p_d[:, 1], -rec.p_d[:, 2], "--", color="tab:red",
               linewidth=1.0, label="reference")
        a.set_title(f"({chr(97 + i)}) {label(name)}", fontsize="small")
        a.set_xlabel("x north [m]")
        a.set_ylabel("y east [m]")
        a.set_zlabel("altitude [m]")
    fig.axes[0].legend(loc="upper left", fontsize="small")
    fig.suptitle("Scenario 5: 3-D paths under the Eq. 47 loads")
    return _save(fig, path)


def figure_top_view(path: Path, recs: dict[str, FlightRecord]) -> Path:
    """Fig. 9 style: top view per controller (east right, north up), equal scales."""
    n = len(recs)
    fig = Figure(figsize=(3.6 * n, 4.0), layout="constrained")
    axes = fig.subplots(1, n, squeeze=False)[0]
    for i, (a, (name, rec)) in enumerate(zip(axes, recs.items(), strict=True)):
        a.plot(rec.p[:, 1], rec.p[:, 0], linewidth=1.0, label="flown")
        a.plot(rec.p_d[:, 1], rec.p_d[:, 0], "--", color="tab:red", linewidth=1.0,
               label="reference")
        a.set_title(f"({chr(97 + i)}) {label(name)}", fontsize="small")
        a.set_xlabel("y east [m]")
        a.set_aspect("equal", adjustable="datalim")
        a.grid(True, alpha=0.3)
    axes[0].set_ylabel("x north [m]")
    axes[0].legend(loc="best", fontsize="small")
    fig.suptitle("Scenario 5: top view")
    return _save(fig, path)


def figure_error_norms(path: Path, recs: dict[str, FlightRecord]) -> Path:
    """|p - p_d| over time for every controller, log scale."""
    fig = Figure(figsize=(9.0, 4.5), layout="constrained")
    a = fig.add_subplot()
    for name, rec in recs.items():
        e = np.linalg.norm(rec.p - rec.p_d, axis=1)
        a.semilogy(rec.t, np.maximum(e, 1e-6), linewidth=1.0, label=label(name))
    a.set_xlabel("t [s]")
    a.set_ylabel("|p - p_d| [m]")
    a.grid(True, which="both", alpha=0.3)
    a.legend(loc="best", fontsize="small")
    a.set_title("Scenario 5: position-error norm under the Eq. 47 loads")
    return _save(fig, path)


# --- the run -----------------------------------------------------------------------------------


def fly(name: str, scenario: str, vehicle_nominal: VehicleParams, vehicle_true: VehicleParams,
        duration_s: float | None = None) -> FlightRecord:
    """One in-process flight of controller ``name`` (its preset) in ``scenario``."""
    law = registry.select(name).build(vehicle_nominal)
    return run_closed_loop(load_scenario(scenario), load_flight_plan(scenario), law,
                           duration_s=duration_s, vehicle_true=vehicle_true,
                           vehicle_nominal=vehicle_nominal)


def run(controllers: tuple[str, ...], scenarios: tuple[str, ...], duration_s: float | None,
        out: Path, progress=None) -> dict:
    """Fly everything, write figures, metrics.json and scenario5.md into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    vn, vt = load_nominal_vehicle(), load_true_vehicle()
    results: dict[str, dict[str, dict]] = {}
    main_recs: dict[str, FlightRecord] = {}
    order = ((MAIN_SCENARIO,) if MAIN_SCENARIO in scenarios else ()) + tuple(
        s for s in scenarios if s != MAIN_SCENARIO)
    for scen in order:
        results[scen] = {}
        for name in controllers:
            t0 = time.perf_counter()
            rec = fly(name, scen, vn, vt, duration_s)
            m = flight_metrics(rec, vt, name)
            results[scen][name] = m
            if scen == MAIN_SCENARIO:
                main_recs[name] = rec
            if progress is not None:
                progress(scen, name, m, time.perf_counter() - t0)
    files = {}
    if main_recs:
        files["fig8"] = figure_paths_3d(out / "fig8_paths3d.png", main_recs)
        files["fig9"] = figure_top_view(out / "fig9_topview.png", main_recs)
        files["errors"] = figure_error_norms(out / "error_norms.png", main_recs)
    summary = {"main_scenario": MAIN_SCENARIO if main_recs else None,
               "controllers": list(controllers),
               "reconstructions": [n for n in controllers if n in registry.RECONSTRUCTIONS],
               "scenarios": results}
    files["metrics"] = write_metrics_json(out / "metrics.json", summary)
    files["markdown"] = out / "scenario5.md"
    files["markdown"].write_text(report_markdown(results))
    return {"results": results, "files": files}


def report_markdown(results: dict[str, dict[str, dict]]) -> str:
    """The tables of a run as Markdown."""
    parts = ["<!-- written by glmav-paper scenario5 -->",
             "Baselines marked *(reconstruction)* are this project's reconstructions of the "
             "structures of the paper's references [20] (LESO), [21] (FTDO), of PX4's cascaded "
             "PID, of INDI (Smeur et al., Tal and Karaman) and of Lee et al.'s SE(3) law, not "
             "the published laws (docs/baselines.md); they feed the reference forward through "
             "the flatness map. Every controller is tuned by the same procedure in Scenario 1 "
             "only and flown with those gains everywhere.", ""]
    if MAIN_SCENARIO in results:
        parts += [f"### {MAIN_SCENARIO}: the Eq. 47 loads", "", markdown_table(
            results[MAIN_SCENARIO]), ""]
    parts += ["### Scenarios 1-4: position error after 10 s", "", scenario_table(results), ""]
    for scen, rows in results.items():
        if scen != MAIN_SCENARIO:
            parts += [f"### {scen}", "", markdown_table(rows), ""]
    return "\n".join(parts)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="glmav-paper scenario5",
                                 description="every controller on the Scenario 2 loads and "
                                             "Scenarios 1-4: figures and tables")
    ap.add_argument("--out", type=Path, default=Path("runs") / "scenario5")
    ap.add_argument("--controllers", default=",".join(registry.names()),
                    help="comma-separated names (default: all registered)")
    ap.add_argument("--controller", action="append", default=[], metavar="NAME",
                    help="add a law to the table, e.g. one of your own as module:Class "
                         "(repeatable)")
    ap.add_argument("--scenarios", default=",".join(SCENARIOS),
                    help="comma-separated scenarios (default scenario1..scenario4)")
    ap.add_argument("--duration", type=float, default=None, help="seconds (default: scenario)")
    args = ap.parse_args(argv)
    names = tuple(n.strip() for n in args.controllers.split(",") if n.strip())
    names += tuple(n for n in args.controller if n not in names)
    scens = tuple(s.strip() for s in args.scenarios.split(",") if s.strip())
    try:
        if not names:
            raise ValueError(f"--controllers: give at least one (known: "
                             f"{', '.join(registry.names())})")
        for n in names:
            registry.select(n).build(load_nominal_vehicle())  # unknown or broken: exit 2
        if not scens:
            raise ValueError("--scenarios: give at least one")
        for s in scens:
            load_scenario(s)
        if args.duration is not None and not args.duration > 0:
            raise ValueError(f"--duration: must be > 0, got {args.duration}")
    except (ConfigError, ValueError) as exc:
        print(f"glmav-paper scenario5: {exc}", file=sys.stderr)
        return 2
    total = len(names) * len(scens)
    done = [0]

    def progress(scen: str, name: str, m: dict, wall: float) -> None:
        done[0] += 1
        print(f"  [{done[0]:2d}/{total}] {scen:<10} {name:<7} RMS "
              f"{m['rms_position_error_m']:.4f} m ({wall:.1f} s)", file=sys.stderr, flush=True)

    try:
        res = run(names, scens, args.duration, args.out, progress)
    except ContractError as exc:  # a user's law, at its first update
        print(f"glmav-paper scenario5: {exc}", file=sys.stderr)
        return 2
    print(res["files"]["markdown"].read_text())
    print(f"figures, metrics.json and scenario5.md in {args.out}/")
    return 0
