"""MAVLink over zenoh: a link with the surface of the byte transports of :mod:`glmav.mav.links`.

:class:`ZenohLink` publishes on one key and subscribes to one key expression. Constructors open
nothing; ``open()`` takes the process's shared session (:mod:`glmav.mav.zenoh_config`) and
declares the publisher and the subscriber; ``close()`` undeclares them and releases the session.

Received samples go through a zenoh callback (a zenoh thread) into a bounded queue that drops the
oldest sample when full (``stats.dropped_queue``). ``recv()`` never blocks; ``wait(timeout)``
blocks on a condition variable; ``fileno()`` (a self-pipe) serves ``select`` next to sockets.
The sim link's :class:`SimZenohLink` has no callback: its samples wait in zenoh's own bounded
ring and ``wait`` blocks in zenoh with the GIL released (the per-sample cost of the callback is
measured in bench/bench_zenoh.py). Payloads are not parsed here: consumers parse (and count
garbage) with :class:`glmav.mav.codec.StreamParser`.

Role helpers: :func:`vehicle_link`, :func:`gcs_link`, :func:`sitl_sim_link`,
:func:`autopilot_sim_link` (the last two: :class:`SimZenohLink`). The GCS link routes each
frame it sends to ``glmav/<target_system>/mavlink/in`` (or to every vehicle seen so far when the
message has no target or targets 0).
"""

from __future__ import annotations

import json
import os
import re
import struct
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import zenoh
from pymavlink.dialects.v20 import common as _dialect

from glmav.mav import codec
from glmav.mav.zenoh_config import (
    ENCODING_JSON,
    ENCODING_MAVLINK,
    ZenohOptions,
    acquire_session,
    key_mavlink_in,
    key_mavlink_out,
    key_sim_actuator,
    key_sim_sensor,
    key_telemetry,
    release_session,
    sysid_of_key,
)


class ZenohSample(NamedTuple):
    """One received sample: its key, the system id in the key (None if none), the bytes, and
    the publishing session's id when the sample carries one (HEARTBEATs of vehicle links)."""

    key: str
    sysid: int | None
    payload: bytes
    source: bytes | None = None


@dataclass
class ZenohLinkStats:
    samples_sent: int = 0
    samples_received: int = 0
    dropped_queue: int = 0  # oldest samples dropped because the receive queue was full
    no_target: int = 0  # GCS frames not sent: no target_system and no vehicle seen yet


# --- frame helpers ------------------------------------------------------------------------------

_FMT_TOKEN = re.compile(r"(\d*)([a-zA-Z])")


def _target_offsets() -> dict[int, int]:
    """msgid -> byte offset of ``target_system`` in the wire payload, for the messages with one."""
    out = {}
    for msgid, cls in _dialect.mavlink_map.items():
        if "target_system" not in cls.ordered_fieldnames:
            continue
        tokens = _FMT_TOKEN.findall(cls.unpacker.format.lstrip("<"))
        offset = 0
        for name, (count, char) in zip(cls.ordered_fieldnames, tokens, strict=True):
            if name == "target_system":
                out[msgid] = offset
                break
            offset += struct.calcsize("<" + char) * (int(count) if count else 1)
    return out


#: msgid -> offset of target_system in the payload (computed from pymavlink's dialect).
TARGET_OFFSETS: dict[int, int] = _target_offsets()


def target_system_of(frame: codec.Frame) -> int | None:
    """The message's target_system (0 = broadcast), or None when the message has no such field.
    A MAVLink 2 payload truncated before the field means 0."""
    off = TARGET_OFFSETS.get(frame.msgid)
    if off is None:
        return None
    return frame.payload[off] if off < len(frame.payload) else 0


def frame_length(data: bytes, pos: int = 0) -> int | None:
    """Length of the frame whose header starts at ``data[pos]`` (from its header alone), or None
    when ``data[pos:]`` does not start with a complete header."""
    n = len(data) - pos
    if n < 1:
        return None
    b0 = data[pos]
    if b0 == codec.MAGIC_V2 and n >= codec.HEADER_LEN_V2:
        signed = data[pos + 2] & codec.IFLAG_SIGNED
        return codec.HEADER_LEN_V2 + data[pos + 1] + 2 + (codec.SIGNATURE_LEN if signed else 0)
    if b0 == codec.MAGIC_V1 and n >= codec.HEADER_LEN_V1:
        return codec.HEADER_LEN_V1 + data[pos + 1] + 2
    return None


