"""The simulator's common lockstep step in one compiled call, bit for bit its Python route.

The Python route of one lockstep step of the simulator (``sitl.server.SimServer.run_lockstep``)
is: the answer's bytes through ``SimWire.answer`` (the parser's scan, the CRC, the decoding of
HIL_ACTUATOR_CONTROLS: ``glmav.mav.hil_kernel.answers``; the time echoed checked against the
step's), the command applied (``SimCore.u``), ``SimCore.step`` (the environment of the step,
``sitl.model_kernel._step``, ``sitl.ground.contact``), then ``SimWire.step_frames`` of the next
step (``sitl.wire_kernel.step_frames``: the measured state, the sensors, HIL_STATE_QUATERNION
and HIL_SENSOR). :func:`step` is all of it for the common step, the same compiled pieces called
in the same order on the same numbers, with the state, the command, the step index, the
sequence number, the noise windows' positions and the counters in two preallocated arrays
(``F`` floats, ``I`` integers: the layouts below; array arguments only, so numba's dispatch
types no tuple of floats) and the next step's frames written into ``out``.

What it does not cover it declines, and says at which point, so that the caller takes the Python
route from exactly there:

* :data:`DECLINED` (nothing done): the bytes are not exactly one good HIL_ACTUATOR_CONTROLS
  that answers this step (damaged, several frames, another message, another time, a command the
  compiled decoder leaves to the Python one), an answer that would latch the launch world's
  deployment, or a step that ends on the ground (``ground.contact``'s resting and lift-off
  cases). The caller runs ``SimWire.answer`` on the same bytes and the rest of the step.
* :data:`STEPPED` (the answer applied and the step taken, into ``F`` and ``I``): the next step's
  frames are the Python route's (the 10 Hz GPS step, a noise window that needs its next block,
  a state the frame writers refuse): the caller writes the arrays back to the core and calls
  ``SimWire.step_frames``.

The environment (loads and wind) is computed here from the world's terms: steady loads and wind
as they are, or the Eq. 47 sine loads of ``sitl.loads.SineLoads`` (``sine_loads_eq47``
compiled: ``sitl.loads.sine_loads_eq47_kernel``); ``sitl.lockstep.fused_why_not`` keeps every
other world on the Python route.
tests/twins/test_lockstep_kernel.py holds the bytes sent, the states and the counters equal to
the Python route over whole flights.
"""

from __future__ import annotations

import numpy as np

from glmav import jit
from glmav.mav import codec_kernel, hil_kernel
from glmav.mav.codec import REGISTRY
from sitl import model_kernel, wire_kernel
from sitl.launch import DEPLOY_THRESHOLD
from sitl.loads import sine_loads_eq47_kernel

DECLINED = -1  # nothing done: the Python route from the answer on
STEPPED = -2  # answer applied and stepped; the next step's frames by the Python route

#: the float array ``F``: the state, the command held, the true limits, the step, the ground,
#: the loads' terms (``sine``: 1.0 for Eq. 47's sine, 0.0 for steady loads in the biases), the
#: steady wind
F_X, F_U, F_LIM, F_DT, F_GROUND, F_SINE = 0, 15, 19, 22, 23, 24
F_FB, F_FA, F_MB, F_MA, F_OMEGA, F_PHASE, F_WIND = 25, 28, 31, 34, 37, 38, 39
F_VALS = 42  # F[F_VALS:F_P]: the answer's decoding, two rows (hil_kernel.answers' vals)
F_P = 58  # F[F_P:]: the step frames' parameters (sitl.wire_kernel.params)
#: the integer array ``I``: the step index, the next sequence number, the sysid, the deployment
#: latch, the noise windows' positions and the measurement's draws a step, the GPS period; then
#: what the steps since the last write-back added: clipped answers, the parser's counters, steps
I_K, I_SEQ, I_SYSID, I_DEPLOY, I_IM, I_IZ, I_NMEAS, I_GPS = 0, 1, 2, 3, 4, 5, 6, 7
I_CLIPS, I_BYTES, I_FRAMES, I_BYTES_OK, I_STEPS = 8, 9, 10, 11, 12
#: then the scan's scratch: two rows of frames (one is the common step; a second one is
#: declined), the counters, the two times (hil_kernel.answers' desc, cnt, times)
I_DESC, I_CNT, I_TIMES, I_TABLE = 13, 25, 34, 36
#: the scan's message table (in ``I[I_TABLE:]``): HIL_ACTUATOR_CONTROLS only. The common step is
#: one such frame and no other byte, which this table accepts exactly when the parser's whole
#: registry does (any other frame is then an unknown id, and declined as a second frame is); it
#: is small enough to ride in the integer array instead of an argument of its own.
TABLE = codec_kernel.tables({hil_kernel.MSG_ACT: REGISTRY[hil_kernel.MSG_ACT]})
I_SIZE = I_TABLE + TABLE.size


def _loads(F, t):
    """``SimCore.environment``'s loads at ``t`` as ``model_kernel._env`` passes them:
    (M_ext, F_ext or zeros, F_ext is not all zero)."""
    if F[F_SINE] != 0.0:
        (f0, f1, f2), m = sine_loads_eq47_kernel(
            t, (F[F_FB], F[F_FB + 1], F[F_FB + 2]), (F[F_FA], F[F_FA + 1], F[F_FA + 2]),
            (F[F_MB], F[F_MB + 1], F[F_MB + 2]), (F[F_MA], F[F_MA + 1], F[F_MA + 2]),
            F[F_OMEGA], F[F_PHASE])
    else:
        f0, f1, f2 = F[F_FB], F[F_FB + 1], F[F_FB + 2]
        m = (F[F_MB], F[F_MB + 1], F[F_MB + 2])
    if f0 != 0.0 or f1 != 0.0 or f2 != 0.0:  # any(): -0.0 is absent, NaN present
        return m, (f0, f1, f2), True
    return m, (0.0, 0.0, 0.0), False


