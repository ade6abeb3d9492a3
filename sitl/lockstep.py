"""The simulator's common lockstep step as one compiled call: :class:`FusedStep`.

A lockstep step of the simulator takes the answer's bytes, applies the command, steps the
physics and writes the next step's sensor frames (``sitl.server.SimServer.run_lockstep``; the
Python route is ``SimWire.answer`` -> ``SimCore.u`` -> ``SimCore.step`` ->
``SimWire.step_frames``). :meth:`FusedStep.advance` runs the common step in one call of
``sitl.lockstep_kernel.step``, with the core's state, command, step index, the wire's sequence
number, the noise windows' positions and the counters held in the kernel's two arrays between
:meth:`FusedStep.load` (from the core, the wire and the parser) and :meth:`FusedStep.commit`
(back to them). Between the two, ``SimCore``, ``SimWire`` and the parser are stale: whoever
runs the Python route commits first and loads again after.

:func:`fused_why_not` says which worlds the kernel covers; the others, and the steps it declines
(``sitl.lockstep_kernel``'s module doc), take the Python route, which is the reference:
tests/twins/test_lockstep_kernel.py holds the bytes sent, the states and the counters of whole
served flights equal to it.
"""

from __future__ import annotations

import math

import numpy as np

from glmav.mav.codec import REGISTRY, StreamParser
from glmav.mav.links import DONTWAIT, RECV_SIZE
from glmav.mav.socket_kernel import timespec
from glmav.signals import ActuatorCommand
from sitl import lockstep_kernel as lk
from sitl import lockstep_loop
from sitl.loads import SineLoads
from sitl.runtime import SimCore
from sitl.wire import SimWire

_new = tuple.__new__


def fused_why_not(core: SimCore, wire: SimWire) -> str | None:
    """Why :class:`FusedStep` cannot serve ``core`` through ``wire`` (None: it can)."""
    if core.kernel != "compiled" or wire.kernel != "compiled":
        return "the reference forms were asked for"
    if core.launch is not None:
        return "a launch world steps through sitl.launch_sim"
    if core._steady_wind is None:
        return "the wind is not steady"
    loads = core.sources.loads
    if core._steady_loads is None and type(loads) is not SineLoads:
        return "the loads are neither steady nor Eq. 47's sine"
    return None


class FusedStep:
    """The common lockstep step of ``core`` through ``wire`` in one compiled call (module
    doc). ``bind(parser)`` before the first :meth:`load` of a connection."""

    def __init__(self, core: SimCore, wire: SimWire):
        why = fused_why_not(core, wire)
        if why is not None:
            raise ValueError(f"FusedStep: {why}")
        self.core, self.wire = core, wire
        self.parser: StreamParser | None = None
        self._p = wire.kernel_params(core)
        self.F, self.I = F, I = lk.arrays(self._p)  # noqa: E741
        self.out = np.zeros(2 * lk.hil_kernel.MAX_FRAME, np.uint8)
        F[lk.F_LIM:lk.F_LIM + 3] = wire._limits
        F[lk.F_DT] = core.dt_s
        F[lk.F_GROUND] = core.ground_z
        if core._steady_loads is not None:
            f, m = core._steady_loads
            F[lk.F_FB:lk.F_FB + 3] = f
            F[lk.F_MB:lk.F_MB + 3] = m
        else:
            loads = core.sources.loads
            F[lk.F_SINE] = 1.0
            F[lk.F_FB:lk.F_FB + 3] = loads.force_bias_N
            F[lk.F_FA:lk.F_FA + 3] = loads.force_amplitude_N
            F[lk.F_MB:lk.F_MB + 3] = loads.moment_bias_Nm
            F[lk.F_MA:lk.F_MA + 3] = loads.moment_amplitude_Nm
            F[lk.F_OMEGA] = loads.omega_rad_s
            F[lk.F_PHASE] = loads.phase_rad
        F[lk.F_WIND:lk.F_WIND + 3] = core._steady_wind
        I[lk.I_SYSID] = wire.sysid
        I[lk.I_GPS] = core._gps_every
        I[lk.I_NMEAS] = 12 if self._p[0] != 0.0 else 0
        self._im0 = self._iz0 = 0  # the windows' positions at the last load
        self.steps = 0  # the steps this object took, written back
        self._args: tuple = ()
        self._kernel = lk.step
        lk.load(self._p)  # compile now, not in a step
        lockstep_loop.load(F, I, self.out)  # and the loop that serves these steps on a socket

    def bind(self, parser: StreamParser) -> bool:
        """Serve the connection whose answers ``parser`` reads (its counters); False, and not
        bound, for a parser of another registry than the codec's (the kernel scans with it)."""
        if parser.registry is not REGISTRY:
            return False
        self.parser = parser
        return True

    def load(self) -> None:
        """The core's, the wire's and the parser's state into the kernel's arrays."""
        core, F, I = self.core, self.F, self.I  # noqa: E741
        F[0:15] = core.x
        F[lk.F_U:lk.F_U + 4] = core.u
        I[lk.I_K] = core.k
        I[lk.I_SEQ] = self.wire._seq
        I[lk.I_DEPLOY] = self.wire.deploy
        zm, im = core.rng_meas.window(int(I[lk.I_NMEAS]))
        zs, iz = core.rng_sensors.window(10)
        I[lk.I_IM], I[lk.I_IZ] = self._im0, self._iz0 = im, iz
        self._args = (F, I, zm, zs, self.out)

    def commit(self) -> None:
        """What the steps since :meth:`load` did, back into the core, the wire and the parser
        (nothing when there were none); the arrays then stand loaded again."""
        I = self.I  # noqa: E741
        if not I[lk.I_STEPS]:
            return
        core, wire, F = self.core, self.wire, self.F
        self.steps += int(I[lk.I_STEPS])
        core.x = tuple(F[0:15].tolist())
        core.u = _new(ActuatorCommand, tuple(F[lk.F_U:lk.F_U + 4].tolist()))
        core.deploy = wire.deploy
        core.on_ground = False
        core.k = int(I[lk.I_K])
        wire._seq = int(I[lk.I_SEQ])
        im, iz = int(I[lk.I_IM]), int(I[lk.I_IZ])
        core.rng_meas.skip(im - self._im0)
        core.rng_sensors.skip(iz - self._iz0)
        self._im0, self._iz0 = im, iz
        wire.actuator_clips += int(I[lk.I_CLIPS])
        c = self.parser.counters
        c.bytes_received += int(I[lk.I_BYTES])
        c.frames_ok += int(I[lk.I_FRAMES])
        c.bytes_ok += int(I[lk.I_BYTES_OK])
        I[lk.I_CLIPS:lk.I_DESC] = 0

    def advance(self, data: bytes) -> bytes | None:
        """The answer's bytes ``data`` (for the step the arrays stand at) applied, the step
        taken and the next step's frames: those frames, or None when the kernel declined (the
        arrays committed, nothing else done: the caller's Python route takes ``data``)."""
        end = self._kernel(data, *self._args)
        if end > 0:
            return self.out[:end].tobytes()
        self.commit()
        if end == lk.DECLINED:
            return None
        return self.stepped_frames()

    def stepped_frames(self) -> bytes:
        """After a step the kernel took but left its frames to the Python route (STEPPED,
        committed): those frames, the arrays loaded again."""
        frames = self.wire.step_frames(self.core)
        self.load()
        return frames

    def socket_steps(self, tcp, room: int) -> SocketSteps | None:
        """:class:`SocketSteps` on ``tcp`` (a ``glmav.mav.links.TcpStream``) keeping up to
        ``room`` latencies a call, or None where the compiled loop is not available (not
        Linux, not a real socket)."""
        if not lockstep_loop.AVAILABLE or getattr(tcp, "sock", None) is None:
            return None
        return SocketSteps(self, tcp, room)