def split_concatenated(data: bytes) -> list[bytes]:
    """Cut ``data`` into frames by their headers when it is exactly a run of whole frames;
    otherwise ``[data]`` unchanged (the consumer's parser deals with it). No checksum is checked."""
    out = []
    pos = 0
    while pos < len(data):
        n = frame_length(data, pos)
        if n is None or pos + n > len(data):
            return [data]
        out.append(data[pos:pos + n])
        pos += n
    return out


def _is_heartbeat(frame: bytes) -> bool:
    """True for a MAVLink 1 or 2 frame (by its header) of message id 0."""
    if len(frame) >= codec.HEADER_LEN_V2 and frame[0] == codec.MAGIC_V2:
        return frame[7] == 0 and frame[8] == 0 and frame[9] == 0
    return len(frame) >= codec.HEADER_LEN_V1 and frame[0] == codec.MAGIC_V1 and frame[5] == 0


class TelemetryEncoder:
    """Raw frame -> (MSG_NAME, JSON text) via pymavlink's decoder, for dashboards; None for
    anything that is not one valid frame of a known message (pymavlink alone would return
    UNKNOWN_* messages for some and raise IndexError on others)."""

    def __init__(self):
        self._mav = _dialect.MAVLink(None)

    def __call__(self, frame: bytes) -> tuple[str, str] | None:
        try:
            codec.decode_frame(frame)
            msg = self._mav.decode(bytearray(frame))
        except (codec.FrameError, _dialect.MAVError):
            return None
        d = msg.to_dict()
        return d["mavpackettype"], json.dumps(d, default=_json_default)


def _json_default(value):
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    return str(value)


# --- the link -----------------------------------------------------------------------------------


