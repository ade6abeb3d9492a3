"""The recovery envelope measured with the closed loop, per control law and noise level.

Each sample is a deployment state flown by the two cores of the processes joined over real
MAVLink frames (``experiments.gun_launch``): the simulator's launch world (its launch
stepper, sensors, the HIL_STATE_QUATERNION estimate quantised on the wire; ``--noise`` lists
the scenario's relative measurement noise levels, default 0 and the paper's 0.03, with the
noise's position reference at the deployment point), the autopilot's launch sequence on that
estimate (deployment commanded at the first step by the apogee timer fallback, the recovery law
with the rotors spinning up from rest while the arms unfold, the hand-over to each law of
``--controller`` when stabilised, then HOLD). The TRUE vehicle is the simulator's, the law's the
autopilot's nominal one. ``--handover`` picks the hand-over: ``blend`` (the launch sequence's:
warm-up with the complementary filter, the command ramp, the filter kept;
autopilot.control.handover), ``blend-raw`` (the same start, then raw measurements) or
``switch`` (the law at once, no ramp, raw measurements after; only its start and hold point
filtered).

Sampler (seeded): tilt 60-120 deg from the hover attitude about a random horizontal axis, random
heading, cross body rates up to 5 rad/s in a random direction plus a shaft spin of 0-12 rad/s,
horizontal speed 0-30 m/s in a random direction, vertical speed +-2 m/s, at 150 m.

Success (stabilised hover within 6 s, at most 20 m lost): the recovered event (decided on the
estimate: stabilised for 0.2 s) came within 6 s of the deployment command, the TRUE state was
stabilised (tilt < 5 deg, |v| < 0.5 m/s, |omega| < 0.5 rad/s) at it, and at most 20 m of
altitude were lost. "Held 0.5 s" / "held 2 s": the TRUE state stays stabilised from the
recovered event through the warm-up, the blend and 0.5 s / 2 s of the selected law alone; the
largest tilt from the recovered event on is reported with it. Prints a progress line, then one
table row per (law, noise); writes ``envelope.json`` (and ``envelope.png`` for a single law and
noise level) to --out. The campaign engine (``experiments.campaign``) flies tracking runs without
the wire, so it does not carry the quaternion, the accelerations and controls[4] the launch
sequence needs: this loop does, on ``--workers`` processes.

    .venv/bin/python bench/bench_recovery_envelope.py [--samples 100] [--controller all]
        [--noise 0,0.03] [--handover blend] [--seed 15] [--workers 2]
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
from autopilot.control.handover import HandoverConfig
from autopilot.navigation.flight_plan import load_flight_plan
from autopilot.vehicle import load_nominal_vehicle
from experiments.closed_loop import fly, make_cores
from experiments.gun_launch import recovery_metrics, stabilised_mask, tilt
from glmav import frames
from sitl.launch import LaunchMode, Phase
from sitl.scenario import NoiseConfig, load_scenario
from sitl.vehicle import load_true_vehicle

LIMIT_S = 6.0
MAX_LOSS_M = 20.0
AFTER_HANDOVER_S = (0.5, 2.0)  # held windows, s after the selected law is alone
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

#: The hand-over variants: "blend" (the default LaunchSequence: warm-up with the filter, the
#: command ramp, the filter kept as the law's estimate), "blend-raw" (the same start, then the
#: law on the raw measurements) and "switch" (the selected law at once, no warm-up, no ramp,
#: raw measurements after; its start and hold point are still the filter's, which runs from the
#: 30 deg of tilt during the recovery).
HANDOVERS = {"blend": HandoverConfig(),
             "blend-raw": HandoverConfig(keep_filter=False),
             "switch": HandoverConfig(warmup_s=0.0, blend_s=0.0, keep_filter=False)}


def _init() -> None:
    _CTX.update(scenario=load_scenario("launch"), plan=load_flight_plan("launch"),
                vt=load_true_vehicle(), vn=load_nominal_vehicle())


def run_one(job: tuple[str, float, str, int, int]) -> dict:
    """Fly sample ``index`` of seed ``seed`` with ``controller``, relative noise ``noise`` and
    hand-over variant ``mode`` (its own generator: reproducible one by one)."""
    controller, noise, mode, index, seed = job
    rng = np.random.default_rng([seed, index])
    x0, params = sample_state(rng)
    c = _CTX
    sc = dataclasses.replace(c["scenario"], seed=seed * 100003 + index,
                             noise=NoiseConfig(relative_level=noise,
                                               position_ref_ned_m=(0.0, 0.0, -ALT_M)))
    law = registry.select(controller).build(c["vn"])
    sim, ap = make_cores(sc, c["plan"], law, c["vt"], c["vn"])
    sim.x = x0
    sim.launch.mode = LaunchMode(Phase.BALLISTIC)
    seq = ap.launch
    seq.handover = HANDOVERS[mode]
    seq.phase = LaunchPhase.BALLISTIC  # the shot is in flight: the apogee timer fires at once
    seq.t_launch_s = -seq.config.apogee_timeout_s
    h = seq.handover
    span = h.warmup_s + h.blend_s  # recovered event -> the selected law alone
    t_end = LIMIT_S + span + AFTER_HANDOVER_S[-1]

    def stop(s, a) -> bool:
        done = not seq.active and s.t_s >= seq.t_recovered_s + span + AFTER_HANDOVER_S[-1]
        return done or s.t_s >= t_end

    rec = fly(sim, ap, t_end, wire=True, stop=stop)
    m = recovery_metrics(rec, SETTLE_S, c["vt"])
    handed = not seq.active
    t_rec = seq.t_recovered_s
    at = np.abs(rec.t - t_rec) < 0.5e-3 if handed else np.zeros(len(rec.t), bool)
    t_h = t_rec - seq.t_apogee_s if handed else None
    true_ok = bool(handed and at.any() and stabilised_mask(rec.x[at]).all())
    row = {"controller": controller, "noise": noise, "handover": mode, "index": index,
           **params}
    for after in AFTER_HANDOVER_S:  # from the recovered event to `after` past the blend's end
        win = (rec.t >= t_rec) & (rec.t <= t_rec + span + after + 1e-9) if handed else None
        full = handed and rec.t[-1] >= t_rec + span + after - 1e-9
        row[f"held_{after:g}"] = bool(full and stabilised_mask(rec.x[win]).all())
    xp = rec.x[rec.t >= t_rec] if handed else rec.x[:0]
    ok = (t_h is not None and t_h <= LIMIT_S and true_ok
          and m["altitude_lost_m"] <= MAX_LOSS_M)
    row.update({
        "ok": bool(ok), "time_s": t_h, "true_ok": true_ok,
        "true_time_s": m.get("time_to_stabilised_s"),
        "loss_m": m["altitude_lost_m"], "peak_rate_rad_s": m["peak_rate_rad_s"],
        "peak_tilt_deg": m["peak_tilt_deg"], "saturation": m["saturation_fraction"],
        "post_tilt_deg": float(np.degrees(tilt(xp)).max()) if len(xp) else None,
        "post_speed_m_s": float(np.linalg.norm(xp[:, 3:6], axis=1).max()) if len(xp) else None,
        "rotor_at_limit": m["rotor_at_limit_fraction"]})
    return row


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


def _names(text: str) -> list[str]:
    out = registry.names() if text == "all" else tuple(x for x in text.split(",") if x)
    for n in out:
        if n not in registry.names():
            raise ValueError(f"unknown controller {n!r} (known: {', '.join(registry.names())})")
    return list(out)


def summary_table(rows: list[dict]) -> list[str]:
    """One line per (controller, noise, hand-over variant), markdown."""
    lines = ["| controller | noise | hand-over | stabilised <= 6 s | held 0.5 s after | "
             "held 2 s after | max tilt after the recovered event [deg] | time median / max [s] "
             "| loss max [m] |", "|---|---|---|---|---|---|---|---|---|"]
    keys = sorted({(r["controller"], r["noise"], r["handover"]) for r in rows},
                  key=lambda k: (registry.names().index(k[0]), k[1], k[2]))
    for key in keys:
        rs = [r for r in rows if (r["controller"], r["noise"], r["handover"]) == key]
        n = len(rs)
        tt = np.array([r["time_s"] for r in rs if r["time_s"] is not None])
        pt = [r["post_tilt_deg"] for r in rs if r["post_tilt_deg"] is not None]
        lines.append(
            f"| {key[0]} | {100 * key[1]:g} % | {key[2]} | {sum(r['ok'] for r in rs)}/{n} | "
            f"{sum(r['held_0.5'] for r in rs)}/{n} | {sum(r['held_2'] for r in rs)}/{n} | "
            f"{max(pt) if pt else math.nan:.1f} | "
            f"{np.median(tt) if tt.size else math.nan:.2f} / "
            f"{tt.max() if tt.size else math.nan:.2f} | {max(r['loss_m'] for r in rs):.1f} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=100)
    ap.add_argument("--seed", type=int, default=15)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--controller", default="all",
                    help="comma-separated registry names, or 'all' (default)")
    ap.add_argument("--noise", default="0,0.03",
                    help="comma-separated relative measurement noise levels (default 0 and the "
                         "paper's 0.03)")
    ap.add_argument("--handover", default="blend", choices=sorted(HANDOVERS),
                    help="blend (the sequence's hand-over), blend-raw (its start and ramp only) or "
                         "switch (no warm-up, no ramp, raw measurements after)")
    ap.add_argument("--indices", default=None,
                    help="comma-separated sample indices (default: 0 .. samples-1)")
    ap.add_argument("--out", type=Path, default=Path("runs/recovery_envelope"))
    args = ap.parse_args(argv)
    try:
        laws = _names(args.controller)
        noises = [float(x) for x in args.noise.split(",") if x]
        indices = (list(range(args.samples)) if args.indices is None
                   else [int(x) for x in args.indices.split(",") if x])
    except ValueError as e:
        print(f"bench_recovery_envelope: {e}", file=sys.stderr)
        return 2
    if (args.samples < 1 or args.workers < 1 or not noises or not indices
            or min(noises) < 0.0 or min(indices) < 0):
        print("bench_recovery_envelope: --samples, --workers must be >= 1, --noise >= 0",
              file=sys.stderr)
        return 2
    jobs = [(law, nz, args.handover, i, args.seed) for law in laws for nz in noises
            for i in indices]
    rows: list[dict] = []
    t0 = time.perf_counter()
    with mp.get_context("spawn").Pool(args.workers, _init) as pool:
        for r in pool.imap_unordered(run_one, jobs, chunksize=2):
            rows.append(r)
            n_ok = sum(x["ok"] for x in rows)
            el = time.perf_counter() - t0
            eta = el / len(rows) * (len(jobs) - len(rows))
            print(f"\r  {len(rows)}/{len(jobs)} flown, {n_ok} ok, {el:.0f} s, "
                  f"~{eta:.0f} s left", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    rows.sort(key=lambda r: (r["controller"], r["noise"], r["index"]))
    for line in summary_table(rows):
        print(line)
    for r in rows:
        if not (r["ok"] and r["held_2"]):
            print(f"  #{r['index']} {r['controller']} noise {r['noise']:g}: ok {r['ok']}, held "
                  f"0.5/2 s {r['held_0.5']}/{r['held_2']}, tilt {r['tilt_deg']:.0f} deg, v_h "
                  f"{r['v_h_m_s']:.1f} m/s, hand-over {r['time_s']}, post tilt "
                  f"{r['post_tilt_deg']}, post speed {r['post_speed_m_s']}, loss "
                  f"{r['loss_m']:.1f} m")
    args.out.mkdir(parents=True, exist_ok=True)
    written = []
    if len(laws) == 1 and len(noises) == 1:
        ok = sum(r["ok"] for r in rows)
        title = (f"recovery envelope, closed loop over MAVLink ({laws[0]}, noise "
                 f"{100 * noises[0]:g} %): {ok}/{len(rows)} within {LIMIT_S:g} s and "
                 f"{MAX_LOSS_M:g} m")
        written.append(figure(rows, args.out, title))
    summary = {"samples": len(indices), "seed": args.seed, "controllers": laws,
               "noise": noises, "handover": args.handover,
               "handover_config": dataclasses.asdict(HANDOVERS[args.handover]),
               "wall_s": time.perf_counter() - t0, "table": summary_table(rows), "rows": rows}
    (args.out / "envelope.json").write_text(json.dumps(summary, indent=1) + "\n")
    written.append(args.out / "envelope.json")
    print(f"wrote {', '.join(map(str, written))} ({summary['wall_s']:.0f} s wall)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