class SocketSteps:
    """:class:`FusedStep`'s steps served on a TCP stream by ``sitl.lockstep_loop.serve`` (its
    module doc): :meth:`run` takes steps until one the Python loop takes, and says which."""

    def __init__(self, fused: FusedStep, tcp, room: int) -> None:
        self.fused, self.tcp = fused, tcp
        self.inbuf = np.empty(RECV_SIZE, np.uint8)
        self.lat = np.empty(room)  # the latencies of a call's steps
        self.S = np.zeros(lockstep_loop.S_SIZE)
        self._ts = timespec()
        self._pace = np.zeros(4)

    def run(self, room: int, end_t: float, t_sent: float, last: float | None, pacer) -> int:
        """Steps while the flight is before ``end_t``, at most ``room`` (no more than the
        room it was made with): the code of what stopped them (``sitl.lockstep_loop``). The
        stamps go in: ``t_sent`` of the last send, ``last`` of the last lockstep receive
        (None: none yet); ``pacer``: the server's ``sitl.pacer.Pacer`` (its rule is checked in
        the loop). The socket is the stream's, blocking with its SO_RCVTIMEO
        (``TcpStream.arm_wait``)."""
        p = self._pace
        p[0], p[1], p[2], p[3] = pacer.speed, pacer.t0_sim, pacer.t0_wall, pacer.lead_s
        S = self.S
        S[lockstep_loop.S_SENT_T] = t_sent
        S[lockstep_loop.S_LAST_T] = math.nan if last is None else last
        S[lockstep_loop.S_WALL] = S[lockstep_loop.S_TIMED] = 0.0
        F, I, zm, zs, out = self.fused._args  # noqa: E741
        return lockstep_loop.serve(self.tcp.fileno(), DONTWAIT, F, I, zm, zs, out, self.inbuf,
                                   self.lat[:room], S, self._ts, end_t, p)

    def received(self) -> bytes:
        """The bytes of the receive a DECLINED or STEPPED stop was at."""
        return self.inbuf[:int(self.S[lockstep_loop.S_BYTES])].tobytes()


def load_kernel() -> None:
    """Load the fused step's compiled code now (compile it, on a first run), for a scenario 2
    core: what the Docker image's build runs so a container's simulator starts without it."""
    from sitl.scenario import load_scenario
    from sitl.vehicle import load_true_vehicle

    core = SimCore(load_scenario("scenario2"), load_true_vehicle())
    FusedStep(core, SimWire(core.vehicle, core.home))
