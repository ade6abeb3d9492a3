"""The autopilot's steady lockstep steps over TCP in one compiled call: receive, control, answer,
again.

``SimLinkClient._flow`` (autopilot.server) answers each step with Python around it: the blocking
receive, ``AutopilotCore.handle_bytes`` (the compiled scan and decode, then the flight logic's
reference, the law's compiled update, its checks after the control, the answer's encoding), the
send, the telemetry's schedule. :func:`serve` is those steps compiled, for the steps whose Python
would only follow the reference and answer: the flight logic says when they are
(``FlightManager.steady_gate``: a trajectory flown in the air, nothing timed that could fall due
but what the gate lists), the law is the paper / robust law's compiled update on its held state
(``autopilot.control.controller_kernel``) and the reference a compiled trajectory's sample
(:func:`sample`, ``PiecewisePolynomial.sample``'s bits). Each step is checked before it is taken;
a step the Python route would do anything else at is handed back untouched, with its bytes
(:data:`HANDOFF`, the receive's stamp in ``G[G_NOW]``), and the Python route takes it:

* the frames are not one HIL_STATE_QUATERNION then one HIL_SENSOR (other messages between them
  are only counted, as ``handle_bytes`` does), or the compiled decoder leaves one to Python, or
  the scan rejected or held back bytes;
* the sensor time is not the next period's (a repeat, a gap: the counters the Python route
  keeps);
* the flight logic would act: the vehicle below the land detector's altitude, the landing
  timer's deadline reached, the GCS heartbeat's loss changing;
* the law declines the step or trips its singularity guard (its state is put back first), or
  the reference's yaw is not finite.

A step taken after which the server has more to do stops the call too (:data:`TICKED`): the
telemetry is due (``GcsLinks.tick_sim``'s schedule), or the look at the ground-station links
that the server makes every ``GCS_POLL_S`` (on the same clock: ``socket_kernel.readable``, in
the call) finds a message; and :data:`SENT_PART` (the kernel took
``I[I_SENT]`` of the answer's bytes: the stream queues the rest, then the server goes on as
after TICKED). It stops at :data:`NO_DATA` (SO_RCVTIMEO ran out: the Python loop's silence),
:data:`CLOSED`, :data:`RECV_ERROR` / :data:`SEND_ERROR` (errno in ``I[I_ERRNO]``) and
:data:`INTERRUPTED` (a signal: its handler runs). The last step taken leaves
what Python makes objects of (``autopilot.lockstep.SocketSteps.sync``): its measurement row and
its reference (``R``; which of the trajectory's rows the reference was: ``I[I_REF]``), the
law's answer (``R[R_OUT:]``) and the state's payload (``pay[:I[I_PAY]]``).
tests/twins/test_autopilot_loop.py holds the bytes sent, the core, the flight logic and the
telemetry equal to the Python route's over a real socket.
"""

from __future__ import annotations

import numpy as np

from autopilot.control import controller_kernel as ck
from autopilot.navigation import horner_kernel
from glmav import jit
from glmav.mav import hil, hil_fast, hil_kernel, socket_kernel

AVAILABLE = socket_kernel.AVAILABLE

NO_DATA, CLOSED, INTERRUPTED, RECV_ERROR, SEND_ERROR, SENT_PART = (
    socket_kernel.NO_DATA, socket_kernel.CLOSED, socket_kernel.INTERRUPTED,
    socket_kernel.RECV_ERROR, socket_kernel.SEND_ERROR, socket_kernel.SENT_PART)
HANDOFF, TICKED = range(7, 9)

#: ``I`` (int64): in: the last sensor time (us), the control period (us), the next sequence
#: number, sysid, compid, the answer's mode byte, the observer's size (9 or 12); out: steps
#: taken, frames and bytes scanned, bytes received, the handed-back receive's size, errno,
#: bytes sent of a part-sent answer, the state payload's size, whether the look at the
#: ground-station links that stopped the call (TICKED) found data; in and out: the last step's
#: reference row (:func:`sample`; in: the law's last reference's, or none of them), the last
#: row met at two steps in a row (what the law's held path keeps in its arrays; in: none)
(I_LAST, I_PERIOD, I_SEQ, I_SYSID, I_COMPID, I_MODE, I_NOBS, I_STEPS, I_FRAMES, I_BYTES_OK,
 I_BYTES_IN, I_RECV, I_ERRNO, I_SENT, I_PAY, I_REF, I_FILLED, I_GCS_READY) = range(18)
