"""Flights whose sim link and ground-station links ride zenoh, through the real processes.

Each test starts its own glmav-router on a free port; ground-station links are its clients and
each sim link is a direct peer-to-peer connection on another free port (what glmav-stack does),
so parallel tests cannot see each other's samples. Vehicle instances 150..250 keep the default
UDP ports of other tests' vehicles out of the way.
"""

from __future__ import annotations

import itertools
import os
import signal
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as c

from gcs_tools.logs.tlog import read_tlog
from glmav.mav.connection import open_link
from tests.procs import Proc, free_port

pytestmark = pytest.mark.processes

TIMEOUT = 20.0  # s: bound of the waits for a child process on a loaded 2-core machine
_instances = itertools.count(150 + os.getpid() % 50)


def _instance() -> int:
    return next(_instances)


class Router:
    def __init__(self, port: int | None = None):
        self.port = port or free_port()
        self.proc = Proc("gcs_tools.stack.router", "--listen", f"tcp/127.0.0.1:{self.port}")
        assert self.proc.wait_for("listening on", TIMEOUT) is not None, self.proc.text()

    @property
    def bus(self) -> str:
        return f"zenoh:?mode=client&connect=tcp/127.0.0.1:{self.port}"


@pytest.fixture
def router():
    r = Router()
    yield r
    r.proc.terminate()


def _pair(router: Router, instance: int, scenario: str, duration: float, truth, *,
          speed: float = 0.0, gcs: bool = True, once: bool = True,
          ap_extra: tuple[str, ...] = ()):
    """A simulator listening on a free port (peer to peer) and its autopilot, GCS on the router;
    the port is ``sim.port``."""
    sim_port = free_port()
    sim = Proc("sitl.server", "--scenario", scenario, "--duration", str(duration),
               "--instance", str(instance), "--speed", str(speed),
               "--link", f"zenoh:?listen=tcp/127.0.0.1:{sim_port}", "--truth-log", str(truth))
    assert sim.wait_for("listening on zenoh", TIMEOUT) is not None, sim.text()
    ap_args = ["--scenario", scenario, "--instance", str(instance), *(["--once"] * once),
               "--sim", f"zenoh:?connect=tcp/127.0.0.1:{sim_port}"]
    ap_args += ["--gcs", router.bus] if gcs else ["--no-gcs"]
    ap = Proc("autopilot.server", *ap_args, *ap_extra)
    sim.port = sim_port
    return sim, ap


def _tcp_pair(instance: int, scenario: str, duration: float, truth):
    port = free_port()
    sim = Proc("sitl.server", "--scenario", scenario, "--duration", str(duration),
               "--port", str(port), "--truth-log", str(truth))
    assert sim.wait_for("listening", TIMEOUT) is not None, sim.text()
    ap = Proc("autopilot.server", "--scenario", scenario, "--sim-port", str(port), "--once",
              "--no-gcs")
    return sim, ap


def _finish(sim: Proc, ap: Proc, timeout: float = 120.0) -> None:
    try:
        assert sim.wait(timeout) == 0, sim.text()
        assert ap.wait(30) == 0, ap.text()
    finally:
        sim.kill()
        ap.kill()


@pytest.mark.slow
@pytest.mark.parametrize("scenario,duration", [("hover", 3.0), ("circle", 6.0)])
def test_zenoh_lockstep_flies_the_same_trajectory_as_tcp(tmp_path, router, scenario, duration):
    """Same scenario and seed over TCP and over zenoh (sim link and GCS link): the same
    trajectory bit for bit, one actuator message per sensor step, no freewheeling."""
    i = _instance()
    sim, ap = _tcp_pair(i, scenario, duration, tmp_path / "tcp.npy")
    _finish(sim, ap)
    sim, ap = _pair(router, i, scenario, duration, tmp_path / "zenoh.npy")
    _finish(sim, ap)
    assert "freewheel 0, timeouts 0" in sim.text()
    assert f"lockstep steps {round(duration * 1000)}" in sim.text()
    assert f"sensor messages {round(duration * 1000) + 1}, rejected 0, out of order 0" in ap.text()
    tcp, zen = np.load(tmp_path / "tcp.npy"), np.load(tmp_path / "zenoh.npy")
    assert zen["t"].shape == tcp["t"].shape == (round(duration * 1000) + 1,)
    np.testing.assert_array_equal(zen["x"], tcp["x"])
    np.testing.assert_array_equal(zen["u"], tcp["u"])
    assert np.abs(zen["x"][:, 0:3]).max() > 0.0  # it flew somewhere (not all zeros)


