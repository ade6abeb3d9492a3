"""Lockstep real-time factor, CPU per step and sensor->actuator latency at 1 kHz, with the
per-stage profile of one step.

Runs, in this order and on the same machine:
  0. the per-stage profile: the in-process loop with frames, each stage timed per step
     (robust mean, us) and the CPU time per step (time.process_time) of it and of 1.;
  1. in-process closed loop, cores joined directly (no codec),
  2. in-process closed loop exchanging the real MAVLink frames (--wire), the simulator's side
     of a step in one compiled call (sitl.lockstep.FusedStep, as fly runs it) and on its
     Python route (fused=False: the three sim stages of the profile),
  3. the two processes (glmav-sitl + glmav-autopilot, ground-station telemetry on) in lockstep
     over TCP loopback: started by hand with default options, the scheduler's placement
     (pairing off, where the tree has the option), busy-polling, and both pinned to one CPU
     (--cpu, what glmav-stack does).
Each process's CPU time per lockstep step comes from /proc (at "lockstep on") and wait4 (at
exit). ``--repeat N`` runs everything N times, alternating, and prints medians. The script runs
the tree it lives in (copy it into another worktree for an A/B).

    .venv/bin/python bench/bench_lockstep.py [--seconds 10] [--scenario scenario2] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import re
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this tree's packages, not another installed one

import numpy as np  # noqa: E402

from autopilot.control.gains import load_gains  # noqa: E402
from autopilot.navigation.flight_plan import load_flight_plan  # noqa: E402
from autopilot.vehicle import load_nominal_vehicle  # noqa: E402
from experiments import closed_loop  # noqa: E402
from experiments.closed_loop import make_cores, run_closed_loop  # noqa: E402
from glmav.mav.codec import StreamParser  # noqa: E402
from glmav.process import available_cpus  # noqa: E402
from sitl.lockstep import FusedStep  # noqa: E402
from sitl.scenario import load_scenario  # noqa: E402
from sitl.vehicle import load_true_vehicle  # noqa: E402
from sitl.wire import SimWire  # noqa: E402

SPIN = ("--spin-us", "1000")
TICK_S = 1.0 / os.sysconf("SC_CLK_TCK")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cpu_s(pid: int) -> float:
    """utime + stime of a running process, s."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) * TICK_S


