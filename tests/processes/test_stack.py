"""glmav-stack up: the main job (make sim) checked by its metrics, and its bad-input exits."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from gcs_tools.logs.tlog import read_tlog
from gcs_tools.stack.stack import limit_violations, main, parse_limits
from tests.procs import ROOT, free_instance, free_port

pytestmark = [pytest.mark.processes, pytest.mark.slow]


def make_sim_recipe() -> str:
    """The shell line ``make sim`` runs (``make -n``), its glmav-stack path made this venv's."""
    cp = subprocess.run(["make", "-n", "sim"], cwd=ROOT, capture_output=True, text=True,
                        timeout=60)
    line = [x for x in cp.stdout.splitlines() if "glmav-stack up" in x]
    assert cp.returncode == 0 and len(line) == 1, cp.stdout + cp.stderr
    stack = Path(sys.executable).with_name("glmav-stack")
    return line[0].replace(line[0].split()[0], str(stack), 1)


def test_make_sim_flight_meets_its_metrics(tmp_path):
    """``make sim``'s own recipe, run by the shell as make runs it: Scenario 2 loads, robust
    preset, through the real processes and the logged telemetry: RMS position error after 10 s
    <= 5 cm (issue target), read back from the .tlog."""
    run = tmp_path / "run"
    # a free vehicle instance, so a vehicle the user has up on instance 0 is not disturbed
    k = free_instance(range(141, 161))
    assert k is not None, "no free vehicle instance in 141..160"
    cp = subprocess.run(["sh", "-c",
                         f"{make_sim_recipe()} --run-dir '{run}' --first-instance {k}"],
                        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert cp.returncode == 0, cp.stdout + cp.stderr
    m = json.loads((run / "metrics.json").read_text())
    assert m["rms_position_error_m"] <= 0.05
    assert m["duration_s"] > 35.0  # the whole 40 s flight was logged
    assert (run / "report.html").stat().st_size > 1000
    records, report = read_tlog(run / "flight.tlog")
    assert report.bytes_skipped == 0 and len(records) > 5000
    assert "rms_position_error_m" in cp.stdout and "report:" in cp.stdout


@pytest.mark.parametrize("argv", [["up", "--vehicles", "0"], ["up", "--scenario", "nope"],
                                  ["up", "--limit", "rms<0.1"], ["up", "--speed", "-1"]])
def test_bad_arguments_exit_2_with_one_line(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("glmav-stack: ") and err.count("\n") == 1


def test_limits_parse_and_nan_fails_every_bound():
    lim = parse_limits(["rms_position_error_m<=0.05", "max_tilt_rad <= 0.7"])
    assert lim == {"rms_position_error_m": 0.05, "max_tilt_rad": 0.7}
    assert limit_violations({"rms_position_error_m": 0.02, "max_tilt_rad": 0.3}, lim) == []
    assert len(limit_violations({"rms_position_error_m": float("nan"), "max_tilt_rad": 0.8},
                                lim)) == 2


def _plan(transport: str, n: int, tmp_path):
    from gcs_tools.stack.stack import build_parser, plan_services

    args = build_parser().parse_args(
        ["up", "--scenario", "hover", "--preset", "paper", "--vehicles", str(n),
         "--transport", transport, "--zenoh-port", str(free_port())])
    return args, plan_services(args, tmp_path)


def test_free_loopback_ports_are_distinct_and_bindable():
    """The zenoh sim-link ports of a stack: all bound at once, so never one port twice (one
    bound and released at a time, the kernel can return a port it just handed out)."""
    import socket

    from gcs_tools.stack.stack import free_loopback_ports

    ports = free_loopback_ports(256)
    assert len(set(ports)) == 256
    with socket.socket() as s:
        s.bind(("127.0.0.1", ports[0]))  # released again: free for the sim to listen on


@pytest.mark.parametrize("transport", ["udp", "zenoh"])
def test_vehicles_get_distinct_sysids_by_construction(transport, tmp_path):
    """The stack has no way to give two vehicles one sysid: vehicle i is --instance i (sysid
    1 + i) for both its processes, nothing else sets a sysid, and on zenoh each pair has its
    own sim-link port."""
    n = 16
    args, services = _plan(transport, n, tmp_path)
    inst = {}
    for s in services:
        assert "--sysid" not in s.argv and not any("sysid=" in a for a in s.argv)
        if "--instance" in s.argv:
            inst.setdefault(s.name.split("-")[0], []).append(
                int(s.argv[s.argv.index("--instance") + 1]))
    assert inst == {"sitl": list(range(n)), "autopilot": list(range(n))}
    assert {1 + i for i in inst["sitl"]} == set(range(1, n + 1))
    names = [s.name for s in services]
    if transport == "zenoh":
        assert len(set(args.sim_ports)) == n
        assert names[-3:] == ["logger", "bridge", "router"]
    else:
        assert names[-1] == "logger"


def test_three_vehicles_over_zenoh_one_logger_and_the_bridge(tmp_path):
    """--transport zenoh --vehicles 3: every sim/GCS link on zenoh, one .tlog with 3 sysids
    (from zenoh), and the bridge makes all three visible on a UDP port."""
    import socket
    import threading

    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    udp.bind(("127.0.0.1", 0))
    udp.settimeout(0.2)
    seen: set[int] = set()
    stop = threading.Event()

    def listen():
        while not stop.is_set():
            try:
                data = udp.recv(65536)
            except OSError:
                continue
            if len(data) > 9 and data[0] == 0xFD and data[7:10] == b"\0\0\0":
                seen.add(data[5])

    t = threading.Thread(target=listen, daemon=True)
    t.start()
    run = tmp_path / "run"
    try:
        cp = subprocess.run([sys.executable, "-m", "gcs_tools.stack.stack", "up",
                             "--transport", "zenoh",
                             "--vehicles", "3", "--scenario", "hover", "--preset", "paper",
                             "--duration", "3", "--zenoh-port", str(free_port()),
                             "--bridge-udp", str(udp.getsockname()[1]), "--run-dir", str(run)],
                            cwd=ROOT, capture_output=True, text=True, timeout=180)
    finally:
        stop.set()
        t.join(2)
        udp.close()
    assert cp.returncode == 0, cp.stdout + cp.stderr
    assert "zenoh:?mode=client&connect=tcp/127.0.0.1:" in cp.stdout
    assert "UDP (glmav-gcs bridge)" in cp.stdout
    for i in range(3):
        text = (run / f"sitl-{i}.log").read_text()
        assert "lockstep steps 3000, freewheel 0, timeouts 0" in text, text
        assert "connected to the simulator at zenoh" in (run / f"autopilot-{i}.log").read_text()
    records, report = read_tlog(run / "flight.tlog")
    assert report.bytes_skipped == 0
    assert {r.sysid for r in records} == {1, 2, 3}
    assert seen == {1, 2, 3}


@pytest.mark.parametrize("transport", ["udp", "zenoh"])
def test_each_lockstep_pair_shares_one_cpu_on_tcp_only(transport, tmp_path):
    """udp/TCP: sitl-i and autopilot-i get the same --cpu, pairs go round the CPUs; zenoh (its
    I/O threads want their own CPU) and --no-pin leave placement to the scheduler."""
    from glmav.process import available_cpus

    cpus = available_cpus()
    _, services = _plan(transport, 4, tmp_path)
    pinned = {s.name: s.argv[s.argv.index("--cpu") + 1] for s in services if "--cpu" in s.argv}
    if transport == "zenoh":
        assert pinned == {}
        return
    assert pinned == {f"{kind}-{i}": str(cpus[i % len(cpus)])
                      for i in range(4) for kind in ("sitl", "autopilot")}
