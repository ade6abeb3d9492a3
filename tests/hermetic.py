"""Hermetic test runs: no test touches the default ports, no unmarked test starts a process.

A pytest plugin (tests/conftest.py takes its hooks) with three guards:

* The listening sentinel. While the suite runs, every default port that is free is bound here:
  the PX4 SITL ports a user's vehicle uses (sim TCP 4560, GCS UDP 14550 / 14540 that autopilots
  send to, UDP 18570 / 14580 that vehicle 0 binds) and zenoh's 7447. A test (or a process it
  started) that binds one of them fails at once (the port is taken); one that sends to one or
  connects to one is counted, and at the end of the session the run fails, naming the ports.
  A port that is already held (a vehicle started by ``make sim``, a ground station beside the
  suite) cannot be watched: the run says so in its header and its summary, naming the ports.
* The in-process socket guard, held or not: ``bind``, ``connect``, ``connect_ex`` and ``sendto``
  of a Python socket to a default port (UDP ports for datagram sockets, TCP ports for stream
  sockets) raise :class:`DefaultPortUsed` and fail the test, even when the code under test
  catches the error.
* The process guard: a test without the ``processes`` marker that starts a process
  (``subprocess.Popen``, ``os.fork``, a multiprocessing spawn) gets :class:`UnmarkedProcess`
  and fails, so ``-m "not processes"`` starts no process.
"""

from __future__ import annotations

import errno
import multiprocessing.util
import os
import socket
import subprocess

import pytest

SENTINEL_UDP = (14540, 14550, 14580, 18570)
SENTINEL_TCP = (4560, 7447)
DEFAULT_PORTS = {socket.SOCK_DGRAM: frozenset(SENTINEL_UDP),
                 socket.SOCK_STREAM: frozenset(SENTINEL_TCP)}
_KIND = {socket.SOCK_DGRAM: "udp", socket.SOCK_STREAM: "tcp"}

_sockets: list[tuple[str, int, socket.socket]] = []
_held: list[str] = []  # "udp 14550" per default port another program held at the start
_misuse: list[str] = []  # every guarded use of a default port or unmarked spawn, in order
_item_hits: dict[str, list[str]] = {}  # nodeid -> what that test did wrong
_current: list[pytest.Item | None] = [None]


class DefaultPortUsed(OSError):
    """A test used a default port in process (bind, connect or sendto)."""


class UnmarkedProcess(RuntimeError):
    """A test without the ``processes`` marker started a process."""


# --- the listening sentinel --------------------------------------------------------------------

_REAL = {name: getattr(socket.socket, name) for name in ("bind", "connect", "connect_ex", "sendto")}


def _bind(kind: int, port: int) -> socket.socket | None:
    s = socket.socket(socket.AF_INET, kind)
    try:
        _REAL["bind"](s, ("127.0.0.1", port))
    except OSError as e:
        s.close()
        if e.errno == errno.EADDRINUSE:
            return None  # someone else's vehicle (or another test run): reported as held
        raise
    if kind == socket.SOCK_STREAM:
        s.listen(16)
    s.setblocking(False)
    return s


def touched_ports(sockets) -> list[str]:
    """``"udp 14550 (3 datagrams)"`` per sentinel socket that received anything."""
    hits = []
    for kind, port, s in sockets:
        n = 0
        while True:
            try:
                if kind == "udp":
                    s.recv(65536)
                else:
                    conn, _ = s.accept()
                    conn.close()
            except (BlockingIOError, InterruptedError):
                break
            n += 1
        if n:
            hits.append(f"{kind} {port} ({n} {'datagrams' if kind == 'udp' else 'connections'})")
    return hits


def held_message(held) -> str:
    """The warning line for default ports another program held when the run started."""
    return ("WARNING: default ports already held by another program (a vehicle or ground station "
            "beside the suite?): " + ", ".join(held) + "; processes the tests start are not "
            "watched on them, in-process use is still refused")


# --- the in-process guards ---------------------------------------------------------------------

def _record(what: str) -> None:
    item = _current[0]
    _misuse.append(f"{item.nodeid if item is not None else 'outside a test'}: {what}")
    if item is not None:
        _item_hits.setdefault(item.nodeid, []).append(what)


