"""The autopilot's ground-station surface: MAVLink in, MAVLink out, no sockets, no wall clock.

``GcsSurface.handle(msg, t_s, source)`` answers one decoded pymavlink message (responses for the
sender); ``handle_bytes(data, t_s, source)`` parses one datagram first (each on its own);
``tick(t_s, snapshot)`` returns the periodic telemetry due at t_s (broadcast), the STATUSTEXT of
every FlightManager event, MISSION_ITEM_REACHED / MISSION_CURRENT and mission-upload retries.
MISSION_SET_CURRENT (like MAV_CMD_DO_SET_MISSION_CURRENT) jumps to an item and is answered with
MISSION_CURRENT.
``t_s`` is the simulated boot time everywhere (the same clock as the measurements).

Robustness: nothing raises out of handle(): malformed or unparsable input, NaN / inf / absurd
fields are refused with the right ACK or dropped and counted (``counters``: bad_messages,
setpoints_dropped, signature_rejects, internal_errors; reported in SYS_STATUS errors_count1..4
and NAMED_VALUE_INT SIG_REJ / BAD_MSG / SP_DROP). Messages addressed to another system or
component are ignored. ``trusted_sources`` collects the sources that sent at least one
well-formed (and, with signing, correctly signed) message: only those become telemetry peers.

Signing (``signing=SigningConfig(...)``, key from a 32-byte file via :func:`load_signing_key`):
every outgoing message is signed (timestamp = ``timestamp0`` + t_s in 10 us units, never going
backwards), and an incoming message is processed only if signed with the key (SHA-256
signature, then pymavlink's per-stream increasing timestamps - only a correctly signed frame
advances its stream's timestamp); unsigned or wrongly signed ones are ignored and counted,
except message ids in ``allow_unsigned``. Signatures are checked from the message's bytes
(``msg.get_msgbuf()``), so the server's parser must not itself be keyed.

SET_POSITION_TARGET_LOCAL_NED and SET_POSITION_TARGET_GLOBAL_INT (frames, type_mask:
autopilot.mavlink.setpoints): another frame, the FORCE bit, NaN / inf in a used field or a
position outside the geofence -> dropped, counted, one STATUSTEXT until a good setpoint arrives.
SET_ATTITUDE_TARGET (attitude or body rates + thrust, autopilot.mavlink.setpoints) is flown in
OFFBOARD by autopilot.control.attitude; a refused one is dropped the same way.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.commander.modes import FlightManager, Mode
from autopilot.mavlink import setpoints
from autopilot.mavlink import telemetry as tm
from autopilot.mavlink.commands import CommandHandler, normalise, px4_custom_mode
from autopilot.mavlink.mission import MissionProtocol
from autopilot.mavlink.params import ParamProtocol, ParamSet
from glmav import jit
from glmav.mav.codec import FrameEncoder, MessagePacker
from glmav.mav.units import boot_ms

M = mavlink2
CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2)
SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | M.MAV_SYS_STATUS_SENSOR_3D_MAG | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_AHRS)
CONTROLS = (M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
            | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
            | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
            | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)
PREARM = M.MAV_SYS_STATUS_PREARM_CHECK


class SigningConfig(NamedTuple):
    key: bytes  # 32 bytes
    link_id: int = 0
    timestamp0: int = 0  # signing timestamp (10 us since 2015-01-01) at t_s = 0
    allow_unsigned: frozenset = frozenset()


def load_signing_key(path: str | Path) -> bytes:
    """A 32-byte signing key file (raw bytes); ValueError otherwise."""
    key = Path(path).read_bytes()
    if len(key) != 32:
        raise ValueError(f"{path}: a signing key must be 32 bytes, got {len(key)}")
    return key


class GcsSurface:
    """One vehicle's MAVLink ground-station surface (see module doc).

    ``GcsSurface(flight_manager, params, home, *, sysid=1, compid=1, signing=None, uid=1)``:
    ``home`` = (lat rad, lon rad, alt m AMSL), the local origin (AutopilotCore.home).
    """

    def __init__(self, flight_manager: FlightManager, params: ParamSet, home, *, sysid: int = 1,
                 compid: int = 1, signing: SigningConfig | None = None, uid: int = 1,
                 kernel: str = "auto") -> None:
        self.fm, self.params, self.home = flight_manager, params, tuple(home)
        self.sysid, self.compid, self.uid = sysid, compid, uid
        self.signing = signing
        self.mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self._packer = MessagePacker()
        self._verifier = None
        if signing is not None:
            if len(signing.key) != 32:
                raise ValueError("signing key must be 32 bytes")
            for link in (self.mav,):
                link.signing.secret_key = signing.key
                link.signing.link_id = signing.link_id
                link.signing.sign_outgoing = True
                link.signing.timestamp = signing.timestamp0
            self._verifier = M.MAVLink(None)
            self._verifier.signing.secret_key = signing.key
            self._verifier.signing.timestamp = signing.timestamp0
        self.streams = tm.Streams()
        self.counters = {"bad_messages": 0, "setpoints_dropped": 0, "signature_rejects": 0,
                         "internal_errors": 0}
        self.params_proto = ParamProtocol(params, self.pack, self.statustext, self.fm.set_config)
        self.mission = MissionProtocol(self.fm, self.home, self.pack, self.statustext)
        self.commands = CommandHandler(self)
        self.trusted_sources: set = set()  # sources that sent a well-formed (signed) message
        self._t = 0.0
        self._sp_warned = False
        self._text_id = 0
        self._last_current: tuple | None = None
        # the landed state last sent in EXTENDED_SYS_STATE (None: not sent yet)
        self._last_landed: int | None = None
        self._snapshot: tm.Snapshot | None = None
        # the streams made of the measurement alone, by message id
        self._meas_encoders: dict[int, Callable] = {
            M.MAVLINK_MSG_ID_ATTITUDE: tm.attitude,
            M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: tm.attitude_quaternion,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: tm.local_position,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
                lambda x: tm.global_position(x, self.home, self.fm.home_ned[2]),
        }
        # the state streams framed from their payloads (unsigned: GcsSurface._encode)
        self._payloads: dict[int, tuple[Callable, FrameEncoder]] = {mid: (fn, FrameEncoder(mid))
                                                                    for mid, fn in (
            (M.MAVLINK_MSG_ID_ATTITUDE, tm.attitude_payloads),
            (M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, tm.attitude_quaternion_payloads),
            (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, tm.local_position_payloads),
            (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
             lambda x: tm.global_position_payloads(x, self.home, self.fm.home_ned[2])),
            (M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, tm.position_target_payloads),
            (M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, tm.actuator_output_payloads),
            (M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT, tm.named_float_payloads),
        )}
        # the tick's state streams framed by one compiled call (unsigned links), or None: the
        # payload route above for each (``kernel``: glmav.jit.choose)
        self._tk = None
        if jit.choose(kernel) == "compiled":
            from autopilot.mavlink import telemetry_kernel as tk

            tk.load()
            self._tk = tk
            self._tk_out, self._tk_raw, self._tk_values, self._tk_ends = tk.arrays()
            self._tk_home: tuple | None = None  # the home of _tk_trig
            self._tk_trig = (0.0, 1.0)

    def set_home(self, home) -> None:
        """The local origin is known (the simulator's first fix: AutopilotCore.origin): global
        coordinates in and out are about it from now on."""
        self.home = tuple(home)
        self.mission.home = self.home

    # --- encoding ----------------------------------------------------------------------------
    def pack(self, msg) -> bytes:
        """The frame of a pymavlink message, with the next sequence number (one counter for
        every frame the vehicle packs, mod 256): pymavlink's own pack when signing, else the
        same bytes through glmav.mav.codec.MessagePacker (the telemetry streams pack ~400
        frames per simulated second, a quarter of the cost)."""
        mav = self.mav
        seq = mav.seq
        if self.signing is not None:
            ts = self.signing.timestamp0 + int(self._t * 1e5)
            mav.signing.timestamp = max(mav.signing.timestamp, ts)
            frame = msg.pack(mav)
        else:
            frame = self._packer(msg, seq, mav.srcSystem, mav.srcComponent)
        # every frame its own sequence number, as a ground station counts its losses by them
        # (msg.pack does not advance it; pymavlink's send() would)
        mav.seq = (seq + 1) & 0xFF
        return frame

    def statustext(self, severity: int, text: str) -> bytes:
        """STATUSTEXT frames; a text over 50 chars goes in MAVLink 2 chunks (id, chunk_seq)."""
        raw = text.encode("ascii", "replace")[:500]
        if len(raw) <= 50:
            return self.pack(M.MAVLink_statustext_message(severity, raw))
        self._text_id = self._text_id % 65535 + 1
        chunks = [raw[k:k + 50] for k in range(0, len(raw), 50)]
        if len(chunks[-1]) == 50:
            chunks.append(b"")  # the last chunk carries the terminating NUL
        return b"".join(self.pack(M.MAVLink_statustext_message(severity, c, self._text_id, k))
                        for k, c in enumerate(chunks))

    def _set_time(self, t_s: float) -> None:
        if isinstance(t_s, (int, float)) and math.isfinite(t_s):
            self._t = max(self._t, float(t_s))

    # --- input -------------------------------------------------------------------------------
    def handle_bytes(self, data: bytes, t_s: float, source=None) -> list[bytes]:
        """Parse one datagram from ``source`` and handle each message. Every datagram is parsed
        on its own (MAVLink never splits a frame across datagrams): junk at the end of one,
        counted as a bad message, cannot swallow the well-formed frames of the next."""
        parser = M.MAVLink(None)
        parser.robust_parsing = True
        out: list[bytes] = []
        try:
            msgs = parser.parse_buffer(bytes(data)) or []
        except M.MAVError:
            self.counters["bad_messages"] += 1
            msgs = []
        if len(parser.buf) > parser.buf_index:  # a partial frame left over
            self.counters["bad_messages"] += 1
        for msg in msgs:
            out.extend(self.handle(msg, t_s, source))
        return out

    def handle(self, msg, t_s: float, source=None) -> list[bytes]:
        """Responses to one pymavlink message; never raises (see module doc)."""
        try:
            self._set_time(t_s)
            t = self._t
            out = self._dispatch(msg, t, source)
            return out + self._drain_events(t)
        except Exception as exc:  # noqa: BLE001 - the contract: nothing escapes handle()
            self.counters["internal_errors"] += 1
            self.counters["bad_messages"] += 1
            try:
                return [self.statustext(3, f"Internal error on message: {type(exc).__name__}")]
            except Exception:  # noqa: BLE001
                return []

    def _signed_ok(self, msg) -> bool:
        if self._verifier is None:
            return True
        if msg.get_msgId() in self.signing.allow_unsigned:
            return True
        buf = msg.get_msgbuf()
        header = getattr(msg, "_header", None)
        signed = bool(buf) and header is not None and header.incompat_flags & 1
        if not signed or len(buf) < 13:
            return False
        # the signature first, then the timestamp: pymavlink's check_signature records a
        # stream's timestamp before comparing signatures, so one forged frame with a far-future
        # timestamp would lock the real sender out
        if hashlib.sha256(self.signing.key + bytes(buf[:-6])).digest()[:6] != bytes(buf[-6:]):
            return False
        v = self._verifier
        v.signing.timestamp = max(v.signing.timestamp,
                                  self.signing.timestamp0 + int(self._t * 1e5))
        return v.check_signature(bytearray(buf), msg.get_srcSystem(), msg.get_srcComponent())

    def _dispatch(self, msg, t: float, source) -> list[bytes]:
        if msg is None or not hasattr(msg, "get_type") or msg.get_type() in ("BAD_DATA",
                                                                               "UNKNOWN"):
            self.counters["bad_messages"] += 1
            return []
        if not self._signed_ok(msg):
            self.counters["signature_rejects"] += 1
            return []
        self.trusted_sources.add(source)
        if (msg.get_srcSystem(), msg.get_srcComponent()) == (self.sysid, self.compid):
            return []
        ts = getattr(msg, "target_system", None)
        tc = getattr(msg, "target_component", None)
        if (ts is not None and ts not in (0, self.sysid)) or \
                (tc is not None and tc not in (0, self.compid)):
            return []
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            if msg.get_srcSystem() != self.sysid:
                self.fm.gcs_heartbeat(t)
            return []
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            return self._command(msg, t)
        if kind in ("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT",
                    "SET_ATTITUDE_TARGET"):
            return self._setpoint(msg, t)
        if kind.startswith("PARAM_"):
            return self.params_proto.handle(msg, t)
        if kind == "MISSION_SET_CURRENT":  # answered with MISSION_CURRENT (as PX4 does)
            self.fm.set_mission_current(int(msg.seq), t)
            self._last_current = None
            return self.mission_current_changed()
        if kind.startswith("MISSION_"):
            return self.mission.handle(msg, t)
        if kind == "TIMESYNC":
            if msg.tc1 == 0:
                return [self.pack(M.MAVLink_timesync_message(int(t * 1e9), msg.ts1))]
            return []
        return []

    def _command(self, msg, t: float) -> list[bytes]:
        c = normalise(msg)
        result, extra = self.commands.run(c, t)
        ack = M.MAVLink_command_ack_message(msg.command, result, 0, 0, msg.get_srcSystem(),
                                            msg.get_srcComponent())
        # what the command sent (a requested message, MESSAGE_INTERVAL) goes out before the ACK
        # that reports it (PX4 sends a requested message from inside the command's handler),
        # so the frames leave in the order of their sequence numbers
        return extra + [self.pack(ack)]

    def _setpoint(self, msg, t: float) -> list[bytes]:
        if msg.get_type() == "SET_ATTITUDE_TARGET":
            target = setpoints.decode_attitude(msg, t)
            reason = target if isinstance(target, str) else ""
            if not reason:
                res = self.fm.offboard_attitude(target)
                reason = "" if res.ok else res.reason
        else:
            m = self.fm.meas
            sp = setpoints.decode(msg, None if m is None else m.p_ned_m,
                                  None if m is None else m.eta_rad[2], self.home,
                                  self.fm.home_ned[2])
            reason = sp.reason
            if not reason:
                res = self.fm.offboard_setpoint(t, sp.p, sp.v, sp.a, sp.yaw, sp.yaw_rate)
                reason = "" if res.ok else res.reason
        if not reason:
            self._sp_warned = False
            return []
        self.counters["setpoints_dropped"] += 1
        if self._sp_warned:
            return []
        self._sp_warned = True
        return [self.statustext(4, f"Setpoint dropped: {reason}")]

    # --- output ------------------------------------------------------------------------------
    def _drain_events(self, t: float) -> list[bytes]:
        out = []
        for ev in self.fm.pop_events():
            out.append(self.statustext(ev.severity, ev.text))
            if ev.reached_seq is not None:
                out.append(self.pack(M.MAVLink_mission_item_reached_message(ev.reached_seq)))
        return out

    def mission_current_changed(self) -> list[bytes]:
        cur = self._mission_current_state()
        if cur == self._last_current:
            return []
        self._last_current = cur
        return [self.pack(M.MAVLink_mission_current_message(*cur))]

    def landed_changed(self) -> list[bytes]:
        """EXTENDED_SYS_STATE at once when the landed state changed since it was last sent (a
        touchdown disarms in the same step, and a client must never see the vehicle disarmed
        while its last landed state still says in the air); nothing before the stream's first
        message."""
        if self._last_landed is None or int(self.fm.landed) == self._last_landed:
            return []
        return [self.pack(self._extended_sys_state())]

    def _extended_sys_state(self):
        landed = int(self.fm.landed)
        self._last_landed = landed
        return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, landed)

    def _mission_current_state(self) -> tuple[int, int, int, int]:
        fm = self.fm
        n = len(fm.mission)
        if n == 0:
            state = M.MISSION_STATE_NO_MISSION
        elif fm.mission_done:
            state = M.MISSION_STATE_COMPLETE
        elif fm.mode == Mode.MISSION and fm.armed():
            state = M.MISSION_STATE_ACTIVE
        else:
            state = M.MISSION_STATE_NOT_STARTED
        seq = min(fm.mission_current, max(n - 1, 0))
        return seq, n, state, 1 if fm.mode == Mode.MISSION else 0

    def heartbeat(self):
        fm = self.fm
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED \
            | M.MAV_MODE_FLAG_GUIDED_ENABLED | M.MAV_MODE_FLAG_AUTO_ENABLED
        if fm.armed():
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        if fm.meas is None:
            status = M.MAV_STATE_BOOT
        elif fm.armed():
            status = M.MAV_STATE_CRITICAL if fm.singular or not fm.link_healthy \
                else M.MAV_STATE_ACTIVE
        else:
            status = M.MAV_STATE_STANDBY
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_COAXIAL, M.MAV_AUTOPILOT_PX4, base,
                                           px4_custom_mode(fm.mode), status, 3)

    def sys_status(self):
        fm = self.fm
        enabled = SENSORS | (CONTROLS if fm.armed() else 0) | PREARM
        healthy = (SENSORS | CONTROLS) if fm.meas is not None and fm.link_healthy else 0
        if fm.prearm_check().ok:
            healthy |= PREARM
        c = self.counters
        errs = [min(c[k], 65535) for k in ("signature_rejects", "bad_messages",
                                             "setpoints_dropped", "internal_errors")]
        return M.MAVLink_sys_status_message(SENSORS | CONTROLS | PREARM, enabled, healthy, 0,
                                            65535, -1, -1, 0, 0, *errs)

    def autopilot_version(self):
        return M.MAVLink_autopilot_version_message(
            CAPABILITIES, 0x01000000 | 0xFF, 0, 0, 1, [0] * 8, [0] * 8, [0] * 8, 0, 0, self.uid)

    def message_now(self, msg_id: int, t_s: float) -> list[bytes] | None:
        """MAV_CMD_REQUEST_MESSAGE: the message now (None if unknown / nothing to send)."""
        if msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return [self.pack(self.autopilot_version())]
        if msg_id in tm.DEFAULT_RATES_HZ:
            return self._encode(msg_id, self._snapshot, t_s)
        return None

    def _encode(self, mid: int, s: tm.Snapshot | None, t_s: float) -> list[bytes] | None:
        direct = self._payloads.get(mid) if self.signing is None else None
        if direct is not None:  # the frames self.pack gives the messages of _encode_state
            return None if s is None else self._frame_payloads(direct, s)
        if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
            msgs = [self.heartbeat()]
        elif mid == M.MAVLINK_MSG_ID_SYS_STATUS:
            msgs = [self.sys_status()]
        elif mid == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            msgs = [self._extended_sys_state()]
        elif mid == M.MAVLINK_MSG_ID_HOME_POSITION:
            msgs = [tm.home_position(self.home, t_s, self.fm.home_ned)]
        elif mid == M.MAVLINK_MSG_ID_MISSION_CURRENT:
            msgs = [M.MAVLink_mission_current_message(*self._mission_current_state())]
        elif mid == M.MAVLINK_MSG_ID_NAMED_VALUE_INT:
            c, ms = self.counters, boot_ms(t_s)
            msgs = [M.MAVLink_named_value_int_message(ms, n.encode(), min(c[k], 2**31 - 1))
                    for n, k in (("SIG_REJ", "signature_rejects"), ("BAD_MSG", "bad_messages"),
                                 ("SP_DROP", "setpoints_dropped"))]
        else:
            msgs = self._encode_state(mid, s)
        return None if msgs is None else [self.pack(m) for m in msgs]

    def _frame_payloads(self, direct: tuple[Callable, FrameEncoder], s: tm.Snapshot):
        """What ``[self.pack(m) for m in msgs]`` returns for the messages of a state stream,
        from their payloads (telemetry's ``*_payloads``): each frame with the next sequence
        number, the counter advanced frame by frame."""
        payloads, encode = direct
        payloads = payloads(s)
        if payloads is None:
            return None
        mav = self.mav
        sysid, compid = mav.srcSystem, mav.srcComponent
        out = []
        for p in payloads:
            seq = mav.seq
            out.append(encode(p, seq, sysid, compid))
            mav.seq = (seq + 1) & 0xFF
        return out

    def _encode_due(self, due: list[int], s: tm.Snapshot, t_s: float) -> list[bytes]:
        """``[f for mid in due for f in self._encode(mid, s, t_s) or []]``, each run of the
        state streams in it (``telemetry_kernel.STREAMS``, in their order) framed by one
        compiled call; a run the compiled call declines takes ``_encode``, which raises where
        the payload route does."""
        bit = self._tk.BIT
        out: list[bytes] = []
        mask = last = 0
        run: list[int] = []
        for mid in due:
            b = bit.get(mid, 0)
            if b > last:  # the next state stream of a run
                mask |= b
                last = b
                run.append(mid)
                continue
            if mask:
                out += self._state_run(mask, run, s, t_s)
                mask = last = 0
                run = []
            if b:
                mask = last = b
                run.append(mid)
            else:
                out.extend(self._encode(mid, s, t_s) or [])
        if mask:
            out += self._state_run(mask, run, s, t_s)
        return out

    def _state_run(self, mask: int, run: list[int], s: tm.Snapshot, t_s: float) -> list[bytes]:
        """The frames of the state streams ``run`` (``mask`` their bits) with the next sequence
        numbers: ``telemetry_kernel.state_frames``, or ``_encode`` of each where it declines."""
        tk = self._tk
        home = self.home
        if home is not self._tk_home:
            self._tk_home, self._tk_trig = home, (math.sin(home[0]), math.cos(home[0]))
        mav = self.mav
        sysid, compid = mav.srcSystem, mav.srcComponent
        n = -1
        if 0 <= sysid <= 255 and 0 <= compid <= 255:
            try:
                flags = tk.fill(self._tk_raw, s, home, *self._tk_trig, self.fm.home_ned[2])
            except (TypeError, ValueError, OverflowError, IndexError):
                flags = None
            if flags is not None:
                seq = mav.seq
                n = tk.state_frames(self._tk_out, mask, self._tk_values, *flags, seq, sysid,
                                    compid, self._tk_ends)
        if n < 0:
            out: list[bytes] = []
            for mid in run:
                out.extend(self._encode(mid, s, t_s) or [])
            return out
        mav.seq = (seq + n) & 0xFF
        if not n:
            return []
        ends = self._tk_ends[:n].tolist()
        data = self._tk_out[:ends[-1]].tobytes()
        return [data[a:b] for a, b in zip([0, *ends[:-1]], ends, strict=True)]

    def _encode_state(self, mid: int, s: tm.Snapshot | None) -> list | None:
        if s is None:
            return None
        enc = self._meas_encoders.get(mid)
        if enc is not None:
            return None if s.meas is None else [enc(s)]
        if mid == M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED:
            return None if s.reference is None else [tm.position_target(s)]
        if mid == M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS:
            return [tm.actuator_outputs(s)]
        if mid == M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT:
            return None if s.output is None else tm.named_floats(s)
        return None

    def keepalive(self, heartbeat: bool = True) -> list[bytes]:
        """While the sim link is down (the server calls it on the wall clock): the pending
        event STATUSTEXTs and, if ``heartbeat``, HEARTBEAT + SYS_STATUS; simulated time stands
        still, no stream is scheduled. Never raises."""
        try:
            out = (self._drain_events(self._t) + self.mission_current_changed()
                   + self.landed_changed())
            if heartbeat:
                out += [self.pack(self.heartbeat()), self.pack(self.sys_status())]
            return out
        except Exception:  # noqa: BLE001 - the keep-alive must never stop the autopilot
            self.counters["internal_errors"] += 1
            return []

    def tick(self, t_s: float, snapshot: tm.Snapshot | None = None) -> list[bytes]:
        """Telemetry due at t_s, event STATUSTEXTs, mission retries; never raises."""
        try:
            self._set_time(t_s)
            t = self._t
            self._snapshot = snapshot
            out = self.mission.tick(t)
            out += self._drain_events(t)
            out += self.mission_current_changed()
            out += self.landed_changed()
            due = self.streams.due(t)
            if due:
                if self._tk is not None and snapshot is not None and self.signing is None:
                    out += self._encode_due(due, snapshot, t)
                else:
                    for mid in due:
                        out.extend(self._encode(mid, snapshot, t) or [])
            return out
        except Exception as exc:  # noqa: BLE001 - telemetry must never stop the autopilot
            self.counters["internal_errors"] += 1
            return [self.statustext(3, f"Telemetry error: {type(exc).__name__}")]
