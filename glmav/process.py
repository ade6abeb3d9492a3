"""Process placement for the lockstep pair: CPU affinity and a frozen garbage collector.

Why pin: in lockstep the simulator and the autopilot never run at the same time, one waits
while the other computes. On separate CPUs every hand-over wakes an idle CPU (an inter-processor
interrupt; on a virtual machine an exit to the hypervisor), which costs more than the control
step itself. Pinned to the same CPU, the hand-over is an ordinary context switch on a CPU that
is already awake. With several vehicles, pair i goes to CPU ``i mod n``
(:func:`cpu_for_instance`). Busy-polling (``--spin-us``) and same-CPU pinning exclude each
other: a process spinning on the CPU its peer needs only delays the peer.

Pairing (``--pair auto``, the default of both servers): when neither ``--cpu`` nor
``--spin-us`` is given and the sim-link TCP connection turns out to join two processes of one
host (loopback, or the same address at both ends), each end pins itself, on its own, to the CPU
of the sim-link port, :func:`pair_cpu` (``4560 + i`` -> the CPU of instance i, the CPU
``glmav-stack`` gives pair i). Both ends know that port, so they agree without a word on the
wire. ``--pair off`` leaves the placement to the scheduler. When a pairing cannot be made (a
remote peer, a CPU mask without that CPU: ``taskset``, a container's cpuset), the process says
why in one line and stays where the scheduler puts it. Pinning happens once the link is up,
after start-up (imports, numba kernels loaded or compiled): kernels compiled inside the first
steps, on the one CPU a pinned pair shares with the load, are the likely cause of the early
paired runs that sat silent for tens of seconds (``bench/bench_pairing.py``).

Also here: :class:`Stop` and :func:`stop_on_signals`, how every long-running process ends on
SIGTERM / SIGINT.

Why freeze: after start-up the interpreter holds the objects of numpy, scipy and pymavlink;
:func:`gc.freeze` moves them out of the collector's reach, so that a full collection during the
flight only walks what the flight allocated.
"""

from __future__ import annotations

import gc
import ipaddress
import os
import signal
import socket
import threading

from glmav.mav.links import SIM_TCP_PORT


def available_cpus() -> list[int]:
    """The CPUs this process may run on, sorted (all of them where affinity is unknown)."""
    try:
        return sorted(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return list(range(os.cpu_count() or 1))


def cpu_for_instance(instance: int, cpus: list[int] | None = None) -> int:
    """The CPU of vehicle ``instance``'s lockstep pair: the instances go round the CPUs."""
    pool = available_cpus() if cpus is None else cpus
    if not pool:
        raise ValueError("no CPU available")
    return pool[instance % len(pool)]


def pin_to_cpu(cpu: int) -> None:
    """Run this process on ``cpu`` only; ValueError with a one-line reason if it cannot."""
    if not hasattr(os, "sched_setaffinity"):
        raise ValueError("--cpu needs Linux (os.sched_setaffinity)")
    allowed = available_cpus()
    if cpu not in allowed:
        raise ValueError(f"--cpu {cpu}: not one of this process's CPUs {allowed}")
    os.sched_setaffinity(0, {cpu})


def pair_cpu(sim_port: int, cpus: list[int] | None = None) -> int:
    """The CPU both ends of the sim link on TCP ``sim_port`` pin themselves to (module doc):
    that of instance ``sim_port - SIM_TCP_PORT``, round the CPUs."""
    return cpu_for_instance(sim_port - SIM_TCP_PORT, cpus)


def same_host(sock: socket.socket) -> bool:
    """True when the connected ``sock`` joins two processes of this host: the peer is a
    loopback address or the local address itself."""
    try:
        local, peer = sock.getsockname()[0], sock.getpeername()[0]
    except (OSError, IndexError):
        return False
    try:
        return ipaddress.ip_address(peer).is_loopback or peer == local
    except ValueError:  # not an IP socket
        return False


def pair_on_one_cpu(sock: socket.socket, sim_port: int,
                    cpus: list[int] | None = None) -> tuple[int | None, str]:
    """Pin this process to :func:`pair_cpu` of ``sim_port`` when ``sock`` (the sim link) joins
    two processes of this host. ``(cpu, "")`` when pinned; ``(None, why)`` when not, with the
    placement left as it was (the scheduler's): the peer is remote, the platform has no CPU
    affinity, the CPU is not in this process's mask ``cpus`` (default: its own), or the kernel
    refused."""
    if not hasattr(os, "sched_setaffinity"):
        return None, "no CPU affinity on this platform"
    if not same_host(sock):
        try:
            peer = sock.getpeername()[0]
        except (OSError, IndexError):
            peer = "not an IP peer"
        return None, f"the other end ({peer}) is not on this host"
    pool = available_cpus() if cpus is None else cpus
    cpu = pair_cpu(sim_port, pool)
    allowed = available_cpus()
    if cpu not in allowed:
        return None, f"CPU {cpu} is not one of this process's CPUs {allowed}"
    try:
        os.sched_setaffinity(0, {cpu})
    except OSError as exc:
        return None, f"CPU {cpu}: {exc.strerror or exc}"
    return cpu, ""


def settle_for_lockstep(cpu: int | None) -> None:
    """Start-up done: pin to ``cpu`` (None: leave placement to the scheduler), freeze the GC."""
    if cpu is not None:
        pin_to_cpu(cpu)
    gc.collect()
    gc.freeze()


class Stop(Exception):
    """Ends a process's main loop; raised by SIGTERM / SIGINT once :func:`stop_on_signals` ran
    (the message is the signal's name), or by the process itself."""


def _raise_stop(signum, frame):
    raise Stop(signal.Signals(signum).name)


def stop_on_signals() -> None:
    """SIGTERM and SIGINT raise :class:`Stop` in the main thread, so the process unwinds through
    its ``finally`` blocks: logs flushed, sockets closed, exit code chosen by the caller."""
    signal.signal(signal.SIGTERM, _raise_stop)
    signal.signal(signal.SIGINT, _raise_stop)


def event_on_signals() -> threading.Event:
    """An event that SIGTERM and SIGINT set: for processes whose loops poll a stop event
    (the zenoh router, the bridge) instead of unwinding by :class:`Stop`."""
    stop = threading.Event()

    def on_signal(signum, frame):
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    return stop
