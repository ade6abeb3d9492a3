"""The autopilot's steady lockstep steps served on the sim link's TCP stream by
``autopilot.lockstep_loop.serve`` (its module doc): :class:`SocketSteps` says when the next
steps may be taken there (:meth:`SocketSteps.ready`), takes them (:meth:`SocketSteps.run`) and
leaves the core, the law, the flight logic, the parser and the telemetry's clock as the Python
route leaves them after the same steps (:meth:`SocketSteps.sync`)."""

from __future__ import annotations

import math

import numpy as np

from autopilot import lockstep_loop as ll
from autopilot.control.allocation import Saturation
from autopilot.control.controller import Controller, ControllerOutput, ControllerState
from glmav.mav import hil_fast, hil_kernel, socket_kernel
from glmav.mav.links import DONTWAIT, RECV_SIZE
from glmav.signals import ActuatorCommand, Measurement, Reference

AVAILABLE = ll.AVAILABLE
_new = tuple.__new__
_ARMED_MODE = hil_fast._ACT_MODE[True]
#: ``I[I_REF]`` before any step: a reference that is none of the trajectory's rows
_NO_ROW = -3


def _sample_tables(traj):
    """The trajectory's ``sample_tables`` (``PiecewisePolynomial``'s, ``Hover``'s: the arrays
    ``lockstep_loop.sample`` samples as ``sample`` does), or None: a trajectory without them,
    or whose ``sample`` is not the one they are of (a subclass's own)."""
    cls = type(traj)
    owner = next((c for c in cls.__mro__ if "sample_tables" in vars(c)), None)
    if owner is None or cls.sample is not owner.sample:
        return None
    return traj.sample_tables()