class ZenohLink:
    """Publish on ``pub_key`` and receive from ``sub_key`` (a key expression, may hold ``*``).

    ``split_frames``: ``send`` publishes each frame of a run of concatenated frames as its own
    sample (the ``mavlink`` keys carry one frame per sample); otherwise ``send(data)`` is one
    sample (the sim link: the frames of one step). ``congestion``: zenoh's DROP (default, like
    UDP) or BLOCK (the lockstep sim link must not lose a step).
    """

    def __init__(
        self,
        options: ZenohOptions,
        pub_key: str | None,
        sub_key: str | None,
        *,
        split_frames: bool = True,
        congestion: zenoh.CongestionControl = zenoh.CongestionControl.DROP,
        telemetry_sysid: int | None = None,
        tag_heartbeats: bool = False,
        subscribe: bool = True,
    ):
        if options.queue_len < 1:
            raise ValueError(f"queue_len must be >= 1, got {options.queue_len}")
        self.options = options
        self.pub_key, self.sub_key = pub_key, sub_key
        self.split_frames = split_frames
        self.congestion = congestion
        self.telemetry_sysid = telemetry_sysid
        self.tag_heartbeats = tag_heartbeats  # HEARTBEAT samples carry the session id
        self.subscribe_on_open = subscribe
        self._source_tag: bytes | None = None
        self._matching = None
        self.matched = False  # a subscriber matches pub_key (kept by watch_matching())
        self.stats = ZenohLinkStats()
        self.session: zenoh.Session | None = None
        self._pub = None
        self._sub = None
        self._tele: TelemetryEncoder | None = None
        self._tele_pubs: dict[str, zenoh.Publisher] = {}
        self._queue: deque[ZenohSample] = deque()
        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)
        self._signalled = False
        self._fd_used = False  # the self-pipe is written only once fileno() has been asked for
        self._rfd = self._wfd = -1

    # -- lifecycle --

    def open(self) -> ZenohLink:
        if self.session is not None:
            return self
        self._rfd, self._wfd = os.pipe()
        os.set_blocking(self._rfd, False)
        os.set_blocking(self._wfd, False)
        try:
            self.session = acquire_session(self.options)
        except ConnectionError:
            self._close_pipe()
            raise
        if self.pub_key is not None:
            self._pub = self._publisher(self.pub_key, ENCODING_MAVLINK)
        if self.sub_key is not None and self.subscribe_on_open:
            self.declare_subscriber()
        if self.telemetry_sysid is not None:
            self._tele = TelemetryEncoder()
        if self.tag_heartbeats:
            self._source_tag = str(self.session.zid()).encode()
        return self

    def declare_subscriber(self) -> None:
        """Subscribe to ``sub_key`` (done by open() unless the link was made with
        ``subscribe=False``, e.g. to subscribe only once a peer is there)."""
        assert self.session is not None, "open() first"
        if self._sub is None and self.sub_key is not None:
            self._sub = self.session.declare_subscriber(
                self.sub_key, zenoh.handlers.Callback(self._on_sample, indirect=False))

    def watch_matching(self) -> None:
        """Keep ``matched`` up to date: True while some subscriber matches ``pub_key``."""
        assert self._pub is not None, "open() first, on a link with a publish key"
        if self._matching is None:
            self._matching = self._pub.declare_matching_listener(
                zenoh.handlers.Callback(self._on_matching, indirect=False))
            self.matched = self.matched or self._pub.matching_status.matching

    def _on_matching(self, status) -> None:
        self.matched = bool(status.matching)
        with self._cond:
            self._cond.notify_all()  # wait() returns: the caller looks at ``matched``

    def peers(self) -> int:
        """How many zenoh routers and peers this link's session is connected to."""
        assert self.session is not None, "open() first"
        info = self.session.info
        return len(list(info.routers_zid())) + len(list(info.peers_zid()))

    def _publisher(self, key: str, encoding) -> zenoh.Publisher:
        assert self.session is not None, "open() first"
        return self.session.declare_publisher(
            key, encoding=encoding, congestion_control=self.congestion, express=True
        )

    def close(self) -> None:
        if self.session is None:
            return
        for ent in (self._matching, self._sub, self._pub, *self._tele_pubs.values()):
            if ent is not None:
                try:
                    ent.undeclare()
                except zenoh.ZError:
                    pass  # the session is already closed
        self._sub = self._pub = self._matching = None
        self.matched = False
        self._tele_pubs.clear()
        self.session = None
        release_session(self.options)
        self._close_pipe()

    def _close_pipe(self) -> None:
        with self._lock:
            for fd in (self._rfd, self._wfd):
                if fd >= 0:
                    os.close(fd)
            self._rfd = self._wfd = -1

    def __enter__(self) -> ZenohLink:
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    # -- receive --

    def _on_sample(self, sample: zenoh.Sample) -> None:
        """zenoh thread: queue the sample (drop-oldest) and wake wait()."""
        key = str(sample.key_expr)
        att = sample.attachment
        item = ZenohSample(key, sysid_of_key(key), sample.payload.to_bytes(),
                           None if att is None else att.to_bytes())
        with self._lock:
            if self._wfd < 0:
                return
            q = self._queue
            if len(q) >= self.options.queue_len:
                q.popleft()
                self.stats.dropped_queue += 1
            q.append(item)
            self.stats.samples_received += 1
            self._cond.notify()
            if self._fd_used and not self._signalled:
                self._signalled = True
                try:
                    os.write(self._wfd, b"\x00")
                except BlockingIOError:
                    pass
        self._on_received(item)

    def _on_received(self, item: ZenohSample) -> None:
        """Hook for subclasses (zenoh thread, outside the lock)."""

    def recv_samples(self) -> list[ZenohSample]:
        """Every sample waiting now, oldest first ([] when none). Never blocks."""
        with self._lock:
            if not self._queue:
                return []
            out = list(self._queue)
            self._queue.clear()
            if self._signalled:
                self._signalled = False
                try:
                    os.read(self._rfd, 4096)
                except BlockingIOError:
                    pass
        return out

    def recv(self) -> bytes:
        """The payloads waiting now, concatenated (b"" when none), like ``TcpStream.recv``."""
        return b"".join(s.payload for s in self.recv_samples())

    def recv_payloads(self, spin_s: float = 0.0) -> list[bytes]:
        """The payloads waiting now, one per sample, oldest first; when none, poll the queue
        without sleeping for up to ``spin_s`` s first (lockstep: see TcpStream.recv_spin)."""
        if spin_s > 0.0 and not self._queue:
            end = time.perf_counter() + spin_s
            while not self._queue and time.perf_counter() < end:
                pass
        return [s.payload for s in self.recv_samples()]

    def pending(self) -> int:
        with self._lock:
            return len(self._queue)

    def fileno(self) -> int:
        """Readable when samples are waiting (for select next to sockets)."""
        with self._lock:
            if not self._fd_used and self._wfd >= 0:
                self._fd_used = True
                if self._queue and not self._signalled:
                    self._signalled = True
                    os.write(self._wfd, b"\x00")
        return self._rfd

    def wait(self, timeout: float) -> bool:
        """Block until a sample is waiting or ``timeout`` s pass; True when one is. (A condition
        variable: ~2x faster wake-up than select on the self-pipe, bench/bench_zenoh.py.)"""
        with self._cond:
            if not self._queue and self._wfd >= 0:
                self._cond.wait(max(timeout, 0.0))
            return bool(self._queue)

    # -- send --

    def send(self, data: bytes) -> None:
        """Publish ``data`` on the link's key (each frame its own sample when split_frames)."""
        assert self._pub is not None, "open() first, on a link with a publish key"
        frames = split_concatenated(data) if self.split_frames else [data]
        for f in frames:
            if self._source_tag is not None and _is_heartbeat(f):
                self._pub.put(f, attachment=self._source_tag)
            else:
                self._pub.put(f)
            self.stats.samples_sent += 1
            if self._tele is not None:
                self._publish_telemetry(f)

    def _publish_telemetry(self, frame: bytes) -> None:
        decoded = self._tele(frame) if self._tele is not None else None
        if decoded is None:
            return
        name, text = decoded
        pub = self._tele_pubs.get(name)
        if pub is None:
            pub = self._publisher(key_telemetry(self.telemetry_sysid, name), ENCODING_JSON)
            self._tele_pubs[name] = pub
        pub.put(text)


