"""``glmav-stack up``: sitl + autopilot per vehicle and one logger, as supervised processes.

The same services as ``docker/compose.yaml``, on this machine. Each run gets a directory
``runs/<timestamp>/`` with ``flight.tlog``, the processes' logs and (with ``--review``) the
figures, ``report.html`` and ``metrics.json``. Ctrl-C or the end of the simulated flight shuts
everything down cleanly; if a service dies, the others are stopped and the exit code says which
(10 + index in the order sitl-0, autopilot-0, sitl-1, ..., logger).

    glmav-stack up --scenario scenario2 --preset robust --review
"""

from __future__ import annotations

import argparse
import datetime as _dt
import signal
import subprocess
import sys
import time
from pathlib import Path

from glmav.mav.links import API_REMOTE_PORT, GCS_REMOTE_PORT, SIM_TCP_PORT

EXIT_SERVICE_BASE = 10


class Service:
    def __init__(self, name: str, argv: list[str], log_path: Path):
        self.name, self.argv, self.log_path = name, argv, log_path
        self.proc: subprocess.Popen | None = None
        self._log = None

    def start(self) -> None:
        self._log = self.log_path.open("w")
        self.proc = subprocess.Popen(self.argv, stdout=self._log, stderr=subprocess.STDOUT)

    def poll(self) -> int | None:
        return None if self.proc is None else self.proc.poll()

    def stop(self, timeout: float = 5.0) -> None:
        p = self.proc
        if p is not None and p.poll() is None:
            p.send_signal(signal.SIGTERM)
            try:
                p.wait(timeout)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        if self._log is not None:
            self._log.close()
            self._log = None


SPIN_US = 1000  # one vehicle as fast as possible: poll the sim link instead of sleeping


def plan_services(args, run_dir: Path) -> list[Service]:
    py = sys.executable
    out: list[Service] = []
    spin = ["--spin-us", str(SPIN_US)] if args.speed == 0 and args.vehicles == 1 else []
    for i in range(args.vehicles):
        sim = [py, "-m", "sitl.server", "--scenario", args.scenario, "--instance", str(i),
               "--speed", str(args.speed), "--truth-log", str(run_dir / f"truth-{i}.npz")]
        if args.duration is not None:
            sim += ["--duration", str(args.duration)]
        sim += spin
        out.append(Service(f"sitl-{i}", sim, run_dir / f"sitl-{i}.log"))
        ap = [py, "-m", "autopilot.server", "--scenario", args.scenario, "--preset", args.preset,
              "--instance", str(i), "--once", *spin]
        out.append(Service(f"autopilot-{i}", ap, run_dir / f"autopilot-{i}.log"))
    if not args.no_log:
        lg = [py, "-m", "gcs_tools.logger", "--out", str(run_dir / "flight.tlog")]
        for i in range(args.vehicles):
            lg += ["--connect", f"udpin:127.0.0.1:{GCS_REMOTE_PORT + i}"]
        out.append(Service("logger", lg, run_dir / "logger.log"))
    return out


class Interrupted(Exception):
    pass


def _interrupt(signum, frame):
    raise Interrupted()


def supervise(services: list[Service], poll_s: float = 0.1) -> tuple[int, str]:
    """Run until every simulator finished (0, "done"), a service failed (code, name), or a
    signal arrived (0, "interrupted")."""
    sims = [s for s in services if s.name.startswith("sitl-")]
    try:
        while True:
            for k, s in enumerate(services):
                rc = s.poll()
                if rc is not None and rc != 0:
                    return EXIT_SERVICE_BASE + k, f"{s.name} exited with code {rc}"
            if all(s.poll() == 0 for s in sims):
                return 0, "done"
            time.sleep(poll_s)
    except Interrupted:
        return 0, "interrupted"


def limit_violations(metrics: dict, limits: dict[str, float]) -> list[str]:
    """The ``KEY<=VALUE`` bounds a metrics dict breaks (NaN breaks any bound)."""
    bad = []
    for key, bound in limits.items():
        v = metrics.get(key)
        if v is None or not v <= bound:
            bad.append(f"{key} = {v} > {bound}")
    return bad