def _recv_until(link, pred, timeout: float):
    """The first pymavlink message from ``link`` satisfying ``pred`` within ``timeout``."""
    mav = c.MAVLink(None)
    mav.robust_parsing = True
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if not link.wait(0.1):
            continue
        for m in mav.parse_buffer(link.recv()) or []:
            if pred(m):
                return m
    return None


@pytest.fixture
def flight(tmp_path, router):
    """One vehicle flying hover at real time for up to 60 s, both links on zenoh."""
    i = _instance()
    sim, ap = _pair(router, i, "hover", 60.0, tmp_path / "truth.npy", speed=1.0)
    assert sim.wait_for("lockstep on", TIMEOUT) is not None, sim.text() + ap.text()
    yield router, i + 1, sim, ap
    for p in (sim, ap):
        p.terminate()


def test_zenoh_gcs_client_sees_heartbeat_and_gets_command_ack(flight):
    router, sysid, sim, ap = flight
    gcs = open_link(f"{router.bus}&sysid={sysid}", role="gcs")
    try:
        hb = _recv_until(gcs, lambda m: m.get_type() == "HEARTBEAT", 5.0)
        assert hb is not None and hb.get_srcSystem() == sysid
        assert hb.autopilot == c.MAV_AUTOPILOT_PX4
        mav = c.MAVLink(None, srcSystem=255, srcComponent=190)
        cmd = c.MAVLink_command_long_message(sysid, 1, c.MAV_CMD_REQUEST_MESSAGE, 0,
                                             c.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0,
                                             0)
        ack = None
        for _ in range(5):  # the first frames may precede the routes to the vehicle
            gcs.send(cmd.pack(mav))
            ack = _recv_until(gcs, lambda m: m.get_type() == "COMMAND_ACK", 1.0)
            if ack is not None:
                break
        assert ack is not None, ap.text()
        assert (ack.command, ack.result) == (c.MAV_CMD_REQUEST_MESSAGE, c.MAV_RESULT_ACCEPTED)
    finally:
        gcs.close()


def test_garbage_on_the_keys_does_not_stop_the_flight(flight):
    """Random bytes, truncated frames and bad-CRC frames published on sim/sensor,
    sim/actuator and mavlink/in for 1 s: the lockstep never times out and the vehicle still
    answers a ground station."""
    import zenoh

    from glmav.mav.zenoh_config import ZenohOptions, build_config

    router, sysid, sim, ap = flight
    valid = c.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(c.MAVLink(None, 255, 190))
    bad_crc = valid[:-1] + bytes([valid[-1] ^ 0xFF])
    rng = np.random.default_rng(7)
    opts = ZenohOptions(mode="client", connect=(f"tcp/127.0.0.1:{router.port}",))
    s = zenoh.open(build_config(opts))
    sent = 0
    try:
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            junk = rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8).tobytes()
            for key in ("sim/sensor", "sim/actuator", "mavlink/in"):
                for payload in (junk, b"\xfd\xff" + junk[:5], bad_crc, valid[:7]):
                    s.put(f"glmav/{sysid}/{key}", payload)
                    sent += 1
            time.sleep(0.005)
    finally:
        s.close()
    assert sent > 100
    time.sleep(0.5)
    assert sim.p.poll() is None and ap.p.poll() is None
    assert "no HIL_ACTUATOR_CONTROLS" not in sim.text()
    gcs = open_link(f"{router.bus}&sysid={sysid}", role="gcs")
    try:
        assert _recv_until(gcs, lambda m: m.get_type() == "HEARTBEAT", 5.0) is not None
    finally:
        gcs.close()
    sim.p.send_signal(signal.SIGTERM)
    assert sim.wait(TIMEOUT) == 0
    assert "timeouts 0" in sim.text()


