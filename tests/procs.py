"""Helpers for tests that start the real processes on loopback."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def free_port(kind: int = socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


VEHICLE_UDP_BASES = (14540, 14550, 14580, 18570)  # every UDP port vehicle i uses is base + i
DEFAULT_UDP = frozenset(VEHICLE_UDP_BASES)  # vehicle 0's ports: a user's vehicle, never a test's


def udp_port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def vehicle_ports(k: int) -> set[int]:
    """The UDP ports vehicle instance ``k`` binds or sends to."""
    return {b + k for b in VEHICLE_UDP_BASES}


def free_instance(candidates, taken=frozenset()) -> int | None:
    """The first vehicle instance of ``candidates`` whose UDP ports are free and shared with no
    instance of ``taken`` (vehicles alive: a vehicle sends to ports it does not bind, such as
    14550 + k, which look free to a bind test but are instance k + 10's scripts port).

    An instance one of whose ports is a default port (k = 10: 14540 + 10 = 14550; k = 30, 40:
    14580) is never taken, nor probed: probing binds the port, which the hermetic guard fails."""
    busy = set().union(*(vehicle_ports(t) for t in taken))
    for k in candidates:
        ports = vehicle_ports(k)
        if ports.isdisjoint(busy) and ports.isdisjoint(DEFAULT_UDP) \
                and all(udp_port_free(p) for p in ports):
            return k
    return None


class Proc:
    """A child process whose stderr lines are collected with arrival times."""

    def __init__(self, module: str, *args: str, env: dict[str, str] | None = None):
        env = dict(os.environ, PYTHONUNBUFFERED="1", **(env or {}))
        self.p = subprocess.Popen([sys.executable, "-m", module, *args], cwd=ROOT, env=env,
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines: list[tuple[float, str]] = []
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self) -> None:
        assert self.p.stdout is not None
        for line in self.p.stdout:
            self.lines.append((time.monotonic(), line.rstrip("\n")))

    def text(self) -> str:
        return "\n".join(line for _, line in self.lines)

    def wait_for(self, fragment: str, timeout: float) -> float | None:
        """Arrival time of the first line containing ``fragment``, waiting up to ``timeout``."""
        end = time.monotonic() + timeout
        while True:
            for t, line in list(self.lines):
                if fragment in line:
                    return t
            if time.monotonic() > end or (self.p.poll() is not None and not self._t.is_alive()):
                return None
            time.sleep(0.01)

    def wait(self, timeout: float) -> int:
        rc = self.p.wait(timeout)
        self._t.join(timeout=2)
        return rc

    def kill(self) -> None:
        if self.p.poll() is None:
            self.p.kill()
            self.p.wait(5)
        self._t.join(timeout=2)

    def terminate(self) -> None:
        """SIGTERM, then SIGKILL after 5 s; returns once the process is gone and its last lines
        are read (the reader thread may still hold them when the process has exited)."""
        if self.p.poll() is None:
            self.p.terminate()
            try:
                self.p.wait(5)
            except subprocess.TimeoutExpired:
                pass
        self.kill()
