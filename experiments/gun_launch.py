"""``glmav-paper launch --out DIR``: the gun launch flown in one process, figures and metrics.

The simulator core with the ``launch`` scenario's world (``sitl.runtime.SimCore``, the launch
stepper of ``sitl.launch_sim``) and the autopilot core with its flight plan (the launch sequence
of ``autopilot.commander.launch`` in the FlightManager) exchange real MAVLink frames, exactly
as the two processes do (the quaternion, the accelerations and controls[4] only exist on the
wire): the closed loop of :mod:`experiments.closed_loop` with ``wire=True``, one record row per
simulator step.

Outputs in DIR: ``launch_path.png`` (3-D path coloured by phase), ``launch_time.png`` (altitude,
speed, tilt and Euler angles, body rates, rotor speeds against time, phases shaded),
``metrics.json`` and ``events.txt`` (the STATUSTEXTs with their times). Metrics: time from the
deployment command to stabilised hover (tilt < 5 deg, |v| < 0.5 m/s, |omega| < 0.5 rad/s and
staying so), altitude lost after the deployment, distance flown from the deployment to the stop,
peak body rate and tilt after the deployment, the share of control steps from the deployment to
the hand-over whose allocation saturated.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from autopilot.control import registry
from autopilot.control.recovery import (
    STABLE_RATE_MAX_RAD_S,
    STABLE_SPEED_MAX_M_S,
    STABLE_TILT_MAX_RAD,
)
from autopilot.navigation.flight_plan import load_flight_plan
from autopilot.vehicle import load_nominal_vehicle
from experiments.closed_loop import FlightRecord, fly, make_cores
from glmav.config import ConfigError
from glmav.params import VehicleParams
from sitl.scenario import load_scenario
from sitl.vehicle import load_true_vehicle

PHASES = ("tube", "ballistic", "deploying", "flying")  # sitl.launch.Phase values 0..3
MODES = ("LAUNCH", "RECOVER", "HOLD", "MISSION")


def tilt(x: np.ndarray) -> np.ndarray:
    """Angle between the shaft (body z) and the vertical, rad, of (N, 15) states."""
    qx, qy = x[:, 7], x[:, 8]
    n2 = np.sum(x[:, 6:10] ** 2, axis=1)
    return np.arccos(np.clip(1.0 - 2.0 * (qx * qx + qy * qy) / n2, -1.0, 1.0))


def stabilised_mask(x: np.ndarray) -> np.ndarray:
    """Tilt < 5 deg, |v| < 0.5 m/s and |omega| < 0.5 rad/s (true state; the bounds of
    autopilot.control.recovery.stabilised)."""
    return ((tilt(x) < STABLE_TILT_MAX_RAD)
            & (np.linalg.norm(x[:, 3:6], axis=1) < STABLE_SPEED_MAX_M_S)
            & (np.linalg.norm(x[:, 10:13], axis=1) < STABLE_RATE_MAX_RAD_S))


def first_hold(ok: np.ndarray, t: np.ndarray, hold_s: float | None) -> int:
    """Index of the first sample from which ``ok`` holds for ``hold_s`` (None: to the end of
    the record); len(ok) when never."""
    if hold_s is None:
        bad = np.flatnonzero(~ok)
        return 0 if bad.size == 0 else int(bad[-1]) + 1
    start = None
    for i in range(len(ok)):
        if not ok[i]:
            start = None
            continue
        if start is None:
            start = i
        if t[i] - t[start] >= hold_s - 1e-9:
            return start
    return len(ok)


def recovery_metrics(rec: FlightRecord, hold_s: float | None = None,
                     vehicle: VehicleParams | None = None) -> dict:
    """The metrics of the module doc, from the TRUE state after the deployment command;
    stabilised from the first time the criteria hold for ``hold_s`` (None: to the end). With
    ``vehicle`` (the true one), also the share of recovery steps with a rotor command at its
    speed limit (the law keeps its requests inside the allocation's box, so the allocation
    itself rarely saturates)."""
    t, x = rec.t, rec.x
    after = t >= rec.t_deploy_s
    if not np.isfinite(rec.t_deploy_s) or not after.any():
        return {"deployed": False}
    i0 = int(np.argmax(after))
    ok = stabilised_mask(x[i0:])
    i_st = i0 + first_hold(ok, t[i0:], hold_s)
    stabilised = i_st < len(t)
    i_end = i_st if stabilised else len(t) - 1
    alt = -x[:, 2]
    seg = slice(i0, i_end + 1)
    handover = rec.t_recovered_s if np.isfinite(rec.t_recovered_s) else t[-1]
    recov = (t >= rec.t_deploy_s) & (t <= handover)
    return {
        "deployed": True,
        "t_deploy_command_s": float(rec.t_deploy_s),
        "altitude_at_deploy_m": float(alt[i0]),
        "stabilised": bool(stabilised),
        "time_to_stabilised_s": float(t[i_st] - t[i0]) if stabilised else None,
        "t_recovered_event_s": float(rec.t_recovered_s) if np.isfinite(rec.t_recovered_s)
        else None,
        "altitude_lost_m": float(alt[i0] - alt[seg].min()),
        "distance_to_stop_m": float(np.linalg.norm(x[i_end, 0:3] - x[i0, 0:3])),
        "path_length_to_stop_m": float(np.sum(np.linalg.norm(np.diff(x[seg, 0:3], axis=0),
                                                             axis=1))),
        "speed_at_deploy_m_s": float(np.linalg.norm(x[i0, 3:6])),
        "peak_rate_rad_s": float(np.linalg.norm(x[i0:, 10:13], axis=1).max()),
        "peak_tilt_deg": float(np.degrees(tilt(x[i0:]).max())),
        "tilt_at_deploy_deg": float(np.degrees(tilt(x[i0:i0 + 1])[0])),
        "saturation_fraction": float(rec.saturated[recov].mean()) if recov.any() else 0.0,
        "rotor_at_limit_fraction": None if vehicle is None or not recov.any() else float(
            _at_limit(rec.u[recov], vehicle).mean()),
        "final_speed_m_s": float(np.linalg.norm(x[-1, 3:6])),
        "final_tilt_deg": float(np.degrees(tilt(x[-1:])[0])),
    }


def _at_limit(u: np.ndarray, p: VehicleParams) -> np.ndarray:
    """Steps whose rotor command sits at a speed limit (within 0.1 %)."""
    o1, o2 = u[:, 0], u[:, 1]
    return ((o1 >= 0.999 * p.omega1_max_rad_s) | (o2 >= 0.999 * p.omega2_max_rad_s)
            | (o1 <= 1.001 * p.omega1_min_rad_s) | (o2 <= 1.001 * p.omega2_min_rad_s))


def _shade(ax, rec: FlightRecord) -> None:
    colors = ("0.85", "#cfe2f3", "#fce5cd", "white")
    ph = rec.phase
    edges = np.flatnonzero(np.diff(ph)) + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [len(ph) - 1]])
    for s, e in zip(starts, ends, strict=True):
        if ph[s] < 3:
            ax.axvspan(rec.t[s], rec.t[e], color=colors[ph[s]], lw=0)
    for tv, style in ((rec.t_deploy_s, "--"), (rec.t_recovered_s, ":")):
        if np.isfinite(tv):
            ax.axvline(tv, color="k", ls=style, lw=0.8)


def write_figures(rec: FlightRecord, out: Path) -> list[Path]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    t, x = rec.t, rec.x
    fig = Figure(figsize=(8, 7))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    recovering = (rec.mode == 1) & (rec.phase == 3)
    groups = [(rec.phase == 0, "tube", "0.4"), (rec.phase == 1, "ballistic", "tab:blue"),
              (rec.phase == 2, "deploying", "tab:orange"),
              (recovering, "flying, recovery law", "tab:red"),
              ((rec.phase == 3) & ~recovering, "flying, selected controller", "tab:green")]
    for mask, label, color in groups:
        if mask.any():
            ax.plot(x[mask, 1], x[mask, 0], -x[mask, 2], ".", ms=1.5, color=color, label=label)
    half = 0.5 * max(np.ptp(x[:, 0]), np.ptp(x[:, 1]), 1.0)  # same scale north and east
    ax.set_xlim(x[:, 1].mean() - half, x[:, 1].mean() + half)
    ax.set_ylim(x[:, 0].mean() - half, x[:, 0].mean() + half)
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_zlabel("altitude [m]")
    ax.legend(loc="upper left", markerscale=6, fontsize=8)
    ax.set_title("gun launch: path by phase")
    p1 = out / "launch_path.png"
    fig.savefig(p1, dpi=120)

    fig = Figure(figsize=(10, 12))
    FigureCanvasAgg(fig)
    axs = fig.subplots(5, 1, sharex=True)
    eta = np.degrees(rec.eta)
    axs[0].plot(t, -x[:, 2])
    axs[0].set_ylabel("altitude [m]")
    axs[1].plot(t, np.linalg.norm(x[:, 3:6], axis=1), label="|v|")
    axs[1].plot(t, np.hypot(x[:, 3], x[:, 4]), label="horizontal")
    axs[1].plot(t, x[:, 5], label="v down")
    axs[1].set_ylabel("speed [m/s]")
    axs[1].legend(fontsize=8)
    axs[2].plot(t, np.degrees(tilt(x)), "k", label="tilt")
    for i, n in enumerate(("roll", "pitch", "yaw")):
        axs[2].plot(t, eta[:, i], lw=0.8, label=n)
    axs[2].set_ylabel("attitude [deg]")
    axs[2].legend(fontsize=8, ncol=4)
    for i, n in enumerate(("p", "q", "r")):
        axs[3].plot(t, x[:, 10 + i], label=n)
    axs[3].set_ylabel("body rates [rad/s]")
    axs[3].legend(fontsize=8)
    axs[4].plot(t, x[:, 13], label="Omega1 (upper)")
    axs[4].plot(t, x[:, 14], label="Omega2 (lower)")
    axs[4].set_ylabel("rotor speed [rad/s]")
    axs[4].set_xlabel("time [s] (shaded: tube, ballistic, deploying; -- deploy command, "
                      ": recovered)")
    axs[4].legend(fontsize=8)
    for a in axs:
        _shade(a, rec)
        a.grid(alpha=0.3)
    p2 = out / "launch_time.png"
    fig.savefig(p2, dpi=110)
    return [p1, p2]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="glmav-paper launch", description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="launch", help="a launch scenario (default launch)")
    ap.add_argument("--controller", default="paper", metavar="NAME",
                    help="the law the recovery hands over to (default paper)")
    ap.add_argument("--out", type=Path, default=Path("runs/launch"), help="output directory")
    ap.add_argument("--duration", type=float, default=None, help="seconds (default: scenario)")
    args = ap.parse_args(argv)
    try:
        scenario, plan = load_scenario(args.scenario), load_flight_plan(args.scenario)
        if scenario.launch is None or not plan.launch_start:
            raise ConfigError(f"{args.scenario}: not a launch scenario (needs a [launch] table "
                              "and [start] mode = \"launch\")")
        if args.duration is not None and not args.duration > 0.0:
            raise ConfigError(f"--duration: must be > 0, got {args.duration}")
        vt, vn = load_true_vehicle(), load_nominal_vehicle()
        law = registry.select(args.controller).build(vn)
    except (ConfigError, ValueError) as exc:
        print(f"glmav-paper launch: {exc}", file=sys.stderr)
        return 2
    sim, core = make_cores(scenario, plan, law, vt, vn)
    dur = scenario.duration_s if args.duration is None else args.duration

    def progress(t: float, total: float) -> None:
        print(f"\r  simulated {t:6.2f} / {total:.2f} s", end="", file=sys.stderr, flush=True)

    rec = fly(sim, core, dur, wire=True, progress=progress)
    print(file=sys.stderr)
    args.out.mkdir(parents=True, exist_ok=True)
    m = recovery_metrics(rec, vehicle=vt)
    m["controller"] = law.name
    m["wall_s"] = rec.wall_s
    (args.out / "metrics.json").write_text(json.dumps(m, indent=2) + "\n")
    (args.out / "events.txt").write_text("".join(f"{t:8.3f}  {s}\n" for t, s in rec.events))
    figs = write_figures(rec, args.out)
    for t, s in rec.events:
        print(f"  {t:8.3f} s  {s}")
    for k, v in m.items():
        print(f"  {k}: {v:.4g}" if isinstance(v, float) else f"  {k}: {v}")
    print(f"wrote {args.out / 'metrics.json'}, {', '.join(str(f) for f in figs)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