I_SIZE = 18
#: ``G`` (float64): the gate (``FlightManager.steady_gate``, the telemetry's next tick), the
#: next look at the ground-station links (wall s; moved on by the looks the call makes) and
#: their interval, the allocation's limits; out: the last receive's stamp, the stamp of the
#: last step taken's
(G_LAND_ALT, G_LAND_DEADLINE, G_GCS_ON, G_GCS_LAST, G_GCS_TIMEOUT, G_GCS_LOST, G_NEXT_TICK,
 G_NEXT_POLL, G_POLL_S, G_OMEGA1_MAX, G_OMEGA2_MAX, G_DELTA_MAX, G_NOW, G_LAST_RX) = range(14)
G_SIZE = 14
#: ``R`` (float64): the last step taken: its measurement row (``hil_kernel.receive``'s 14),
#: its reference's 18 floats from R_REF (``minsnap.reference_row``'s order), the law's answer
#: from R_OUT: command (4), achieved T_z, achieved moments (3), saturation flags (4), T_z'',
#: tau (3), r_p (3), r_psi, delta_p2-hat (3), delta_p3-hat (3), Phi_p-hat (3), Phi_psi-hat
R_REF = 14
R_OUT = R_REF + 18
R_SIZE = R_OUT + 30
_ACT_LEN = hil_fast._S_ACT.size  # HIL_ACTUATOR_CONTROLS' payload
ANSWER_BYTES = 10 + _ACT_LEN + 2
#: :func:`sample`: the reference was evaluated (a new one), or not (its yaw not finite)
EVALUATED, DECLINED = -1, -2

_STATE, _SENSOR, _HEARTBEAT = hil.MSG_ID_HIL_STATE_QUATERNION, hil.MSG_ID_HIL_SENSOR, \
    hil.MSG_ID_HEARTBEAT
_ACT_ID = hil.MSG_ID_HIL_ACTUATOR_CONTROLS
_ACT_EXTRA = hil_fast._ACT_EXTRA[0]


def _sample(t, knots, inv, kind, rows, pos, yaw, refp, refpsi):
    """``PiecewisePolynomial.sample(t)`` from its ``sample_tables`` into ``refp`` (5, 3) and
    ``refpsi`` (3): the row of ``rows`` it is (a held segment, the start's or the end's hold:
    the same object each time), :data:`EVALUATED` (a segment's Horner evaluation,
    ``horner_kernel``'s own code) or :data:`DECLINED` (where the Python evaluation raises, or
    ``t`` is NaN)."""
    k = kind.shape[0]
    if t != t:
        return DECLINED
    if t <= knots[0]:
        src = k
    elif t >= knots[k]:
        src = k + 1
    else:
        i = 0  # bisect_right(knots, t) - 1
        while i + 1 < k and knots[i + 1] <= t:
            i += 1
        if kind[i] == 1:
            src = i
        else:
            ok, p, psi = _evaluate((t - knots[i]) * inv[i], pos[i], yaw[i])
            if not ok:
                return DECLINED
            for r in range(5):
                refp[r, 0], refp[r, 1], refp[r, 2] = p[r]
            refpsi[0], refpsi[1], refpsi[2] = psi
            return EVALUATED
    row = rows[src]
    for r in range(5):
        refp[r, 0], refp[r, 1], refp[r, 2] = row[3 * r], row[3 * r + 1], row[3 * r + 2]
    refpsi[0], refpsi[1], refpsi[2] = row[15], row[16], row[17]
    return src


def _clip01(c):
    return 0.0 if c != c else (0.0 if c < 0.0 else (1.0 if c > 1.0 else c))


def _clip11(c):
    return 0.0 if c != c else (-1.0 if c < -1.0 else (1.0 if c > 1.0 else c))