class GcsZenohLink(ZenohLink):
    """Ground-station side: receives ``glmav/<sysid or *>/mavlink/out``, sends each frame to
    ``glmav/<target_system>/mavlink/in``, or to every vehicle seen when it has no target (or 0)."""

    def __init__(self, options: ZenohOptions, sysid: int | None = None):
        sub = key_mavlink_out("*" if sysid is None else sysid)
        super().__init__(options, None, sub, split_frames=True)
        self.vehicle_filter = sysid
        self.known_vehicles: set[int] = set() if sysid is None else {sysid}
        self._in_pubs: dict[int, zenoh.Publisher] = {}

    def _on_received(self, item: ZenohSample) -> None:
        if item.sysid is not None and item.sysid not in self.known_vehicles:
            self.known_vehicles = self.known_vehicles | {item.sysid}  # swap: readers never lock

    def close(self) -> None:
        for pub in self._in_pubs.values():
            try:
                pub.undeclare()
            except zenoh.ZError:
                pass
        self._in_pubs.clear()
        super().close()

    def targets_of(self, frame: codec.Frame) -> list[int]:
        """The vehicles a frame goes to."""
        t = target_system_of(frame)
        if t:
            return [t]
        return sorted(self.known_vehicles)

    def send_to(self, sysid: int, frame: bytes) -> None:
        """Publish one raw frame to ``glmav/<sysid>/mavlink/in``."""
        pub = self._in_pubs.get(sysid)
        if pub is None:
            pub = self._publisher(key_mavlink_in(sysid), ENCODING_MAVLINK)
            self._in_pubs[sysid] = pub
        pub.put(frame)
        self.stats.samples_sent += 1

    def send(self, data: bytes) -> None:
        """Route each valid frame of ``data`` by its target_system; invalid bytes are dropped."""
        for raw in split_concatenated(data):
            try:
                frame = codec.decode_frame(raw)
            except codec.FrameError:
                self.stats.no_target += 1
                continue
            targets = self.targets_of(frame)
            if not targets:
                self.stats.no_target += 1
            for t in targets:
                self.send_to(t, raw)