class SocketSteps:
    """One core's steady steps on one TCP stream (``glmav.mav.links.TcpStream``, its frames
    parsed by ``parser``), each receive bounded by ``wait_s`` as the server's (module doc).
    ``gcs``: the server's ``GcsLinks`` (its telemetry schedule) or None; ``gcs_fds``: the
    ground-station links the server looks at every ``poll_s`` while the steps flow."""

    def __init__(self, core, gcs, tcp, parser, wait_s: float, gcs_fds=(),
                 poll_s: float = 0.0) -> None:
        self.core, self.gcs, self.tcp, self.parser = core, gcs, tcp, parser
        self.wait_s = wait_s
        self.gfds = socket_kernel.pollfds([f if isinstance(f, int) else f.fileno()
                                           for f in gcs_fds])
        self.poll_s = poll_s
        self.inbuf = np.empty(RECV_SIZE, np.uint8)
        self.out = np.zeros(ll.ANSWER_BYTES, np.uint8)
        self.pay = np.zeros(256, np.uint8)
        self.I = np.zeros(ll.I_SIZE, np.int64)  # noqa: E741
        self.G = np.zeros(ll.G_SIZE)
        self.R = np.zeros(ll.R_SIZE)
        self.refp, self.refpsi = np.zeros((5, 3)), np.zeros(3)
        self.desc = np.zeros((hil_kernel.ROWS, 6), np.int64)
        self.cnt = np.zeros(9, np.int64)
        self._ts = np.zeros(2, np.int64)
        self._traj = None  # the trajectory whose tables these are
        self._tables = None

    def ready(self, next_poll: float) -> bool:
        """The next steps may be served compiled (the core, its law, its flight logic's
        ``steady_gate``, the parser and the stream as ``lockstep_loop`` needs them); the
        arrays filled for :meth:`run`. ``next_poll``: the next look at the ground-station
        links (the server's clock; inf: none)."""
        core = self.core
        ctrl = core.controller
        if (core._receive is None or core._origin_rule is not None or core._check_epoch
                or core._t_offset_us or core.launch is not None or core.meas is None
                or core.last_sensor_usec is None or type(ctrl) is not Controller
                or ctrl._step is None or core.cstate is None
                or core.cstate is not ctrl._held_state):
            return False
        decode = core._decode_state
        if decode._k is None or decode.home is not core.home:
            return False
        if self.parser._buf or self.tcp.queued or not (0 <= core.sysid <= 255
                                                         and 0 <= core.compid <= 255):
            return False
        gate = getattr(core.flight, "steady_gate", None)
        gate = gate() if gate is not None else None
        if gate is None:
            return False
        gcs = self.gcs
        if gcs is not None and core.home is not gcs._home:
            return False
        traj = gate.trajectory
        if traj is not self._traj:
            self._tables, self._traj = _sample_tables(traj), traj
        if self._tables is None or not self.tcp.arm_wait(self.wait_s):
            return False
        if self.parser._tables is None:
            self.parser._load_tables()
        if core._rx_home is not core.home:
            lat0, lon0, alt0 = core.home
            core._rx_k, core._rx_home = (math.sin(lat0), math.cos(lat0), lon0,
                                         float(alt0)), core.home
        I, G = self.I, self.G  # noqa: E741
        I[ll.I_LAST] = core.last_sensor_usec
        I[ll.I_PERIOD] = core._period_us
        I[ll.I_SEQ] = core._seq
        I[ll.I_SYSID], I[ll.I_COMPID] = core.sysid, core.compid
        I[ll.I_MODE] = _ARMED_MODE
        I[ll.I_NOBS] = 3 * ctrl._n
        last, refs = ctrl._ref_last, self._tables.refs
        # the row the law's last reference is (the last of the rows that object is: a row the
        # loop samples)
        I[ll.I_REF] = next((i for i in range(len(refs) - 1, -1, -1) if refs[i] is last), _NO_ROW)
        I[ll.I_FILLED] = _NO_ROW
        veh = core.vehicle
        G[ll.G_LAND_ALT] = gate.land_alt_m
        G[ll.G_LAND_DEADLINE] = gate.land_deadline_s
        G[ll.G_GCS_ON] = 1.0 if gate.gcs_watch else 0.0
        G[ll.G_GCS_LAST] = gate.gcs_last_heartbeat_s
        G[ll.G_GCS_TIMEOUT] = gate.gcs_timeout_s
        G[ll.G_GCS_LOST] = 1.0 if gate.gcs_lost else 0.0
        G[ll.G_NEXT_TICK] = math.inf if gcs is None else gcs._next_tick
        G[ll.G_NEXT_POLL] = next_poll
        G[ll.G_POLL_S] = self.poll_s
        G[ll.G_OMEGA1_MAX] = veh.omega1_max_rad_s
        G[ll.G_OMEGA2_MAX] = veh.omega2_max_rad_s
        G[ll.G_DELTA_MAX] = veh.delta_max_rad
        return True

    def run(self) -> int:
        """The steps (after :meth:`ready`) until one the Python route takes: the code of what
        stopped them (``autopilot.lockstep_loop``). :meth:`sync` follows, always."""
        core, ctrl, tb = self.core, self.core.controller, self._tables
        return ll.serve(self.tcp.fileno(), DONTWAIT, self.inbuf, self.out, self.pay,
                        self.parser._tables, self.desc, self.cnt, core._rx_k, core._rx_vals,
                        core._rx_times, ctrl._held, ctrl._kveh, ctrl._kgk, tb.knots_s,
                        tb.inv_s, tb.kind, tb.rows, tb.pos, tb.yaw, self.refp, self.refpsi,
                        self.gfds, self.I, self.G, self.R, self._ts)

    def sync(self) -> int:
        """The Python objects of the last step :meth:`run` took, where the Python route keeps
        them: the steps taken."""
        I = self.I  # noqa: E741
        steps = int(I[ll.I_STEPS])
        if not steps:
            return 0
        core, ctrl = self.core, self.core.controller
        v = self.R.tolist()
        meas = _new(Measurement, (v[1], (v[2], v[3], v[4]), (v[5], v[6], v[7]),
                                  (v[8], v[9], v[10]), (v[11], v[12], v[13])))
        src = int(I[ll.I_REF])
        if src >= 0:
            ref = self._tables.refs[src]
        else:
            r = v[ll.R_REF:ll.R_OUT]
            ref = _new(Reference, (((r[0], r[1], r[2]), (r[3], r[4], r[5]), (r[6], r[7], r[8]),
                                    (r[9], r[10], r[11]), (r[12], r[13], r[14])),
                                   (r[15], r[16], r[17])))
        o = v[ll.R_OUT:]
        cmd = _new(ActuatorCommand, (o[0], o[1], o[2], o[3]))
        core.meas = meas
        core._state_wire, core._state_payload = None, self.pay[:int(I[ll.I_PAY])].tobytes()
        n = core._n
        n["state"] += steps
        n["sensor"] += steps
        core.sensor_step_us = core._period_us
        core.last_sensor_usec = int(I[ll.I_LAST])
        core._seq = int(I[ll.I_SEQ])
        core.reference = ref
        core.output = _new(ControllerOutput, (
            cmd, o[4], o[12], (o[13], o[14], o[15]), (o[5], o[6], o[7]), (o[16], o[17], o[18]),
            o[19], (o[20], o[21], o[22]), (o[23], o[24], o[25]), (o[26], o[27], o[28]), o[29],
            _new(Saturation, (o[8] != 0.0, o[9] != 0.0, o[10] != 0.0, o[11] != 0.0)), False))
        core.command = cmd
        h = ctrl._held.tolist()
        no = len(h) - 4
        state = _new(ControllerState, (h[0], h[1], tuple(h[2:2 + no]), (h[2 + no], h[3 + no])))
        ctrl._held_state = core.cstate = state
        # the law's reference rows as its held path leaves them: the last trajectory row met
        # at two steps in a row is in its arrays
        filled = int(I[ll.I_FILLED])
        if filled >= 0:
            ctrl._reference_rows(self._tables.refs[filled])
        ctrl._ref_last = ref
        core.flight.steady_steps(meas, ref)
        c = self.parser.counters
        c.bytes_received += int(I[ll.I_BYTES_IN])
        c.frames_ok += int(I[ll.I_FRAMES])
        c.bytes_ok += int(I[ll.I_BYTES_OK])
        if self.gcs is not None:
            self.gcs._t_sim = meas.t_s
        return steps

    def received(self) -> bytes:
        """The bytes of the receive a HANDOFF stop was at."""
        return self.inbuf[:int(self.I[ll.I_RECV])].tobytes()

    def unsent(self) -> bytes:
        """The part of the last answer a SENT_PART stop did not send."""
        return self.out[int(self.I[ll.I_SENT]):ll.ANSWER_BYTES].tobytes()
