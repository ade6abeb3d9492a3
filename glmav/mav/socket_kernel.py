"""The C library's socket calls and monotonic clock for compiled code: what a compiled loop
that serves a TCP link step after step (``sitl.lockstep_loop``) calls instead of Python's
``socket.recv`` / ``socket.send`` / ``time.perf_counter``, without the interpreter between.

:data:`recv`, :data:`send`: the C functions, declared by name (numba's ``ExternalFunction``: the
symbol is resolved when the compiled code is loaded, so the code can be cached), the same system
calls Python's socket methods make, on the same descriptor and flags, the buffers as arrays
(``a.ctypes.data``); :func:`errno`: the calling thread's ``errno`` right after one of them
(``__errno_location``); :func:`now_s`: ``clock_gettime(CLOCK_MONOTONIC)`` in seconds, the clock
of ``time.perf_counter`` on Linux (stamps of both may be subtracted). :data:`AVAILABLE` is False
off Linux or where the C library lacks one of them: the callers keep their Python loops there.
"""

from __future__ import annotations

import ctypes
import errno as _errno
import os
import sys

import numpy as np

from glmav.mav.links import PEER_CLOSED, LinkClosed

CLOCK_MONOTONIC = 1  # Linux's value (time.CLOCK_MONOTONIC)
_SYMBOLS = ("recv", "send", "poll", "clock_gettime", "__errno_location")
POLLIN = 0x001  # Linux's value (select.POLLIN)
#: what :func:`receive` and :func:`send_all` found, the codes the compiled loops stop with:
#: a silence past SO_RCVTIMEO, the peer gone, a signal, a failed receive or send (errno kept),
#: a send the kernel took only in part
NO_DATA, CLOSED, INTERRUPTED, RECV_ERROR, SEND_ERROR, SENT_PART = range(1, 7)
_EAGAIN, _EWOULDBLOCK, _EINTR = _errno.EAGAIN, _errno.EWOULDBLOCK, _errno.EINTR


def _available() -> bool:
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None)
        return all(hasattr(libc, s) for s in _SYMBOLS)
    except OSError:
        return False


AVAILABLE = _available()

if AVAILABLE:
    from numba import types

    from glmav import jit

    _io = types.intp(types.int32, types.voidptr, types.uintp, types.int32)
    recv = types.ExternalFunction("recv", _io)
    send = types.ExternalFunction("send", _io)
    _poll = types.ExternalFunction("poll", types.int32(types.voidptr, types.uintp, types.int32))
    _clock_gettime = types.ExternalFunction("clock_gettime",
                                            types.int32(types.int32, types.voidptr))
    _errno_location = types.ExternalFunction("__errno_location",
                                             types.CPointer(types.int32)())

    def errno():
        """The calling thread's errno (after a failed :data:`recv` or :data:`send`)."""
        return _errno_location()[0]

    def now_s(ts):
        """CLOCK_MONOTONIC in seconds, through ``ts`` (int64 array of 2: a struct timespec),
        as ``time.perf_counter`` computes it (nanoseconds over 1e9)."""
        _clock_gettime(CLOCK_MONOTONIC, ts.ctypes.data)
        return (ts[0] * 1_000_000_000 + ts[1]) / 1e9

    def readable(fds):
        """Whether any of the descriptors ``fds`` (int32 array (n, 2): a struct pollfd each,
        its second word events | revents << 16) has data now: ``poll`` with no wait, for
        POLLIN (an error or a hang-up counts, as ``select.poll`` reports them)."""
        n = fds.shape[0]
        if n == 0:
            return False
        for i in range(n):
            fds[i, 1] = POLLIN
        return _poll(fds.ctypes.data, n, 0) > 0

    def receive(fd, buf):
        """One blocking ``recv`` into ``buf`` (bounded by the socket's SO_RCVTIMEO), as a
        stream's ``recv_wait`` makes it: (bytes received, 0 or what stopped it: NO_DATA,
        CLOSED, INTERRUPTED, RECV_ERROR; errno)."""
        r = recv(fd, buf.ctypes.data, buf.size, 0)
        if r > 0:
            return r, 0, 0
        if r == 0:
            return 0, CLOSED, 0
        e = errno()
        return 0, (NO_DATA if e == _EAGAIN or e == _EWOULDBLOCK
                   else INTERRUPTED if e == _EINTR else RECV_ERROR), e

    def send_all(fd, buf, n, flags):
        """One ``send`` of ``buf[:n]`` with ``flags`` (MSG_DONTWAIT), as a stream's ``send``
        makes it: (bytes the kernel took, 0 when all of them, SENT_PART (a full buffer takes
        none) or SEND_ERROR; errno)."""
        s = send(fd, buf.ctypes.data, n, flags)
        if s == n:
            return s, 0, 0
        if s >= 0:
            return s, SENT_PART, 0
        e = errno()
        if e == _EAGAIN or e == _EWOULDBLOCK:
            return 0, SENT_PART, 0
        return 0, SEND_ERROR, e

    errno = jit.njit(errno, inline="always")
    now_s = jit.njit(now_s, inline="always")
    receive = jit.njit(receive, inline="always")
    send_all = jit.njit(send_all, inline="always")
    readable = jit.njit(readable, inline="always")


def check_link(code: int, err: int) -> None:
    """LinkClosed, with the message the stream's own receive or send gives (``TcpStream``),
    where a compiled loop stopped at CLOSED, RECV_ERROR or SEND_ERROR (``err``: its errno);
    nothing for any other code."""
    if code == CLOSED:
        raise LinkClosed(PEER_CLOSED)
    if code == RECV_ERROR or code == SEND_ERROR:
        raise LinkClosed(str(OSError(err, os.strerror(err))))


def pollfds(fds) -> np.ndarray:
    """The array :func:`readable` polls for the descriptors ``fds``."""
    out = np.zeros((len(fds), 2), np.int32)
    out[:, 0] = fds
    return out


def timespec() -> np.ndarray:
    """The scratch array :func:`now_s` writes into."""
    return np.zeros(2, dtype=np.int64)