class SimZenohLink(ZenohLink):
    """The sim link's :class:`ZenohLink`: samples wait in zenoh's own bounded ring
    (``zenoh.handlers.RingChannel`` of ``queue_len`` samples, the oldest dropped when full)
    instead of going through a Python callback, and ``wait`` blocks in zenoh's ``recv`` with
    the GIL released.

    The callback costs every sample a GIL hand-over between zenoh's thread and the main one
    (~90 us of CPU per sample on each side, bench/bench_zenoh.py); here zenoh's thread never
    runs Python. zenoh's ``recv`` has no timeout, so ``wait(timeout)`` gets one from a watchdog
    thread (started by the first blocking wait, ticking every ``WATCH_TICK_S``) that publishes
    a wake sample, on this session only, to the link's own key when the wait's deadline has
    passed, or when the publisher's matching status changes. Wake samples carry
    ``WAKE_ATTACHMENT`` and the number of the wait they end; they never reach the caller.
    Not selectable (no ``fileno``); ``stats.dropped_queue`` stays 0 (zenoh's ring does not say
    what it dropped). A signal (SIGTERM, Ctrl-C) is handled when the wait returns: within its
    timeout and a tick."""

    WATCH_TICK_S = 0.01  # the watchdog looks at the armed deadline at least this often
    WAKE_ATTACHMENT = b"glmav-wake"

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._held: list[zenoh.Sample] = []  # received by wait(), not yet handed out
        self._wait_no = 0  # number of the current blocking wait
        self._armed: tuple[int, float] | None = None  # (wait number, monotonic deadline)
        self._wake_pub = None
        self._watchdog: threading.Thread | None = None
        self._stop = threading.Event()

    def declare_subscriber(self) -> None:
        assert self.session is not None, "open() first"
        if self._sub is None and self.sub_key is not None:
            self._wake_pub = self.session.declare_publisher(
                self.sub_key, allowed_destination=zenoh.Locality.SESSION_LOCAL)
            self._sub = self.session.declare_subscriber(
                self.sub_key, zenoh.handlers.RingChannel(self.options.queue_len))

    def close(self) -> None:
        if self._watchdog is not None:
            self._stop.set()
            self._watchdog.join()
            self._watchdog = None
        if self._wake_pub is not None:
            try:
                self._wake_pub.undeclare()
            except zenoh.ZError:
                pass
            self._wake_pub = None
        self._held = []
        super().close()

    # -- the watchdog --

    def _on_matching(self, status) -> None:
        self.matched = bool(status.matching)
        armed = self._armed
        if armed is not None:
            self._armed = (armed[0], 0.0)  # end the current wait: the caller looks at matched

    def _watch(self) -> None:
        """Watchdog thread: wake the blocking wait whose deadline has passed (once per wait)."""
        woken = 0
        tick = self.WATCH_TICK_S
        stop = self._stop
        while not stop.is_set():
            armed = self._armed
            sleep_s = tick
            if armed is not None and armed[0] > woken:
                left = armed[1] - time.monotonic()
                if left <= 0.0:
                    woken = armed[0]
                    try:
                        self._wake_pub.put(armed[0].to_bytes(8, "little"),
                                           attachment=self.WAKE_ATTACHMENT)
                    except (zenoh.ZError, AttributeError):
                        return  # closed under us
                else:
                    sleep_s = min(tick, left)
            stop.wait(sleep_s)

    def _is_wake(self, sample: zenoh.Sample) -> bool:
        att = sample.attachment
        return att is not None and att.to_bytes() == self.WAKE_ATTACHMENT

    def _try_sample(self) -> zenoh.Sample | None:
        """The next sample in zenoh's ring that is not a wake, or None (without waiting)."""
        try_recv = self._sub.try_recv
        while (s := try_recv()) is not None:
            if not self._is_wake(s):
                return s
        return None

    # -- receive --

    def _take(self) -> list[zenoh.Sample]:
        """Every sample waiting now (held by wait() and in zenoh's ring), wakes left out."""
        out, self._held = self._held, []
        if self._sub is not None:
            while (s := self._try_sample()) is not None:
                out.append(s)
        self.stats.samples_received += len(out)
        return out

    def recv_samples(self) -> list[ZenohSample]:
        out = []
        for s in self._take():
            key = str(s.key_expr)
            att = s.attachment
            out.append(ZenohSample(key, sysid_of_key(key), s.payload.to_bytes(),
                                   None if att is None else att.to_bytes()))
        return out

    def recv_payloads(self, spin_s: float = 0.0) -> list[bytes]:
        """The payloads waiting now, oldest first; when none, poll zenoh's ring without
        sleeping for up to ``spin_s`` s first (lockstep: see TcpStream.recv_spin)."""
        if spin_s > 0.0 and not self._held and self._sub is not None:
            end = time.perf_counter() + spin_s
            while time.perf_counter() < end:
                s = self._try_sample()
                if s is not None:
                    self._held.append(s)
                    break
        return [s.payload.to_bytes() for s in self._take()]

    def pending(self) -> int:
        """Samples held by wait() (zenoh's ring cannot be counted without taking them)."""
        return len(self._held)

    def fileno(self) -> int:
        raise TypeError("the zenoh sim link is not selectable: use wait()")

    def wait(self, timeout: float) -> bool:
        """Block until a sample is waiting or ``timeout`` s pass (give or take the watchdog's
        tick, or until the publisher's matching status changes); True when one is."""
        if self._held:
            return True
        sub = self._sub
        if sub is None:
            time.sleep(max(timeout, 0.0))
            return False
        s = self._try_sample()
        if s is not None:
            self._held.append(s)
            return True
        if timeout <= 0.0:
            return False
        if self._watchdog is None:
            self._stop.clear()
            self._watchdog = threading.Thread(target=self._watch, name="zenoh-sim-wait",
                                              daemon=True)
            self._watchdog.start()
        self._wait_no += 1
        n = self._wait_no
        self._armed = (n, time.monotonic() + timeout)
        try:
            while True:
                try:
                    s = sub.recv()  # GIL released until a sample (or a wake) comes
                except zenoh.ZError:
                    return False  # the subscriber or the session went away
                if not self._is_wake(s):
                    self._held.append(s)
                    return True
                if int.from_bytes(s.payload.to_bytes(), "little") == n:
                    return False  # this wait's own wake: timed out
        finally:
            self._armed = None