def test_duplicate_sysid_on_zenoh_is_refused(router):
    """A second autopilot with the same sysid on the same zenoh bus exits 2 with one line,
    while the first keeps running; another sysid is accepted."""
    i = _instance()
    args = ["--scenario", "hover", "--sim", f"zenoh:?connect=tcp/127.0.0.1:{free_port()}",
            "--gcs", router.bus]
    first = Proc("autopilot.server", "--instance", str(i), *args)
    other = None
    try:
        assert first.wait_for("waiting for the simulator", TIMEOUT) is not None, first.text()
        second = Proc("autopilot.server", "--instance", str(i), *args)
        assert second.wait(TIMEOUT) == 2, second.text()
        assert second.text() == (f"glmav-autopilot: sysid {i + 1} already in use: another "
                                 f"autopilot holds glmav/{i + 1}/alive on zenoh")
        assert first.p.poll() is None
        other = Proc("autopilot.server", "--instance", str(i + 1), *args)
        assert other.wait_for("waiting for the simulator", TIMEOUT) is not None, other.text()
    finally:
        for p in (first, other):
            if p is not None:
                p.terminate()


def test_duplicate_sysid_on_udp_is_refused():
    """Two autopilots of one instance on the default UDP links: the second cannot bind the
    PX4 ports and says so in one line (exit 2), no traceback."""
    i = 200 + os.getpid() % 50
    args = ["--scenario", "hover", "--instance", str(i), "--sim-port", str(free_port())]
    first = Proc("autopilot.server", *args)
    try:
        assert first.wait_for("waiting for the simulator", TIMEOUT) is not None, first.text()
        second = Proc("autopilot.server", *args)
        assert second.wait(TIMEOUT) == 2, second.text()
        out = second.text()
        assert out.startswith(f"glmav-autopilot: sysid {i + 1} already in use: udp 127.0.0.1:"
                              f"{18570 + i} is taken")
        assert out.count("\n") == 0 and "Traceback" not in out
    finally:
        first.terminate()


@pytest.mark.slow
def test_router_restart_during_a_flight(tmp_path):
    """Kill the router mid-flight and start it again on its port: the sim link (peer to peer)
    never stalls, and the logger, a router client, records telemetry again after the restart."""
    router = Router()
    i = _instance()
    log = Proc("gcs_tools.logs.logger", "--connect", router.bus, "--out", str(tmp_path / "f.tlog"))
    sim = ap = None
    try:
        assert log.wait_for("recording", TIMEOUT) is not None, log.text()
        sim, ap = _pair(router, i, "hover", 12.0, tmp_path / "truth.npy", speed=1.0)
        assert sim.wait_for("lockstep on", TIMEOUT) is not None, sim.text() + ap.text()
        time.sleep(1.0)
        router.proc.kill()
        t_down = time.time()
        time.sleep(1.5)
        router = Router(router.port)
        t_up = time.time()
        assert sim.wait(60) == 0, sim.text()
        assert "freewheel 0, timeouts 0" in sim.text()
        assert "lockstep steps 12000" in sim.text()
        assert ap.wait(TIMEOUT) == 0, ap.text()
        time.sleep(0.5)
        log.p.send_signal(signal.SIGTERM)
        assert log.wait(TIMEOUT) == 0, log.text()
    finally:
        for p in (sim, ap, log, router.proc):
            if p is not None:
                p.terminate()
    records, _ = read_tlog(tmp_path / "f.tlog")
    stamps = np.array([r.t_us for r in records]) * 1e-6
    hb = [r for r in records if r.msgid == 0 and r.sysid == i + 1]
    assert (stamps < t_down).sum() > 100  # telemetry before the kill
    assert (stamps > t_up).sum() > 100, "telemetry did not resume after the restart"
    assert len(hb) >= 5


