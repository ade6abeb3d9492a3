"""The simulator's lockstep steps over TCP in one compiled call: receive, step, send, again.

``SimServer._run_fused`` (sitl.server) serves the common lockstep steps one compiled call a step
(``sitl.lockstep.FusedStep.advance``), with Python around each: the blocking receive
(``TcpStream.recv_wait``: ``socket.recv`` bounded by SO_RCVTIMEO), the latency stamps
(``time.perf_counter``), the counters and the send (``TcpStream.send``: ``socket.send`` with
MSG_DONTWAIT). :func:`serve` is that loop compiled (nothing queued to send): the same
system calls on the same socket (``glmav.mav.socket_kernel``), the same step
(``sitl.lockstep_kernel.step``) on the same bytes, the same stamps of the same clock; it stops
at whatever the Python loop does something else for, and says what, so that the Python loop
takes that step from exactly there:

* :data:`DONE` (the flight's end), :data:`FULL` (``lat`` is full: the latencies go into the
  histogram), :data:`INTERRUPTED` (a signal: its Python handler runs);
* :data:`NO_DATA` (the receive's SO_RCVTIMEO ran out), :data:`CLOSED` (the peer closed the
  connection), :data:`RECV_ERROR` / :data:`SEND_ERROR` (errno in ``S[S_ERRNO]``: a lost link);
* :data:`DECLINED` / :data:`STEPPED` (``step``'s answers: the received bytes are in ``inbuf``,
  ``S[S_BYTES]`` of them; the receive's stamp in ``S[S_NOW]``);
* :data:`SENT_PART` (the kernel took ``S[S_SENT]`` of the frames' ``S[S_END]`` bytes: the rest
  goes to the stream's queue, as ``TcpStream.send`` keeps it);
* :data:`PACE` (``--speed`` > 0: the step taken leads the wall clock by more than the pacer's
  lead, ``sitl.pacer.Pacer.wait``'s rule on the same clock: its frames, ``out[:S[S_END]]``, are
  sent after the pacer's sleep).

The state between calls is in ``S`` (floats: the last send's stamp, the last receive's, the
lockstep wall time and the steps it counts, and the per-call results above). The latencies of
the steps taken are ``lat[:S[S_STEPS]]``. tests/twins/test_lockstep_loop.py holds a flight's
bytes, states and counters equal to the Python loop's over a real socket.
"""

from __future__ import annotations

import numpy as np

from glmav import jit
from glmav.mav import socket_kernel
from sitl import lockstep_kernel as lk

AVAILABLE = socket_kernel.AVAILABLE

NO_DATA, CLOSED, INTERRUPTED, RECV_ERROR, SEND_ERROR, SENT_PART = (
    socket_kernel.NO_DATA, socket_kernel.CLOSED, socket_kernel.INTERRUPTED,
    socket_kernel.RECV_ERROR, socket_kernel.SEND_ERROR, socket_kernel.SENT_PART)
DONE, FULL, DECLINED, STEPPED, PACE = range(7, 12)
#: ``S``: the last send's stamp, the last receive's (NaN: none yet), the lockstep wall time and
#: its steps, then the call's results: steps taken, bytes received, the stamp of the receive it
#: stopped at, errno, bytes sent of the frames' end
S_SENT_T, S_LAST_T, S_WALL, S_TIMED, S_STEPS, S_BYTES, S_NOW, S_ERRNO, S_SENT, S_END = range(10)
S_SIZE = 10



def _serve(fd, dontwait, F, I, zm, zs, out, inbuf, lat, S, ts, end_t, pace):  # noqa: E741
    """Lockstep steps on the socket ``fd`` until one the Python loop takes (module doc): the
    code of what stopped it. ``dontwait``: MSG_DONTWAIT; ``end_t``: the flight's end (the
    Python loop's ``k dt < end``); ``lat``: room for the latencies of the steps it takes;
    ``pace``: the pacer's (speed, t0_sim, t0_wall, lead_s), speed 0 unpaced."""
    dt = F[lk.F_DT]
    t_sent = S[S_SENT_T]
    last = S[S_LAST_T]
    wall = S[S_WALL]
    timed = S[S_TIMED]
    n = 0
    code = DONE
    while True:
        if not I[lk.I_K] * dt < end_t:
            code = DONE
            break
        if n == lat.size:
            code = FULL
            break
        r, code, e = socket_kernel.receive(fd, inbuf)  # blocking, SO_RCVTIMEO
        if code:
            S[S_ERRNO] = e
            break
        now = socket_kernel.now_s(ts)
        end = lk.step(inbuf[:r], F, I, zm, zs, out)
        if end < 0:
            S[S_BYTES] = r
            S[S_NOW] = now
            code = DECLINED if end == lk.DECLINED else STEPPED
            break
        lat[n] = now - t_sent
        n += 1
        if last == last:  # not NaN: a receive before
            wall += now - last
            timed += 1.0
        last = now
        if pace[0] > 0.0:  # Pacer.wait(k dt): ahead of the wall clock by more than the lead
            ahead = (I[lk.I_K] * dt - pace[1]) / pace[0] - (socket_kernel.now_s(ts) - pace[2])
            if ahead > pace[3]:
                S[S_END] = end
                code = PACE
                break
        t_sent = socket_kernel.now_s(ts)  # before send: a peer on this CPU may run inside it
        s, code, e = socket_kernel.send_all(fd, out, end, dontwait)
        if code:
            S[S_ERRNO] = e
            S[S_SENT] = s
            S[S_END] = end
            break
    S[S_SENT_T] = t_sent
    S[S_LAST_T] = last
    S[S_WALL] = wall
    S[S_TIMED] = timed
    S[S_STEPS] = n
    return code


if AVAILABLE:
    serve = jit.njit(_serve)


def load(F: np.ndarray, I: np.ndarray, out: np.ndarray) -> None:  # noqa: E741
    """Load :func:`serve` now (compile it, on a first run) for a step's arrays ``F``, ``I``
    and ``out`` (``sitl.lockstep.FusedStep``'s): a call that stops at once, the flight's end
    before it (no socket touched, nothing written but its scratch), so that no lockstep step
    waits for numba. Nothing where the loop is not available."""
    if AVAILABLE:
        serve(-1, 0, F, I, np.zeros(12), np.zeros(10), out, np.zeros(1, np.uint8), np.zeros(1),
              np.zeros(S_SIZE), socket_kernel.timespec(), -1.0, np.zeros(4))