def _constants(P, i):
    """The model's constants ``P[i:i + 26]`` as the tuple ``model_kernel.constants`` is, so
    that the model step called here is the one ``SimCore.step`` compiled (the same types)."""
    return (P[i], P[i + 1], P[i + 2], P[i + 3], P[i + 4], P[i + 5], P[i + 6], P[i + 7],
            P[i + 8], P[i + 9], P[i + 10], P[i + 11], P[i + 12], P[i + 13], P[i + 14],
            P[i + 15], P[i + 16], P[i + 17], P[i + 18], P[i + 19], P[i + 20], P[i + 21],
            P[i + 22], P[i + 23], P[i + 24], P[i + 25])


def _step(buf, F, I, zm, zs, out):
    """One lockstep step of the simulator (module doc) on the answer's bytes ``buf``: the end
    position of the next step's frames in ``out``, or :data:`DECLINED` / :data:`STEPPED`.
    ``zm``, ``zs``: the measurement's and the sensors' noise blocks (``NormalStream.window``).
    Six arguments, all but ``buf`` arrays: numba's dispatch costs ~0.1-0.2 us an argument."""
    n = len(buf)
    desc = I[I_DESC:I_CNT].reshape((2, 6))
    cnt = I[I_CNT:I_TIMES]
    times = I[I_TIMES:I_TABLE]
    table = I[I_TABLE:I_SIZE].reshape(TABLE.shape)
    vals = F[F_VALS:F_P].reshape((2, 8))
    P = F[F_P:]
    pos, nf, discarded, nbytes = hil_kernel.answers(buf, n, table, desc, cnt,
                                                    (F[F_LIM], F[F_LIM + 1], F[F_LIM + 2]),
                                                    vals, times)
    if nf != 1 or pos != n or discarded != 0 or cnt[6] != 0 or vals[0, 0] != 1.0:
        return DECLINED
    k = I[I_K]
    dt = F[F_DT]
    if times[0] != round(k * dt * 1e6):
        return DECLINED
    if I[I_DEPLOY] == 0 and vals[0, 7] > DEPLOY_THRESHOLD:
        return DECLINED
    o1, o2, dx, dy = vals[0, 2], vals[0, 3], vals[0, 4], vals[0, 5]
    x = (F[0], F[1], F[2], F[3], F[4], F[5], F[6], F[7], F[8], F[9], F[10], F[11], F[12],
         F[13], F[14])
    kc = _constants(P, wire_kernel.K0)
    m_ext, f_ext, has_f = _loads(F, k * dt)
    wind = (F[F_WIND], F[F_WIND + 1], F[F_WIND + 2])
    has_w = wind[0] != 0.0 or wind[1] != 0.0 or wind[2] != 0.0
    if not has_w:
        wind = (0.0, 0.0, 0.0)
    xn = model_kernel.step_outlined(x, kc, o1, o2, dx, dy, m_ext, f_ext, has_f, wind, has_w,
                                    dt)
    if not xn[2] < F[F_GROUND]:  # ground.contact: the resting and lift-off cases
        return DECLINED
    for i in range(15):
        F[i] = xn[i]
    F[F_U] = o1
    F[F_U + 1] = o2
    F[F_U + 2] = dx
    F[F_U + 3] = dy
    if vals[0, 6] != 0.0:
        I[I_CLIPS] += 1
    I[I_BYTES] += n
    I[I_FRAMES] += 1
    I[I_BYTES_OK] += nbytes
    I[I_STEPS] += 1
    k += 1
    I[I_K] = k
    # the next step's frames: SimWire.step_frames
    if k % I[I_GPS] == 0:
        return STEPPED
    im, iz, nm = I[I_IM], I[I_IZ], I[I_NMEAS]
    if im + nm > zm.shape[0] or iz + 10 > zs.shape[0]:
        return STEPPED
    t = k * dt
    m_ext, f_ext, has_f = _loads(F, t)
    seq = I[I_SEQ]
    on_ground = xn[2] >= F[F_GROUND]  # False: a bool, not the literal, so that the frames'
    # compiled form is the one SimWire.step_frames calls (the same argument types)
    end = wire_kernel.step_frames(xn, o1, o2, dx, dy, m_ext, f_ext, has_f, wind, has_w,
                                  on_ground, t, zm, im, zs, iz, P, seq, I[I_SYSID], out)
    if end < 0:
        return STEPPED
    I[I_IM] = im + nm
    I[I_IZ] = iz + 10
    I[I_SEQ] = (seq + 2) & 0xFF
    return end


_loads = jit.njit(_loads, inline="always")
_constants = jit.njit(_constants, inline="always")
step = jit.njit(_step)


def arrays(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(F, I)`` of a step whose frames' parameters are ``P`` (zeros but ``F[F_P:]``)."""
    F = np.zeros(F_P + len(P))
    F[F_P:] = P
    I = np.zeros(I_SIZE, np.int64)  # noqa: E741
    I[I_TABLE:] = TABLE.ravel()
    return F, I


def load(P: np.ndarray) -> None:
    """Load :func:`step` now (compile it, on a first run) for a parameter array ``P``: a
    lockstep simulator does this before it serves."""
    F, I = arrays(P)  # noqa: E741
    I[I_GPS] = 1
    step(b"\xfd", F, I, np.zeros(12), np.zeros(10), np.zeros(2 * hil_kernel.MAX_FRAME, np.uint8))