def review_run(run_dir: Path, limits: dict[str, float]):
    """Review the run's log; exit code 1 when a --limit is violated."""
    from gcs_tools.review import review
    from glmav.params import load_vehicle

    res = review(run_dir / "flight.tlog", run_dir, write_json=True,
                 limits=load_vehicle(nominal=True))
    bad = {i: limit_violations(m, limits) for i, m in res.metrics.items()}
    return (0 if not any(bad.values()) else 1), res, bad


def parse_limits(items: list[str]) -> dict[str, float]:
    out = {}
    for item in items:
        key, sep, val = item.partition("<=")
        try:
            out[key.strip()] = float(val)
        except ValueError:
            sep = ""
        if not sep:
            raise ValueError(f"--limit: expected KEY<=VALUE, got {item!r}")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="glmav-stack", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    up = sub.add_parser("up", help="start the stack")
    up.add_argument("--scenario", default="scenario2")
    up.add_argument("--preset", default="robust")
    up.add_argument("--speed", type=float, default=0.0, help="0 = as fast as possible")
    up.add_argument("--vehicles", type=int, default=1)
    up.add_argument("--duration", type=float, default=None, help="simulated s")
    up.add_argument("--run-dir", type=Path, default=None, help="default runs/<timestamp>")
    up.add_argument("--no-log", action="store_true", help="no logger")
    up.add_argument("--review", action="store_true", help="review the log when done")
    up.add_argument("--limit", action="append", default=[],
                    help="KEY<=VALUE pass/fail bound on a review metric (repeatable)")
    args = ap.parse_args(argv)
    try:
        if not 1 <= args.vehicles <= 16:
            raise ValueError(f"--vehicles: must be in [1, 16], got {args.vehicles}")
        if args.speed < 0:
            raise ValueError("--speed: must be >= 0")
        limits = parse_limits(args.limit)
        from sitl.scenario import load_scenario
        load_scenario(args.scenario)
    except ValueError as exc:
        print(f"glmav-stack: {exc}", file=sys.stderr)
        return 2
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    run_dir = args.run_dir or Path("runs") / stamp
    run_dir.mkdir(parents=True, exist_ok=True)
    services = plan_services(args, run_dir)
    signal.signal(signal.SIGTERM, _interrupt)
    signal.signal(signal.SIGINT, _interrupt)
    print(f"glmav-stack: run directory {run_dir}")
    for i in range(args.vehicles):
        print(f"  vehicle {i + 1}: sim tcp 127.0.0.1:{SIM_TCP_PORT + i}, ground station udp "
              f"{GCS_REMOTE_PORT + i}, scripts/MAVSDK udp {API_REMOTE_PORT + i}")
    logger = [s for s in services if s.name == "logger"]
    for s in logger + [s for s in services if s not in logger]:  # logger first: hears all
        s.start()
    wall0 = time.perf_counter()
    code, why = supervise(services)
    for s in services:  # autopilots leave by themselves (--once); the logger on SIGTERM
        s.stop()
    print(f"glmav-stack: {why} after {time.perf_counter() - wall0:.1f} s wall")
    if code != 0:
        log = services[code - EXIT_SERVICE_BASE].log_path
        print(f"glmav-stack: see {log}", file=sys.stderr)
        return code
    if args.review and not args.no_log:
        rc, res, bad = review_run(run_dir, limits)
        keys = ("rms_position_error_m", "max_position_error_m", "settling_time_5pct_s",
                "rms_yaw_error_rad", "max_tilt_rad", "saturation_fraction", "duration_s")
        ids = sorted(res.metrics)
        print(f"{'metric':<24}" + "".join(f"{'sysid ' + str(i):>12}" for i in ids))
        for k in keys:
            print(f"{k:<24}" + "".join(f"{res.metrics[i].get(k, float('nan')):>12.4g}"
                                        for i in ids))
        for i in ids:
            if bad[i]:
                print(f"glmav-stack: sysid {i} fails: {'; '.join(bad[i])}", file=sys.stderr)
        print(f"report: {res.html}")
        return rc
    return 0


if __name__ == "__main__":
    sys.exit(main())