def default_port_of(sock: socket.socket, address) -> int | None:
    """The default port ``address`` names for a socket of ``sock``'s type, else None."""
    if sock.family not in (socket.AF_INET, socket.AF_INET6) or not isinstance(address, tuple):
        return None
    port = address[1] if len(address) >= 2 else None
    return port if port in DEFAULT_PORTS.get(sock.type, ()) else None


def _guarded(name: str):
    real = _REAL[name]

    def method(self, *args):
        port = default_port_of(self, args[-1] if name == "sendto" else args[0])
        if port is not None:
            what = f"{name} to the default port {_KIND[self.type]} {port}"
            _record(what)
            raise DefaultPortUsed(errno.EACCES, f"hermetic tests: {what} (use a free port, "
                                  "tests/procs.py free_port / free_instance)")
        return real(self, *args)

    method.__name__ = name
    return method


_REAL_POPEN_INIT = subprocess.Popen.__init__
_REAL_FORK = os.fork
_REAL_SPAWNV = multiprocessing.util.spawnv_passfds


def _spawn_allowed(what: str) -> None:
    item = _current[0]
    if item is None or item.get_closest_marker("processes") is not None:
        return
    _record(f"starts a process ({what[:120]})")
    raise UnmarkedProcess(f"{item.nodeid} starts a process ({what[:120]}) but is not marked "
                          "@pytest.mark.processes")


def _popen_init(self, *args, **kwargs):
    try:
        _spawn_allowed(repr(args[0] if args else kwargs.get("args")))
    except UnmarkedProcess:
        self._child_created = False  # Popen.__del__ reads it
        raise
    return _REAL_POPEN_INIT(self, *args, **kwargs)


def _fork():
    _spawn_allowed("os.fork")
    return _REAL_FORK()


def _spawnv_passfds(path, args, passfds):
    _spawn_allowed(repr(args))
    return _REAL_SPAWNV(path, args, passfds)


def _install() -> None:
    for name in _REAL:
        setattr(socket.socket, name, _guarded(name))
    subprocess.Popen.__init__ = _popen_init
    os.fork = _fork
    multiprocessing.util.spawnv_passfds = _spawnv_passfds


def _uninstall() -> None:
    for name, real in _REAL.items():
        setattr(socket.socket, name, real)
    subprocess.Popen.__init__ = _REAL_POPEN_INIT
    os.fork = _REAL_FORK
    multiprocessing.util.spawnv_passfds = _REAL_SPAWNV


# --- hooks -------------------------------------------------------------------------------------

def pytest_sessionstart(session):
    for kinds, kind in ((SENTINEL_UDP, socket.SOCK_DGRAM), (SENTINEL_TCP, socket.SOCK_STREAM)):
        for port in kinds:
            s = _bind(kind, port)
            if s is None:
                _held.append(f"{_KIND[kind]} {port}")
            else:
                _sockets.append((_KIND[kind], port, s))
    _install()


def pytest_report_header(config):
    return held_message(_held) if _held else None


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    _current[0] = item
    try:
        yield
    finally:
        _current[0] = None


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """A phase (setup, call, teardown) that misused a port or a process fails, even if the
    code under test caught the error."""
    report = (yield).get_result()
    hits = _item_hits.get(item.nodeid, [])
    new = hits[_reported.get(item.nodeid, 0):]
    _reported[item.nodeid] = len(hits)
    if new and report.outcome != "failed":
        report.outcome = "failed"
        report.longrepr = "not hermetic: " + "; ".join(new)


_reported: dict[str, int] = {}  # nodeid -> hits already turned into a failed phase


def pytest_sessionfinish(session, exitstatus):
    _uninstall()
    hits = touched_ports(_sockets)
    for _, _, s in _sockets:
        s.close()
    _sockets.clear()
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    if hits:
        if reporter is not None:
            reporter.write_line("not hermetic: tests used the default ports " + ", ".join(hits),
                                red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
    if _misuse:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def pytest_terminal_summary(terminalreporter):
    if _held:
        terminalreporter.write_line(held_message(_held), yellow=True)
    for line in _misuse:
        terminalreporter.write_line("not hermetic: " + line, red=True)