def _wait_cpu_s(p: subprocess.Popen, timeout: float) -> float:
    """Wait for ``p``; its total CPU time (wait4), s."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        pid, status, ru = os.wait4(p.pid, os.WNOHANG)
        if pid:
            p.returncode = os.waitstatus_to_exitcode(status)
            return ru.ru_utime + ru.ru_stime
        time.sleep(0.02)
    p.kill()
    raise SystemExit(f"process {p.args[2]} did not end")


def _help(module: str) -> str:
    return subprocess.run([sys.executable, "-m", module, "--help"], cwd=ROOT,
                          capture_output=True, text=True).stdout


def lockstep(scenario: str, seconds: float, preset: str, extra: tuple[str, ...] = (),
             zenoh: bool = False) -> dict:
    port = free_port()
    py = sys.executable
    if zenoh:  # the sim link peer to peer, as glmav-stack --transport zenoh runs it
        sim_link = ("--link", f"zenoh:?listen=tcp/127.0.0.1:{port}")
        ap_link = ("--sim", f"zenoh:?connect=tcp/127.0.0.1:{port}")
    else:
        sim_link, ap_link = ("--port", str(port)), ("--sim-port", str(port))
    sim = subprocess.Popen([py, "-m", "sitl.server", "--scenario", scenario, "--duration",
                            str(seconds), "--instance", str(150 + port % 100), *sim_link,
                            *extra], cwd=ROOT, stderr=subprocess.PIPE, text=True)
    time.sleep(1.0)
    ap = subprocess.Popen([py, "-m", "autopilot.server", "--scenario", scenario, "--preset",
                           preset, *ap_link, "--once", "--instance",
                           str(150 + port % 100), *extra], cwd=ROOT,
                          stderr=subprocess.DEVNULL)
    err = []
    cpu0 = None
    for line in sim.stderr:
        err.append(line)
        if "lockstep on" in line:
            cpu0 = (_cpu_s(sim.pid), _cpu_s(ap.pid))
            break
    rest = sim.stderr.read()
    err.append(rest)
    cpu_sim = _wait_cpu_s(sim, 600)
    cpu_ap = _wait_cpu_s(ap, 30)
    text = "".join(err)
    m = re.search(r"latency median (\d+) us, p99 (\d+) us over (\d+) steps.* real-time factor "
                  r"([\d.]+)", text)
    if m is None or cpu0 is None:
        raise SystemExit("lockstep run failed:\n" + text)
    steps = int(m.group(3))
    return {"rtf": float(m.group(4)), "median_us": float(m.group(1)),
            "p99_us": float(m.group(2)),
            "cpu_sim_us": (cpu_sim - cpu0[0]) / steps * 1e6,
            "cpu_ap_us": (cpu_ap - cpu0[1]) / steps * 1e6}


# --- per-stage profile of one lockstep step (in-process, the frames the processes exchange) ----

STAGES = (
    ("sim: sensor synthesis and the step's frames (one call)", "sim_out"),
    ("autopilot: parse, decode (one call), encode the answer", "ap_wire"),
    ("autopilot: controller + observer + allocation", "control"),
    ("autopilot: reference and flight logic", "flight"),
    ("sim: parse the answer, apply it", "sim_parse"),
    ("sim: RK4 (4 derivative stages, ground contact)", "rk4"),
)


class _Timed:
    """Forwards to ``inner``; the time spent in the named methods goes to ``acc[key]``."""

    def __init__(self, inner, acc: dict, key: str, methods: tuple[str, ...]):
        self._inner = inner
        for name in methods:
            setattr(self, name, self._wrap(getattr(inner, name), acc, key))

    @staticmethod
    def _wrap(fn, acc, key):
        clock = time.perf_counter_ns

        def timed(*a, **k):
            t0 = clock()
            r = fn(*a, **k)
            acc[key] += clock() - t0
            return r
        return timed

    def __getattr__(self, name):
        return getattr(self._inner, name)


class _TimedFused(FusedStep):
    """FusedStep whose :meth:`advance` calls are timed (ns) into ``times``."""

    times: list[int] = []

    def advance(self, data):
        t0 = time.perf_counter_ns()
        r = super().advance(data)
        self.times.append(time.perf_counter_ns() - t0)
        return r


def _robust_mean_us(col: np.ndarray) -> float:
    """The mean of ``col`` (ns) in us, steps slower than 10x its median (preemptions) left
    out."""
    col = col * 1e-3
    return float(col[col <= 10.0 * max(float(np.median(col)), 0.05)].mean())


def stage_profile(scenario: str, preset: str, seconds: float) -> tuple[dict, dict]:
    """Per-stage us per step of the in-process loop with frames on the simulator's Python route
    (robust mean: steps slower than 10x the stage's median, i.e. preemptions, left out), the
    simulator's fused step as fly runs it (``fused``: FusedStep.advance, which stands for the
    three sim stages), and the CPU time per step (time.process_time) of that loop as fly runs
    it without the timers (fused), on the simulator's Python route, and of the direct one."""
    sc, plan, gains = load_scenario(scenario), load_flight_plan(scenario), load_gains(preset)
    vt, vn = load_true_vehicle(), load_nominal_vehicle()
    sim, ap = make_cores(sc, plan, gains, vt, vn)
    wire = SimWire(vt, sim.home)
    acc = dict.fromkeys(("control", "flight"), 0)
    ap.controller = _Timed(ap.controller, acc, "control", ("update", "initial_state"))
    ap.flight = _Timed(ap.flight, acc, "flight", ("armed", "reference", "after_control"))
    to_ap, to_sim = StreamParser(), StreamParser()
    n = int(round(seconds * 1000))
    keys = [k for _, k in STAGES]
    rows = np.zeros((n, len(keys)))
    clock = time.perf_counter_ns
    for k in range(n):
        acc["control"] = acc["flight"] = 0
        t0 = clock()
        data = wire.step_frames(sim)
        t1 = clock()
        reply = ap.handle_bytes(to_ap, data)[1]
        t2 = clock()
        cmd = wire.answer(to_sim, reply)[1]
        if cmd is not None:
            sim.u = cmd
        t3 = clock()
        sim.step()
        t4 = clock()
        c, f = acc["control"], acc["flight"]
        rows[k] = (t1 - t0, t2 - t1 - c - f, c, f, t3 - t2, t4 - t3)
    out = {key: _robust_mean_us(rows[:, i]) for i, key in enumerate(keys)}
    _TimedFused.times = []
    closed_loop.FusedStep = _TimedFused
    try:
        run_closed_loop(sc, plan, gains, duration_s=seconds, wire=True)
    finally:
        closed_loop.FusedStep = FusedStep
    out["fused"] = _robust_mean_us(np.array(_TimedFused.times, float))
    cpu = {}
    for form in ("fused", "python", "direct"):
        c0 = time.process_time()
        run_closed_loop(sc, plan, gains, duration_s=seconds, wire=form != "direct",
                        fused=form == "fused")
        cpu[form] = (time.process_time() - c0) / (n + 1) * 1e6
    return out, cpu


