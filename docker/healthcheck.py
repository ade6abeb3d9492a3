"""Container healthcheck for the GLMAV image: is this container's service serving?

Run inside the container (the image's HEALTHCHECK runs ``python3 /opt/glmav/healthcheck.py``).
The service is found from the container's own processes (``glmav-sitl``, ``glmav-autopilot``,
``glmav-gcs log``, ``glmav-router`` in a command line) unless named as the first argument. The
check is passive - it never connects to a port, because the simulator takes the first TCP
client as its autopilot and the autopilot sends telemetry to whoever last talked to it:

- sitl:      a process here owns TCP port 4560 + i, listening or connected (the sim link);
- autopilot: a process here owns UDP 18570 + i (ground-station link) and a TCP connection to
             port 4560 + i (it is connected to the simulator);
- logger:    a process here owns UDP 14550 + i and its --out file changed in the last
             GLMAV_HEALTH_STALE_S seconds (default 10; the autopilot heartbeats at >= 1 Hz);
- router:    a process here owns a listening TCP socket (7447 unless --listen says otherwise).

i is GLMAV_INSTANCE (default 0). Exit 0 = healthy, 1 = unhealthy (one line says why).
Sockets are matched by inode: /proc/<pid>/fd links of this container's processes against
/proc/net/{tcp,tcp6,udp,udp6}, which show the host's sockets under host networking.
"""

from __future__ import annotations

import os
import re
import sys
import time
from pathlib import Path

SIM_TCP_PORT, GCS_REMOTE_PORT, GCS_LOCAL_PORT, ROUTER_PORT = 4560, 14550, 18570, 7447
TCP_LISTEN, TCP_ESTABLISHED = "0A", "01"
ROLES = {"glmav-sitl": "sitl", "sitl.server": "sitl", "glmav-autopilot": "autopilot",
         "autopilot.server": "autopilot", "gcs_tools.logs.logger": "logger",
         "glmav-router": "router", "gcs_tools.stack.router": "router",
         "glmav-stack": "fleet", "gcs_tools.stack.stack": "fleet"}
VEHICLE_ROLES = ("sitl", "autopilot", "logger")


def processes() -> dict[int, list[str]]:
    """pid -> argv of every process this container can see (its own PID namespace)."""
    out = {}
    me = os.getpid()
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == me:
            continue
        try:
            argv = (d / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        out[int(d.name)] = [a.decode(errors="replace") for a in argv if a]
    return out


def role_of(argv: list[str]) -> str | None:
    joined = " ".join(argv)
    if "glmav-gcs" in joined and " log" in joined:
        return "logger"
    for key, role in ROLES.items():
        if any(a.endswith(key) or a == key for a in argv):
            return role
    return None


def socket_inodes(pid: int) -> set[str]:
    out = set()
    try:
        for fd in Path(f"/proc/{pid}/fd").iterdir():
            try:
                m = re.fullmatch(r"socket:\[(\d+)\]", os.readlink(fd))
            except OSError:
                continue
            if m:
                out.add(m.group(1))
    except OSError:
        pass
    return out


def sockets(proto: str) -> list[tuple[int, int, str, str]]:
    """(local port, remote port, state, inode) of every ``proto`` (tcp/udp) socket, v4 and v6."""
    out = []
    for name in (proto, proto + "6"):
        try:
            lines = Path(f"/proc/net/{name}").read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            f = line.split()
            if len(f) < 10:
                continue
            lport = int(f[1].rsplit(":", 1)[1], 16)
            rport = int(f[2].rsplit(":", 1)[1], 16)
            out.append((lport, rport, f[3], f[9]))
    return out


def option(argv: list[str], name: str) -> str | None:
    for k, a in enumerate(argv):
        if a == name and k + 1 < len(argv):
            return argv[k + 1]
        if a.startswith(name + "="):
            return a.split("=", 1)[1]
    return None


def check(role: str, argv: list[str], inodes: set[str], instance: int) -> str | None:
    """None when healthy, else the reason."""
    tcp = [s for s in sockets("tcp") if s[3] in inodes]
    udp = [s for s in sockets("udp") if s[3] in inodes]
    if role == "sitl":
        port = int(option(argv, "--port") or SIM_TCP_PORT + instance)
        if not any(s[0] == port and s[2] in (TCP_LISTEN, TCP_ESTABLISHED) for s in tcp):
            return f"sitl: no socket on tcp port {port}"
    elif role == "autopilot":
        sim = int(option(argv, "--sim-port") or SIM_TCP_PORT + instance)
        if "--no-gcs" not in argv and not any(s[0] == GCS_LOCAL_PORT + instance for s in udp):
            return f"autopilot: ground-station link udp {GCS_LOCAL_PORT + instance} not open"
        if not any(s[1] == sim and s[2] == TCP_ESTABLISHED for s in tcp):
            return f"autopilot: not connected to the simulator on tcp port {sim}"
    elif role == "logger":
        spec = option(argv, "--connect") or f"udpin:127.0.0.1:{GCS_REMOTE_PORT + instance}"
        port = int(spec.rsplit(":", 1)[1])
        if not any(s[0] == port for s in udp):
            return f"logger: udp port {port} not bound"
        out = Path(option(argv, "--out") or "flight.tlog")
        stale = float(os.environ.get("GLMAV_HEALTH_STALE_S", "10"))
        try:
            age = time.time() - out.stat().st_mtime
        except OSError:
            return f"logger: {out} not written yet"
        if age > stale:
            return f"logger: nothing recorded for {age:.0f} s ({out})"
    elif role == "router":
        if not any(s[2] == TCP_LISTEN for s in tcp):
            return "router: no listening tcp socket"
    return None


def check_fleet(procs, inodes: set[str]) -> int:
    """glmav-stack in this container: healthy when each of its sitl, autopilot and logger
    processes is, each checked with its own ``--instance``."""
    kids = [(a, r) for _, a, r in procs if r in VEHICLE_ROLES]
    if not kids:
        print("unhealthy: fleet: no sitl/autopilot/logger process yet")
        return 1
    for a, r in kids:
        why = check(r, a, inodes, int(option(a, "--instance") or 0))
        if why is not None:
            print(f"unhealthy: fleet: {why}")
            return 1
    print(f"healthy: fleet ({len(kids)} processes)")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    want = args[0] if args else "auto"
    try:
        instance = int(os.environ.get("GLMAV_INSTANCE", "0"))
    except ValueError:
        print("unhealthy: GLMAV_INSTANCE is not an integer")
        return 1
    procs = [(pid, a, role_of(a)) for pid, a in processes().items()]
    found = [(pid, a, r) for pid, a, r in procs if r is not None and want in ("auto", r)]
    if not found:
        print(f"unhealthy: no {'glmav' if want == 'auto' else want} process in this container")
        return 1
    inodes = set().union(*(socket_inodes(p) for p, _, _ in procs))
    if want in ("auto", "fleet") and any(r == "fleet" for _, _, r in found):
        return check_fleet(procs, inodes)
    pid, a, role = found[0]
    why = check(role, a, inodes, instance)
    if why is not None:
        print(f"unhealthy: {why}")
        return 1
    print(f"healthy: {role} (pid {pid})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
