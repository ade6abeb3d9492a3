"""The recovery envelope measured with the closed loop (issue 15 phase 2, item 5).

Each sample is a deployment state flown by the two cores of the processes joined over real
MAVLink frames (``experiments.gun_launch``): the simulator's launch world (its launch
stepper, sensors, the HIL_STATE_QUATERNION estimate quantised on the wire; ``--noise`` adds the
scenario's relative measurement noise, e.g. the paper's 0.03), the autopilot's launch sequence
on that estimate (deployment commanded at the first step by the apogee timer fallback, the
recovery law with the rotors spinning up from rest while the arms unfold, the hand-over to
``--controller`` when stabilised, then HOLD). The TRUE vehicle is the simulator's, the law's the
autopilot's nominal one.

Sampler (seeded): tilt 60-120 deg from the hover attitude about a random horizontal axis, random
heading, cross body rates up to 5 rad/s in a random direction plus a shaft spin of 0-12 rad/s,
horizontal speed 0-30 m/s in a random direction, vertical speed +-2 m/s, at 150 m.

Success (issue 15: stabilised hover within 6 s, at most 20 m lost): the recovered event (the
hand-over, decided on the estimate: stabilised for 0.2 s) came within 6 s of the deployment
command, the TRUE state was stabilised (tilt < 5 deg, |v| < 0.5 m/s, |omega| < 0.5 rad/s) at
the hand-over, and at most 20 m of altitude were lost (the estimate lags the truth by a step
or two, so the 0.2 s window itself is not required of the truth). Each run ends 0.5 s after the
hand-over (at most 6.5 s); whether the selected controller keeps the true state stabilised
through that half second is reported separately ("held"), with its largest tilt and speed.
Prints a progress line, then a table; writes ``envelope.png`` and ``envelope.json`` to --out.
The campaign engine (``experiments.campaign``) flies tracking runs without the wire, so it does not
carry the quaternion, the accelerations and controls[4] the launch sequence needs: this loop
does, on ``--workers`` processes.

    .venv/bin/python bench/bench_recovery_envelope.py [--samples 1000] [--seed 15] [--workers 2]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import multiprocessing as mp
import sys
import time
from pathlib import Path

import numpy as np

from autopilot.commander.launch import LaunchPhase
from autopilot.control import registry
from autopilot.navigation.flight_plan import load_flight_plan
from experiments.closed_loop import fly, make_cores
from experiments.gun_launch import recovery_metrics, stabilised_mask, tilt
from glmav import frames
from glmav.params import load_vehicle
from sitl.launch import LaunchMode, Phase
from sitl.scenario import NoiseConfig, load_scenario

LIMIT_S = 6.0
MAX_LOSS_M = 20.0
AFTER_HANDOVER_S = 0.5
SETTLE_S = 0.2  # autopilot.commander.launch.LaunchConfig.settle_s
ALT_M = 150.0


def sample_state(rng: np.random.Generator) -> tuple[tuple[float, ...], dict]:
    """A deployment state (15 floats, rotors at rest) and its sampled parameters."""
    tilt = math.radians(rng.uniform(60.0, 120.0))
    tdir, psi = rng.uniform(-math.pi, math.pi), rng.uniform(-math.pi, math.pi)
    qt = (math.cos(0.5 * tilt), math.cos(tdir) * math.sin(0.5 * tilt),
          math.sin(tdir) * math.sin(0.5 * tilt), 0.0)
    q = frames.quat_multiply((math.cos(0.5 * psi), 0.0, 0.0, math.sin(0.5 * psi)), qt)
    w = rng.normal(size=3)
    w[2] = 0.0
    cross = rng.uniform(0.0, 5.0)
    w *= cross / np.linalg.norm(w)
    spin = rng.uniform(0.0, 12.0)
    vh, vd, vz = rng.uniform(0.0, 30.0), rng.uniform(-math.pi, math.pi), rng.uniform(-2.0, 2.0)
    x = (0.0, 0.0, -ALT_M, vh * math.cos(vd), vh * math.sin(vd), vz, *(float(a) for a in q),
         float(w[0]), float(w[1]), spin, 0.0, 0.0)
    return x, {"tilt_deg": math.degrees(tilt), "cross_rate_rad_s": cross, "spin_rad_s": spin,
               "v_h_m_s": vh, "v_z_m_s": vz}


_CTX: dict = {}


def _init(controller: str, noise: float) -> None:
    sc = load_scenario("launch")
    sc = dataclasses.replace(sc, noise=NoiseConfig(relative_level=noise,
                                                   position_ref_ned_m=(0.0, 0.0, -ALT_M)))
    _CTX.update(scenario=sc, plan=load_flight_plan("launch"), vt=load_vehicle(),
                vn=load_vehicle(nominal=True), controller=controller)


def run_one(job: tuple[int, int]) -> dict:
    """Fly sample ``index`` of seed ``seed`` (its own generator: reproducible one by one)."""
    index, seed = job
    rng = np.random.default_rng([seed, index])
    x0, params = sample_state(rng)
    c = _CTX
    sc = dataclasses.replace(c["scenario"], seed=seed * 100003 + index)
    law = registry.select(c["controller"]).build(c["vn"])
    sim, ap = make_cores(sc, c["plan"], law, c["vt"], c["vn"])
    sim.x = x0
    sim.launch.mode = LaunchMode(Phase.BALLISTIC)
    seq = ap.launch
    seq.phase = LaunchPhase.BALLISTIC  # the shot is in flight: the apogee timer fires at once
    seq.t_launch_s = -seq.config.apogee_timeout_s

    def stop(s, a) -> bool:
        done = not seq.active and s.t_s >= seq.t_recovered_s + AFTER_HANDOVER_S
        return done or s.t_s >= LIMIT_S + AFTER_HANDOVER_S

    rec = fly(sim, ap, LIMIT_S + AFTER_HANDOVER_S, wire=True, stop=stop)
    m = recovery_metrics(rec, SETTLE_S, c["vt"])
    handed = not seq.active
    post = rec.t > seq.t_recovered_s if handed else np.zeros(len(rec.t), bool)
    at = np.abs(rec.t - seq.t_recovered_s) < 0.5e-3 if handed else np.zeros(len(rec.t), bool)
    xp = rec.x[post]
    t_h = seq.t_recovered_s - seq.t_apogee_s if handed else None
    true_ok = bool(handed and at.any() and stabilised_mask(rec.x[at]).all())
    held = bool(handed and stabilised_mask(xp).all())
    ok = (t_h is not None and t_h <= LIMIT_S and true_ok
          and m["altitude_lost_m"] <= MAX_LOSS_M)
    return {"index": index, **params, "ok": bool(ok), "time_s": t_h, "true_ok": true_ok,
            "held": held, "true_time_s": m.get("time_to_stabilised_s"),
            "loss_m": m["altitude_lost_m"], "peak_rate_rad_s": m["peak_rate_rad_s"],
            "peak_tilt_deg": m["peak_tilt_deg"], "saturation": m["saturation_fraction"],
            "post_tilt_deg": float(np.degrees(tilt(xp)).max()) if len(xp) else None,
            "post_speed_m_s": float(np.linalg.norm(xp[:, 3:6], axis=1).max()) if len(xp)
            else None,
            "rotor_at_limit": m["rotor_at_limit_fraction"]}


def figure(rows: list[dict], out: Path, title: str) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    ok = np.array([r["ok"] for r in rows])
    tilt = np.array([r["tilt_deg"] for r in rows])
    vh = np.array([r["v_h_m_s"] for r in rows])
    tt = np.array([np.nan if r["time_s"] is None else r["time_s"] for r in rows])
    loss = np.array([r["loss_m"] for r in rows])
    fig = Figure(figsize=(13, 4.2))
    FigureCanvasAgg(fig)
    a1, a2, a3 = fig.subplots(1, 3)
    a1.scatter(vh[ok], tilt[ok], s=6, c=tt[ok], cmap="viridis", vmin=0, vmax=LIMIT_S)
    a1.scatter(vh[~ok], tilt[~ok], s=30, marker="x", color="red", label="failed")
    a1.set_xlabel("horizontal speed at deployment [m/s]")
    a1.set_ylabel("tilt at deployment [deg]")
    a1.set_title("samples (colour: time to stabilised)")
    if (~ok).any():
        a1.legend()
    a2.hist(tt[np.isfinite(tt)], bins=40)
    a2.axvline(LIMIT_S, color="r")
    a2.set_xlabel("deployment command to the hand-over (stabilised) [s]")
    a3.hist(loss, bins=40)
    a3.axvline(MAX_LOSS_M, color="r")
    a3.set_xlabel("altitude lost [m]")
    fig.suptitle(title)
    fig.tight_layout()
    p = out / "envelope.png"
    fig.savefig(p, dpi=110)
    return p


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=15)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--controller", default="paper", choices=registry.names())
    ap.add_argument("--noise", type=float, default=0.0,
                    help="relative measurement noise (default 0; the paper's scenarios: 0.03)")
    ap.add_argument("--out", type=Path, default=Path("runs/recovery_envelope"))
    args = ap.parse_args(argv)
    if args.samples < 1 or args.workers < 1 or args.noise < 0.0:
        print("bench_recovery_envelope: --samples, --workers must be >= 1, --noise >= 0",
              file=sys.stderr)
        return 2
    jobs = [(i, args.seed) for i in range(args.samples)]
    rows: list[dict] = []
    t0 = time.perf_counter()
    with mp.get_context("spawn").Pool(args.workers, _init, (args.controller, args.noise)) as pool:
        for r in pool.imap_unordered(run_one, jobs, chunksize=4):
            rows.append(r)
            n_ok = sum(x["ok"] for x in rows)
            el = time.perf_counter() - t0
            eta = el / len(rows) * (args.samples - len(rows))
            print(f"\r  {len(rows)}/{args.samples} flown, {n_ok} ok, {el:.0f} s, "
                  f"~{eta:.0f} s left", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    rows.sort(key=lambda r: r["index"])
    ok = [r for r in rows if r["ok"]]
    tt = np.array([r["time_s"] for r in rows if r["time_s"] is not None])
    loss = np.array([r["loss_m"] for r in rows])
    frac = len(ok) / len(rows)
    post_t = np.array([r["post_tilt_deg"] for r in rows if r["post_tilt_deg"] is not None])
    post_v = np.array([r["post_speed_m_s"] for r in rows if r["post_speed_m_s"] is not None])
    if post_t.size:
        print(f"after the hand-over ({AFTER_HANDOVER_S:g} s): largest tilt median "
              f"{np.median(post_t):.1f} / max {post_t.max():.1f} deg, largest speed median "
              f"{np.median(post_v):.2f} / max {post_v.max():.2f} m/s")
    held = sum(r["held"] for r in rows)
    print(f"held through {AFTER_HANDOVER_S:g} s after the hand-over (true state stabilised): "
          f"{held}/{len(rows)}")
    print(f"| samples | stabilised <= {LIMIT_S:g} s, loss <= {MAX_LOSS_M:g} m | time median / "
          "p95 / max [s] | loss median / p95 / max [m] | peak rate max [rad/s] |")
    print("|---|---|---|---|---|")
    print(f"| {len(rows)} | {len(ok)} ({100 * frac:.1f} %) | {np.median(tt):.2f} / "
          f"{np.percentile(tt, 95):.2f} / {tt.max():.2f} | {np.median(loss):.1f} / "
          f"{np.percentile(loss, 95):.1f} / {loss.max():.1f} | "
          f"{max(r['peak_rate_rad_s'] for r in rows):.1f} |")
    for r in rows:
        if not r["ok"]:
            print(f"  failed #{r['index']}: tilt {r['tilt_deg']:.0f} deg, v_h {r['v_h_m_s']:.1f}"
                  f" m/s, cross rate {r['cross_rate_rad_s']:.1f}, spin {r['spin_rad_s']:.1f}, "
                  f"hand-over {r['time_s']}, true state ok {r['true_ok']}, loss "
                  f"{r['loss_m']:.1f} m")
    args.out.mkdir(parents=True, exist_ok=True)
    title = (f"recovery envelope, closed loop over MAVLink ({args.controller}, noise "
             f"{100 * args.noise:g} %): {len(ok)}/{len(rows)} within {LIMIT_S:g} s and "
             f"{MAX_LOSS_M:g} m")
    fig = figure(rows, args.out, title)
    summary = {"samples": len(rows), "ok": len(ok), "fraction": frac, "seed": args.seed,
               "controller": args.controller, "noise": args.noise,
               "wall_s": time.perf_counter() - t0, "rows": rows}
    (args.out / "envelope.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(f"wrote {fig}, {args.out / 'envelope.json'} ({summary['wall_s']:.0f} s wall)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