def round_trip_floors(n: int) -> dict[str, float]:
    """Median round trip (s) of a 200-byte ping-pong between two processes, no physics and no
    codec (bench/bench_zenoh.py): TCP loopback, the project's ZenohLink (ground-station
    links) and SimZenohLink (the sim link), zenoh's own FIFO."""
    sys.path.insert(0, str(ROOT / "bench"))
    import bench_zenoh as bz

    return {"TCP loopback (TcpStream)": float(np.median(bz.bench_tcp(n, 200))),
            "zenoh link (ZenohLink, peer)": float(np.median(bz.bench_zenoh_link(n, 200))),
            "zenoh sim link (SimZenohLink, peer)":
                float(np.median(bz.bench_zenoh_link(n, 200, "simlink"))),
            "zenoh raw (FIFO handler, peer)": float(np.median(bz.bench_zenoh_raw(n, 200)))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--scenario", default="scenario2")
    ap.add_argument("--preset", default="robust")
    ap.add_argument("--repeat", type=int, default=1, help="runs of everything (medians)")
    ap.add_argument("--no-processes", action="store_true", help="in-process rows only")
    ap.add_argument("--no-zenoh", action="store_true",
                    help="no zenoh lockstep row and no round-trip floors")
    args = ap.parse_args()
    sc, gains = load_scenario(args.scenario), load_gains(args.preset)
    plan = load_flight_plan(args.scenario)
    cpu = str(available_cpus()[0])
    runs = [("two processes, by hand, default options", ())]
    if "--pair" in _help("sitl.server"):
        runs.append(("two processes, scheduler's placement (--pair off)", ("--pair", "off")))
    runs += [("two processes, busy-poll 1000 us", SPIN),
             (f"two processes, both on CPU {cpu} (glmav-stack)", ("--cpu", cpu))]
    res: dict[str, list] = {}
    stage_runs: list[dict] = []
    for rep in range(args.repeat):
        print(f"run {rep + 1}/{args.repeat}", file=sys.stderr, flush=True)
        st, cpu = stage_profile(args.scenario, args.preset, min(args.seconds, 5.0))
        stage_runs.append(st)
        for label, wire, form in (("in-process, direct", False, "direct"),
                                  ("in-process, MAVLink frames", True, "fused"),
                                  ("in-process, MAVLink frames, sim's Python route", True,
                                   "python")):
            rec = run_closed_loop(sc, plan, gains, duration_s=args.seconds, wire=wire,
                                  fused=form == "fused")
            c = cpu[form]
            res.setdefault(label, []).append((args.seconds / rec.wall_s, np.nan, np.nan, c,
                                              np.nan))
        if args.no_processes:
            continue
        for label, extra in runs:
            r = lockstep(args.scenario, args.seconds, args.preset, extra)
            res.setdefault(label, []).append((r["rtf"], r["median_us"], r["p99_us"],
                                              r["cpu_sim_us"], r["cpu_ap_us"]))
        if args.no_zenoh:
            continue
        r = lockstep(args.scenario, args.seconds, args.preset, zenoh=True)
        res.setdefault("two processes, zenoh sim link (peer to peer)", []).append(
            (r["rtf"], r["median_us"], r["p99_us"], r["cpu_sim_us"], r["cpu_ap_us"]))
        for label, rtt in round_trip_floors(2000).items():
            res.setdefault(f"floor: ping-pong, {label}", []).append(
                (1e-3 / rtt, rtt * 1e6, np.nan, np.nan, np.nan))
    med = lambda xs: statistics.median(xs)  # noqa: E731
    print(f"\n{args.scenario} / {args.preset}, {args.seconds:g} s simulated at 1 kHz, "
          f"{os.cpu_count()} CPUs, medians of {args.repeat} run(s)")
    print("\nper-stage profile (in-process with frames), us per step")
    total = 0.0
    for label, key in STAGES:
        v = med([s[key] for s in stage_runs])
        total += v
        print(f"  {label:<62} {v:>7.1f}")
    print(f"  {'sum of the stages':<62} {total:>7.1f}")
    fused = med([s["fused"] for s in stage_runs])
    sim_keys = ("sim_out", "sim_parse", "rk4")
    print(f"  {'sim: the three sim stages in one FusedStep.advance (fly)':<62} {fused:>7.1f}")
    print(f"  {'sum with the sim stages fused (what fly runs)':<62} "
          f"{total - sum(med([s[k] for s in stage_runs]) for k in sim_keys) + fused:>7.1f}")
    print(f"\n{'loop':<52} {'x real time':>11} {'lat. median us':>14} {'p99 us':>7} "
          f"{'CPU us/step sim':>15} {'autopilot':>9}  x real time, each run")
    for label, vals in res.items():
        cols = [med([v[i] for v in vals]) for i in range(5)]
        each = " ".join(f"{v[0]:.1f}" for v in vals)  # the spread across the runs
        print(f"{label:<52} {cols[0]:>11.2f} {cols[1]:>14.0f} {cols[2]:>7.0f} {cols[3]:>15.1f} "
              f"{cols[4]:>9.1f}  {each}")
    print("(floor rows: the x real time a 1 kHz lockstep would reach if a step cost only the "
          "round trip; latency = the median round trip)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