def test_logger_warns_about_two_heartbeat_sources_with_one_sysid(tmp_path, router):
    """Two zenoh sessions publish HEARTBEATs as the same sysid (two vehicles misconfigured):
    the logger records both and prints one warning line naming the sysid."""
    from glmav.mav import zenoh_link as zl
    from glmav.mav.zenoh_config import ZenohOptions

    sysid = _instance() + 1
    log = Proc("gcs_tools.logs.logger", "--connect", router.bus, "--out", str(tmp_path / "d.tlog"))
    ep = (f"tcp/127.0.0.1:{router.port}",)
    links = [zl.vehicle_link(ZenohOptions(mode="client", connect=ep, session=f"v{k}"),
                             sysid).open() for k in range(2)]
    try:
        assert log.wait_for("recording", TIMEOUT) is not None, log.text()
        hb = c.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3).pack(c.MAVLink(None, sysid, 1))
        warning = f"warning: two HEARTBEAT sources with sysid {sysid}"
        end = time.monotonic() + TIMEOUT
        while time.monotonic() < end and log.wait_for(warning, 0.05) is None:
            for link in links:
                link.send(hb)
        assert log.wait_for(warning, 1.0) is not None, log.text()
        assert log.text().count(warning) == 1
        assert "zenoh session" in log.text()
    finally:
        for link in links:
            link.close()
        log.terminate()


def test_killed_autopilot_is_detected_by_the_simulator_over_zenoh(tmp_path, router):
    """SIGKILL the autopilot: its zenoh session vanishes, the simulator's sensor publisher stops
    matching and the simulator reports the link lost within 1 s, then waits for another."""
    sim, ap = _pair(router, _instance(), "hover", 600.0, tmp_path / "t.npy", speed=1.0)
    try:
        assert sim.wait_for("lockstep on", TIMEOUT) is not None, sim.text() + ap.text()
        time.sleep(0.3)
        t_kill = time.monotonic()
        ap.p.send_signal(signal.SIGKILL)
        t_seen = sim.wait_for("autopilot link lost", 5)
        assert t_seen is not None, sim.text()
        assert t_seen - t_kill < 1.0
        assert sim.wait_for("timeouts 1", 0.1) is None  # lost, not timed out
    finally:
        ap.kill()
        sim.terminate()


@pytest.mark.slow
def test_silent_then_killed_simulator_over_zenoh_autopilot_recovers(tmp_path, router):
    """SIGSTOP the simulator: silence > --link-timeout is reported as a stall (no failsafe) and
    the flight resumes on SIGCONT; SIGKILL it: the autopilot reports the link lost, and a new
    simulator on the same endpoint is served again without restarting the autopilot."""
    i = _instance()
    sim, ap = _pair(router, i, "hover", 600.0, tmp_path / "t.npy", speed=1.0,
                    once=False, ap_extra=("--link-timeout", "0.3"))
    sim_port = sim.port
    sim2 = None
    try:
        assert sim.wait_for("lockstep on", TIMEOUT) is not None, sim.text() + ap.text()
        os.kill(sim.p.pid, signal.SIGSTOP)
        assert ap.wait_for("sim link silent for 0.3 s", 5) is not None, ap.text()
        os.kill(sim.p.pid, signal.SIGCONT)
        assert ap.wait_for("resumed where it stopped", 5) is not None, ap.text()
        assert "safe state" not in ap.text()
        t_kill = time.monotonic()
        os.kill(sim.p.pid, signal.SIGKILL)
        t_seen = ap.wait_for("sim link lost", 5)
        assert t_seen is not None and t_seen - t_kill < 1.0, ap.text()
        sim2 = Proc("sitl.server", "--scenario", "hover", "--duration", "600", "--speed", "1",
                    "--instance", str(i), "--link", f"zenoh:?listen=tcp/127.0.0.1:{sim_port}")
        assert sim2.wait_for("lockstep on", TIMEOUT) is not None, sim2.text() + ap.text()
        assert ap.text().count("connected to the simulator") == 2
        assert ap.p.poll() is None
    finally:
        for p in (ap, sim, sim2):
            if p is not None:
                p.terminate()