def _answer(out, time_usec, cmd, G, I, s32, u32):  # noqa: E741
    """``hil_fast.encode_actuator_command`` (armed, no deploy) into ``out[:ANSWER_BYTES]``: the
    payload, then ``hil_kernel._finish``'s framing (never truncated: its last byte, the mode,
    is not 0)."""
    hil_kernel._put_int(out, 10, time_usec, 8)
    hil_kernel._put_int(out, 18, 1, 8)  # flags: lockstep
    d = G[G_DELTA_MAX]
    hil_kernel._put_f32(out, 26, _clip01(cmd[0] / G[G_OMEGA1_MAX]), s32, u32)
    hil_kernel._put_f32(out, 30, _clip01(cmd[1] / G[G_OMEGA2_MAX]), s32, u32)
    hil_kernel._put_f32(out, 34, _clip11(cmd[2] / d), s32, u32)
    hil_kernel._put_f32(out, 38, _clip11(cmd[3] / d), s32, u32)
    for i in range(42, 90):  # controls[4] (deploy 0.0) and [5:16]
        out[i] = 0
    out[90] = I[I_MODE]
    hil_kernel._finish(out, 0, _ACT_LEN, _ACT_ID, _ACT_EXTRA, I[I_SEQ], I[I_SYSID], I[I_COMPID])


def _put3(R, j, v):
    R[j], R[j + 1], R[j + 2] = v[0], v[1], v[2]


def _keep_answer(res, R):
    """The law's answer ``res`` (controller_kernel.update's) into ``R[R_OUT:]`` (its layout
    at :data:`R_OUT`)."""
    j = R_OUT
    cmd = res[2]
    R[j], R[j + 1], R[j + 2], R[j + 3] = cmd[0], cmd[1], cmd[2], cmd[3]
    R[j + 4] = res[3]
    _put3(R, j + 5, res[4])
    sat = res[5]
    for i in range(4):
        R[j + 8 + i] = 1.0 if sat[i] else 0.0
    R[j + 12] = res[10]
    _put3(R, j + 13, res[11])
    _put3(R, j + 16, res[12])
    R[j + 19] = res[13]
    _put3(R, j + 20, res[14])
    _put3(R, j + 23, res[15])
    _put3(R, j + 26, res[16])
    R[j + 29] = res[17]