# --- role helpers -------------------------------------------------------------------------------


def _vehicle_sysid(options: ZenohOptions, sysid: int | None) -> int:
    if sysid is not None:
        return sysid
    return 1 if options.sysid is None else options.sysid


def vehicle_link(options: ZenohOptions, sysid: int | None = None) -> ZenohLink:
    """Autopilot side of the GCS link: publishes ``.../mavlink/out``, receives ``.../in``; with
    ``options.telemetry`` also the decoded JSON on ``.../telemetry/<MSG_NAME>``."""
    s = _vehicle_sysid(options, sysid)
    return ZenohLink(options, key_mavlink_out(s), key_mavlink_in(s), split_frames=True,
                     telemetry_sysid=s if options.telemetry else None, tag_heartbeats=True)


def gcs_link(options: ZenohOptions, sysid: int | None = None) -> GcsZenohLink:
    """Ground-station side: one vehicle (``sysid``) or all of them (None)."""
    return GcsZenohLink(options, options.sysid if sysid is None else sysid)


def sitl_sim_link(options: ZenohOptions, sysid: int | None = None) -> ZenohLink:
    """Simulator side of the sim link: publishes ``.../sim/sensor``, receives ``.../actuator``."""
    s = _vehicle_sysid(options, sysid)
    return SimZenohLink(options, key_sim_sensor(s), key_sim_actuator(s), split_frames=False,
                        congestion=zenoh.CongestionControl.BLOCK)


def autopilot_sim_link(options: ZenohOptions, sysid: int | None = None, *,
                       subscribe: bool = True) -> ZenohLink:
    """Autopilot side of the sim link: publishes ``.../sim/actuator``, receives ``.../sensor``.
    ``subscribe=False``: call ``declare_subscriber()`` later (once the simulator is there)."""
    s = _vehicle_sysid(options, sysid)
    return SimZenohLink(options, key_sim_actuator(s), key_sim_sensor(s), split_frames=False,
                        congestion=zenoh.CongestionControl.BLOCK, subscribe=subscribe)
