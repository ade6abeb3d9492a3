"""Lockstep that the machine cannot bend: the same flight quietly, on busy cores, and paused.

The same scenario is flown by the real processes three times: (a) quietly, (b) with every CPU
kept busy by other processes for the whole flight, (c) busy as well, with the simulator and the
autopilot each SIGSTOPped several times for 1-3 s mid-flight. In lockstep the vehicle's time is
the simulator's, so the three flights must be one: the ground truth (``--truth-log``) equal bit
for bit, and over TCP every sim-link byte in both directions (recorded by a relay between the
two processes); the telemetry equal message by message apart from the stall reports (the
"Sim link stalled" STATUSTEXTs, and the HEARTBEAT / SYS_STATUS keep-alive sent on the wall clock
while the link stands still). Each stop is reported by the process that waited ("sim link
stalled N s") and counted in its closing line, and never triggers a failsafe.

The same over zenoh's sim link (peer to peer), where the relay has no place: truth and
telemetry.
"""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import defaultdict

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as M

from glmav.mav import hil
from glmav.mav.codec import StreamParser
from tests.procs import Proc, free_port

pytestmark = [pytest.mark.processes, pytest.mark.slow]

SCENARIO, DURATION_S = "scenario2", 8.0
# (simulated s at which it stops, which process, for how many wall s): several 1-3 s stops of
# each, in the first half of the flight. Each waits for the telemetry's boot clock (simulated
# time) to pass its moment, not for the wall clock: a simulator at --speed 1 catches up at full
# speed on the time it was stopped, so a wall-clock schedule can outlast the flight on a slow
# machine
STOPS = ((0.5, "sim", 1.2), (1.5, "ap", 1.5), (2.5, "sim", 2.5), (3.5, "ap", 1.0),
         (4.5, "ap", 3.0))


class Relay:
    """TCP between the autopilot and the simulator, recording each direction's bytes."""

    def __init__(self, sim_port: int):
        self.sim_port = sim_port
        self.srv = socket.create_server(("127.0.0.1", 0))
        self.port = self.srv.getsockname()[1]
        self.up = bytearray()  # autopilot -> simulator (actuators)
        self.down = bytearray()  # simulator -> autopilot (sensors)
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        self.srv.settimeout(600)  # a first start compiles the kernels (minutes)
        ap, _ = self.srv.accept()
        sim = socket.create_connection(("127.0.0.1", self.sim_port))
        for s in (ap, sim):
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        route = {ap: (sim, self.up), sim: (ap, self.down)}
        try:
            while True:
                r, _, _ = select.select(list(route), [], [], 1.0)
                for s in r:
                    data = s.recv(65536)
                    if not data:
                        return
                    other, rec = route[s]
                    rec += data
                    other.sendall(data)
        except OSError:
            return
        finally:
            ap.close()
            sim.close()
            self.srv.close()


class Telemetry:
    """Every datagram the autopilot sends to one UDP port, in a thread."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.data = bytearray()
        self.boot_s = -1.0  # the latest ATTITUDE's time_boot_ms, in s: the vehicle's time
        self._mav = M.MAVLink(None)
        self._mav.robust_parsing = True
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self.stop.is_set():
            try:
                datagram = self.sock.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            self.data += datagram
            for m in self._mav.parse_buffer(datagram) or []:
                if m.get_type() == "ATTITUDE":
                    self.boot_s = max(self.boot_s, m.time_boot_ms / 1000.0)

    def wait_boot(self, t_s: float, timeout_s: float) -> bool:
        """Wait until the telemetry's boot clock reaches ``t_s``; False after ``timeout_s``."""
        end = time.monotonic() + timeout_s
        while self.boot_s < t_s:
            if time.monotonic() > end:
                return False
            time.sleep(0.005)
        return True

    def close(self) -> dict[str, list[bytes]]:
        """The messages by type, in order (payloads, without the frame's sequence number)."""
        time.sleep(0.3)
        self.stop.set()
        self.thread.join(5)
        self.sock.close()
        mav = M.MAVLink(None)
        mav.robust_parsing = True
        out: dict[str, list[bytes]] = defaultdict(list)
        for m in mav.parse_buffer(bytes(self.data)) or []:
            name = m.get_type()
            out[name].append(m.text.encode() if name == "STATUSTEXT" else
                             b"" if name == "BAD_DATA" else bytes(m.get_payload()))
        return out


def _busy(n: int) -> list[subprocess.Popen]:
    """``n`` processes that keep a CPU busy each, until killed."""
    loop = ("import os\np = os.getppid()\nwhile os.getppid() == p:\n"
            "    for _ in range(200000):\n        pass\n")  # ends with the test, however
    return [subprocess.Popen([sys.executable, "-c", loop]) for _ in range(n)]