def _serve(fd, dontwait, inbuf, out, pay, table, desc, cnt, k, vals, times, held, veh, gk,
           knots, inv, kind, rows, pos, yaw, refp, refpsi, gfds, I, G, R, ts):  # noqa: E741
    """Steady steps on the socket ``fd`` until one the Python route takes (module doc): the code
    of what stopped it. ``dontwait``: MSG_DONTWAIT; ``table``, ``desc``, ``cnt``, ``k``,
    ``vals``, ``times``: ``hil_kernel.receive``'s; ``held``, ``veh``, ``gk``: the law's held
    state and rows; ``knots`` .. ``yaw``: the trajectory's ``sample_tables``; ``gfds``: the
    ground-station links' descriptors (``socket_kernel.pollfds``)."""
    s32 = np.empty(1, np.float32)
    u32 = s32.view(np.uint32)
    back = np.empty(held.shape[0])
    period = I[I_PERIOD]
    twelve = I[I_NOBS] == 12
    steps = frames = bytes_ok = bytes_in = 0
    I[I_GCS_READY] = 0
    code = HANDOFF
    while True:
        r, code, e = socket_kernel.receive(fd, inbuf)  # blocking, SO_RCVTIMEO
        if code:
            I[I_ERRNO] = e
            break
        now = socket_kernel.now_s(ts)
        G[G_NOW] = now
        I[I_RECV] = r
        code = HANDOFF
        stop, nf, discarded, nb = hil_kernel.receive(inbuf, r, table, desc, cnt, k, vals,
                                                     times)
        if stop != r or nf == desc.shape[0] or discarded != 0 or cnt[6] != 0:
            break
        s = q = -1
        bad = False
        for i in range(nf):
            m = desc[i, 0]
            if m == _STATE:
                bad |= s >= 0 or vals[i, 0] != 1.0
                s = i
            elif m == _SENSOR:
                bad |= s < 0 or q >= 0 or vals[i, 0] != 1.0
                q = i
            elif m == _HEARTBEAT:
                bad = True
        if bad or q < 0 or times[q] - I[I_LAST] != period:
            break
        v = vals[s]
        t = v[1]
        if -v[4] < G[G_LAND_ALT] or t >= G[G_LAND_DEADLINE]:
            break
        if G[G_GCS_ON] != 0.0 and (t - G[G_GCS_LAST] > G[G_GCS_TIMEOUT]) != (G[G_GCS_LOST]
                                                                             != 0.0):
            break
        src = _sample(t, knots, inv, kind, rows, pos, yaw, refp, refpsi)
        if src == DECLINED:
            break
        back[:] = held
        p, vel, eta, w = (v[2], v[3], v[4]), (v[5], v[6], v[7]), (v[8], v[9], v[10]), \
            (v[11], v[12], v[13])
        try:  # a ZeroDivisionError: Controller.update catches it and runs the Python law
            if twelve:
                res = ck.update_held12(p, vel, eta, w, refp, refpsi, held, veh, gk)
            else:
                res = ck.update_held9(p, vel, eta, w, refp, refpsi, held, veh, gk)
            taken = res[0] and not res[1]  # declined or singular: the Python route's
            if taken:
                _answer(out, times[q], res[2], G, I, s32, u32)
        except Exception:  # noqa: BLE001 - the step is handed back, as it was
            taken = False
        if not taken:
            held[:] = back
            break
        # the step is taken: what the Python route would have kept of it
        steps += 1
        frames += nf
        bytes_ok += nb
        bytes_in += r
        I[I_LAST] = times[q]
        I[I_SEQ] = (I[I_SEQ] + 1) & 0xFF
        if src >= 0 and src == I[I_REF]:
            I[I_FILLED] = src
        I[I_REF] = src
        G[G_LAST_RX] = now
        R[:R_REF] = v
        for j in range(5):
            _put3(R, R_REF + 3 * j, refp[j])
        _put3(R, R_REF + 15, refpsi)
        _keep_answer(res, R)
        a, b = desc[s, 4], desc[s, 5]
        pay[:b - a] = inbuf[a:b]
        I[I_PAY] = b - a
        sent, code, e = socket_kernel.send_all(fd, out, ANSWER_BYTES, dontwait)
        if code:
            I[I_ERRNO] = e
            I[I_SENT] = sent
            break
        looked = False
        if now >= G[G_NEXT_POLL]:  # the server's look at the ground-station links
            G[G_NEXT_POLL] = now + G[G_POLL_S]
            looked = socket_kernel.readable(gfds)
        if looked or not t + 1e-9 < G[G_NEXT_TICK]:
            I[I_GCS_READY] = looked
            code = TICKED  # the telemetry due, or a ground station's message: the server's
            break
    I[I_STEPS] = steps
    I[I_FRAMES] = frames
    I[I_BYTES_OK] = bytes_ok
    I[I_BYTES_IN] = bytes_in
    return code


if AVAILABLE:
    _evaluate = jit.njit(horner_kernel._evaluate)
    _sample = jit.njit(_sample)
    _clip01 = jit.njit(_clip01, inline="always")
    _clip11 = jit.njit(_clip11, inline="always")
    _answer = jit.njit(_answer)
    _put3 = jit.njit(_put3, inline="always")
    _keep_answer = jit.njit(_keep_answer)
    serve = jit.njit(_serve)
    sample = _sample


def load() -> None:
    """Load :func:`serve` now (compile it, on a first run) for the argument types of a flight
    (``autopilot.lockstep.SocketSteps``'): a call on no socket (descriptor -1: its receive
    fails at once), so that no step waits for numba. Nothing where the loop is not
    available."""
    if not AVAILABLE:
        return
    from glmav.mav.codec import StreamParser

    parser = StreamParser()
    parser._load_tables()
    vals, times = hil_kernel.receive_arrays()
    u8 = np.zeros(ANSWER_BYTES, np.uint8)
    I = np.zeros(I_SIZE, np.int64)  # noqa: E741
    serve(-1, 0, np.zeros(8, np.uint8), u8, np.zeros(8, np.uint8), parser._tables,
          np.zeros((hil_kernel.ROWS, 6), np.int64), np.zeros(9, np.int64),
          (0.0, 1.0, 0.0, 0.0), vals, times, np.zeros(16), np.zeros(16), np.zeros(40),
          np.zeros(2), np.ones(1), np.zeros(1, np.int64), np.zeros((3, 18)),
          np.zeros((1, 5, 2, 3)), np.zeros((1, 3, 2)), np.zeros((5, 3)), np.zeros(3),
          socket_kernel.pollfds([]), I,
          np.zeros(G_SIZE), np.zeros(R_SIZE), np.zeros(2, np.int64))
