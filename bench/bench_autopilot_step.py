"""The autopilot's per-step work as its server runs it, without the sockets: the compiled
receive of the step's frames and the answer (``AutopilotCore.handle_bytes``) and the
ground-station telemetry tick (``GcsLinks.tick_sim``, every datagram to a port that keeps it),
timed at every step of an in-process flight with the simulator's real frames, us per step
(mean over the steps, and over the steps that did tick telemetry), and the CPU time of the two
(this thread's, ``time.thread_time``: what a busy machine's other processes do not inflate as
much as the wall clock); the telemetry's bytes (a digest: two trees that send the same bytes
print the same one).

``--tree PATH`` runs another checkout's packages instead of this one's (an A/B against a tree
without this script); ``--repeat N`` alternates nothing, it repeats and prints each run and the
medians.

    .venv/bin/python bench/bench_autopilot_step.py [--tree /path/to/other] [--seconds 10]
"""

from __future__ import annotations

import argparse
import hashlib
import statistics
import sys
import time
from pathlib import Path


def run(seconds: float, scenario: str) -> dict:
    import numpy as np

    from autopilot.control.gains import load_gains
    from autopilot.mavlink.links import GcsLinks
    from autopilot.mavlink.params import ParamSet
    from autopilot.mavlink.surface import GcsSurface
    from autopilot.navigation.flight_plan import load_flight_plan
    from autopilot.vehicle import load_nominal_vehicle
    from experiments.closed_loop import make_cores
    from glmav.mav.codec import StreamParser
    from sitl.scenario import load_scenario
    from sitl.vehicle import load_true_vehicle
    from sitl.wire import SimWire

    sc, plan, gains = load_scenario(scenario), load_flight_plan(scenario), load_gains("robust")
    vt, vn = load_true_vehicle(), load_nominal_vehicle()
    sim, ap = make_cores(sc, plan, gains, vt, vn)
    surface = GcsSurface(ap.flight, ParamSet(gains, ap.flight.config, vn), ap.home,
                         sysid=ap.sysid, compid=ap.compid)
    sent: list[bytes] = []

    class Port:
        def send(self, data: bytes) -> None:
            sent.append(data)

    links = GcsLinks(surface, ap, ports=[Port()])
    wire = SimWire(vt, sim.home)
    to_ap, to_sim = StreamParser(), StreamParser()
    n = int(round(seconds * 1000))
    rows = np.zeros((n, 2))
    clock, thread_cpu = time.perf_counter_ns, time.thread_time_ns
    cpu_ap = 0
    cpu0 = time.process_time()
    for k in range(n):
        data = wire.step_frames(sim)
        c0 = thread_cpu()
        t0 = clock()
        reply = ap.handle_bytes(to_ap, data)[1]
        t1 = clock()
        links.tick_sim(ap)
        t2 = clock()
        cpu_ap += thread_cpu() - c0
        cmd = wire.answer(to_sim, reply)[1]
        if cmd is not None:
            sim.u = cmd
        sim.step()
        rows[k] = (t1 - t0, t2 - t1)
    cpu = (time.process_time() - cpu0) / n * 1e6
    rows *= 1e-3
    keep = rows.sum(axis=1) < 500.0  # a step preempted for longer is left out
    ticked = keep & (rows[:, 1] > 10.0 * np.median(rows[:, 1]))
    return {"receive + answer": float(rows[keep, 0].mean()),
            "telemetry tick": float(rows[keep, 1].mean()),
            "tick, when it sent": float(rows[ticked, 1].mean()) if ticked.any() else float("nan"),
            "autopilot CPU (both)": cpu_ap / n * 1e-3,
            "loop CPU": cpu,
            "bytes": hashlib.sha256(b"".join(sent)).hexdigest()[:16]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tree", type=Path, default=Path(__file__).resolve().parents[1])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--scenario", default="scenario2")
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()
    sys.path.insert(0, str(args.tree.resolve()))
    runs = [run(args.seconds, args.scenario) for _ in range(args.repeat)]
    import autopilot

    tree = Path(autopilot.__file__).resolve().parents[1]  # where the packages came from
    print(f"{tree}: {args.scenario} / robust, {args.seconds:g} s at 1 kHz, us per step "
          f"(the whole loop's CPU includes the simulator's side)")
    for key in runs[0]:
        vals = [r[key] for r in runs]
        if key == "bytes":
            print(f"  {'telemetry bytes (sha256)':<28} {' '.join(sorted(set(vals)))}")
        else:
            med = statistics.median(vals)
            print(f"  {key:<28} {med:8.2f}  ({min(vals):.2f}-{max(vals):.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