def _fly(tmp_path, name: str, link: str, *, busy: bool, stops: bool) -> dict:
    """One flight; ``link`` "tcp" (through the recording relay) or "zenoh"."""
    truth = tmp_path / f"{name}.npy"
    tel = Telemetry()
    loads = _busy(os.cpu_count() or 2) if busy else []
    speed = "1" if stops else "0"
    sim_args = ["--scenario", SCENARIO, "--duration", str(DURATION_S), "--speed", speed,
                "--truth-log", str(truth), "--instance", str(40 + os.getpid() % 50)]
    ap_args = ["--scenario", SCENARIO, "--preset", "robust", "--once", "--instance",
               str(40 + os.getpid() % 50), "--gcs", f"udp:127.0.0.1:{tel.port}"]
    relay = None
    if link == "tcp":
        sim_port = free_port()
        sim = Proc("sitl.server", *sim_args, "--port", str(sim_port))
        assert sim.wait_for("listening", 60) is not None, sim.text()
        relay = Relay(sim_port)
        ap = Proc("autopilot.server", *ap_args, "--sim-port", str(relay.port))
    else:
        zport = free_port()
        sim = Proc("sitl.server", *sim_args, "--link", f"zenoh:?listen=tcp/127.0.0.1:{zport}")
        assert sim.wait_for("listening", 60) is not None, sim.text()
        ap = Proc("autopilot.server", *ap_args, "--sim", f"zenoh:?connect=tcp/127.0.0.1:{zport}")
    try:
        if stops:
            assert sim.wait_for("lockstep on", 60) is not None, sim.text() + ap.text()
            for at_s, who, for_s in STOPS:
                assert tel.wait_boot(at_s, 60), f"no telemetry past {at_s} s: {ap.text()}"
                p = sim if who == "sim" else ap
                assert p.p.poll() is None, f"the flight ended before the stops: {sim.text()}"
                os.kill(p.p.pid, signal.SIGSTOP)
                time.sleep(for_s)
                os.kill(p.p.pid, signal.SIGCONT)
        assert sim.wait(300) == 0, sim.text()
        assert ap.wait(60) == 0, ap.text()
    finally:
        for p in loads:
            p.kill()
            p.wait()
        for p in (sim, ap):
            if p.p.poll() is not None:
                continue
            os.kill(p.p.pid, signal.SIGCONT)
            p.kill()
    telemetry = tel.close()
    if relay is not None:
        relay.thread.join(10)
    return {"truth": np.load(truth), "sim": sim.text(), "ap": ap.text(), "tel": telemetry,
            "up": None if relay is None else bytes(relay.up),
            "down": None if relay is None else bytes(relay.down)}


def _collapse(seq: list[bytes]) -> list[bytes]:
    """Consecutive repeats as one (a keep-alive repeats the last HEARTBEAT / SYS_STATUS)."""
    return [m for k, m in enumerate(seq) if k == 0 or m != seq[k - 1]]


def _assert_same_flight(ref: dict, run: dict, stalled: bool) -> None:
    for key in ("t", "x", "u", "on_ground", "phase"):
        np.testing.assert_array_equal(run["truth"][key], ref["truth"][key], err_msg=key)
    if ref["up"] is not None:
        assert run["down"] == ref["down"], "sensor frames differ"
        # the answers the simulator applied: one per step (the answer to the last sensor
        # frames, sent as the simulator ends, may or may not pass the relay before it closes)
        n = round(DURATION_S * 1000)
        up_a, up_b = StreamParser().feed(ref["up"]), StreamParser().feed(run["up"])
        assert len(up_a) >= n and len(up_b) >= n
        assert up_b[:n] == up_a[:n], "actuator frames differ"
        assert {f.msgid for f in up_a} == {hil.MSG_ID_HIL_ACTUATOR_CONTROLS}
    a, b = ref["tel"], run["tel"]
    assert "BAD_DATA" not in b, "telemetry datagrams were mangled"
    texts_a = [t.decode() for t in a["STATUSTEXT"]]
    texts_b = [t.decode() for t in b["STATUSTEXT"]]
    stall_texts = [t for t in texts_b if t.startswith("Sim link stalled")]
    assert [t for t in texts_b if not t.startswith("Sim link stalled")] == texts_a
    if stalled:
        assert stall_texts, texts_b
    else:
        assert not stall_texts
    assert set(a) == set(b)
    for name in a:
        if name == "STATUSTEXT":
            continue
        if name in ("HEARTBEAT", "SYS_STATUS") and stalled:
            assert _collapse(b[name]) == _collapse(a[name]), name
        else:
            assert b[name] == a[name], name


def _check_counters(run: dict, stalled: bool) -> None:
    sim, ap = run["sim"], run["ap"]
    n = round(DURATION_S * 1000)
    assert f"lockstep steps {n}, freewheel 0, timeouts 0" in sim, sim
    assert "not lockstep" not in ap, ap  # no silence was taken for a lost link
    if not stalled:
        return
    ap_stops = sum(who == "ap" for _, who, _ in STOPS)
    sim_stops = len(STOPS) - ap_stops
    # the simulator waited out every autopilot stop, and the autopilot every simulator stop
    assert sim.count("sim link stalled ") >= ap_stops, sim
    assert ap.count("sim link stalled ") >= sim_stops, ap
    assert "stalls 0," not in sim and "sim link stalls 0," not in ap, sim + ap


@pytest.mark.parametrize("link", ["tcp", "zenoh"])
def test_a_busy_and_paused_machine_flies_the_quiet_flight(tmp_path, link):
    quiet = _fly(tmp_path, "quiet", link, busy=False, stops=False)
    _check_counters(quiet, stalled=False)
    assert np.abs(quiet["truth"]["x"][:, 0:3]).max() > 0.1  # it flew
    assert len(quiet["tel"]["ATTITUDE"]) > 100  # and the telemetry was recorded
    if link == "tcp":
        assert len(quiet["down"]) > 100_000 and len(quiet["up"]) > 10_000
    busy = _fly(tmp_path, "busy", link, busy=True, stops=False)
    _check_counters(busy, stalled=False)
    _assert_same_flight(quiet, busy, stalled=False)
    paused = _fly(tmp_path, "paused", link, busy=True, stops=True)
    _check_counters(paused, stalled=True)
    _assert_same_flight(quiet, paused, stalled=True)
