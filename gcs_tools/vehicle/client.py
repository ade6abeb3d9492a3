"""A small synchronous vehicle client for the ``glmav-gcs`` vehicle commands.

``connect(spec, timeout)`` opens a link (:func:`glmav.mav.connection.open_link`) and waits for a
vehicle HEARTBEAT (:class:`NoVehicle` otherwise). The client speaks MAVLink 2 with pymavlink's
``common`` dialect as system 255, component 190 (a ground station), sends a GCS HEARTBEAT at
1 Hz and any other periodic message registered with :meth:`VehicleClient.every` from inside every
wait, so that an offboard setpoint stream keeps going while a command waits for its ACK.

Everything waits through :meth:`VehicleClient.pump`; every decoded message of the vehicle is kept
(the last 64 per type, numbered) so an answer that arrived together with another one is not lost.
STATUSTEXTs are logged in ``statustexts``, MISSION_ITEM_REACHED in ``reached`` (each keeps its
last ``KEEP_LOG`` entries but counts them all: :class:`TailLog`), so a client that runs for days
keeps flat memory.

Protocols (the client's side, timeouts are wall seconds):

- commands: COMMAND_LONG, re-sent with an incremented ``confirmation`` when no COMMAND_ACK arrives
  within ``timeout`` (``retries`` times, as QGC does); IN_PROGRESS extends the wait.
- parameters: PARAM_REQUEST_LIST, then PARAM_REQUEST_READ of each missing index; PARAM_SET is
  answered by PARAM_VALUE: a refused set is detected because the echoed value differs from the
  float32 of the requested one.
- missions: MISSION_COUNT -> MISSION_REQUEST_INT / MISSION_REQUEST (answered with MISSION_ITEM_INT)
  -> MISSION_ACK; MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_REQUEST_INT(seq) -> items ->
  MISSION_ACK; MISSION_CLEAR_ALL -> MISSION_ACK.

The pure pieces (mode names, message building, result names) are in ``gcs_tools.vehicle.messages``.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Iterable

from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.vehicle.messages import (
    GCS_COMPONENT,
    GCS_SYSTEM,
    StatusTextAssembler,
    addressed_to_gcs,
    command_long,
    command_name,
    f32_text,
    float32,
    gcs_heartbeat,
    is_vehicle_heartbeat,
    mission_result_name,
    mode_name,
    param_id_bytes,
    result_name,
    set_mode_params,
)
from glmav.mav.connection import open_link

M = mavlink
DEFAULT_CONNECT = "udpin:127.0.0.1:14540"
KEEP_PER_TYPE = 64
KEEP_LOG = 1000


class TailLog:
    """An append-only log that keeps its last ``keep`` entries and numbers all of them:
    ``len(log)`` counts every entry ever appended, ``log[n0:]`` gives the kept ones from the
    absolute position ``n0`` (what was appended since ``len`` returned n0), ``log[-1]`` the last."""

    def __init__(self, keep: int = KEEP_LOG) -> None:
        self._items: deque = deque(maxlen=keep)
        self._count = 0

    def append(self, item) -> None:
        self._items.append(item)
        self._count += 1

    def __len__(self) -> int:
        return self._count

    def __iter__(self):
        return iter(self._items)

    def __reversed__(self):
        return reversed(self._items)

    def __getitem__(self, key):
        first = self._count - len(self._items)  # absolute position of the oldest kept entry
        if isinstance(key, slice):
            if key.step not in (None, 1) or key.stop is not None:
                raise ValueError("TailLog supports log[n0:] only")
            start = key.start or 0
            if start < 0:
                start += self._count
            return list(self._items)[max(0, start - first):]
        if key < 0:
            key += self._count
        if not first <= key < self._count:
            raise IndexError(f"TailLog: entry {key} is not kept (kept {first}..{self._count})")
        return self._items[key - first]


class ClientError(RuntimeError):
    """A runtime failure talking to the vehicle (exit code 1)."""


class NoVehicle(ClientError):
    def __init__(self, spec: str, timeout_s: float) -> None:
        super().__init__(f"no heartbeat on {spec} within {timeout_s:g} s")


class CommandRefused(ClientError):
    pass


class MissionError(ClientError):
    pass


class ParamError(ClientError):
    pass


# --- the client --------------------------------------------------------------------------------


class VehicleClient:
    """One vehicle over one link (see module doc). ``clock`` is a wall clock (monotonic)."""

    def __init__(self, link, spec: str = "", *, target_system: int | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.link, self.spec, self.clock = link, spec, clock
        self.target_system = target_system
        self.target: tuple[int, int] = (target_system or 0, 0)
        self.mav = M.MAVLink(None, srcSystem=GCS_SYSTEM, srcComponent=GCS_COMPONENT)
        self.parser = M.MAVLink(None)
        self.parser.robust_parsing = True
        self.heartbeat = None
        self.statustexts = TailLog()  # (severity, text)
        self.reached = TailLog()  # MISSION_ITEM_REACHED seq
        self.on_statustext: Callable[[int, str], None] | None = None
        self._kept: dict[str, deque] = {}
        # callbacks that see every message as it is decoded (a burst longer than KEEP_PER_TYPE,
        # such as a parameter list, is not lost to the per-type window)
        self._listeners: list[Callable] = []
        self.bad_data = 0
        self._n = 0
        self._periodic: dict[int, list] = {}
        self._next_id = 0
        self._home = None
        self._texts = StatusTextAssembler()
        self.every(1.0, lambda: self.send(gcs_heartbeat()))

    # --- plumbing ----------------------------------------------------------------------------
    def close(self) -> None:
        self.link.close()

    def send(self, msg) -> None:
        self.link.send(msg.pack(self.mav))

    def every(self, period_s: float, fn: Callable[[], None]) -> int:
        """Call ``fn`` now and then every ``period_s`` from inside the waits; returns a handle."""
        self._next_id += 1
        self._periodic[self._next_id] = [period_s, self.clock(), fn]
        return self._next_id

    def cancel(self, handle: int) -> None:
        self._periodic.pop(handle, None)

    def _run_periodic(self) -> float:
        """Run what is due; the time until the next one is due."""
        now = self.clock()
        soonest = math.inf
        for entry in list(self._periodic.values()):
            period, due, fn = entry
            if now >= due:
                fn()
                entry[1] = due + period if now - due < period else now + period
            soonest = min(soonest, entry[1] - now)
        return max(soonest, 0.0)

    def mark(self) -> int:
        """The number of the last message received; waits ``after`` it see only newer ones."""
        return self._n

    def _take(self, msg) -> None:
        kind = msg.get_type()
        if kind in ("BAD_DATA", "UNKNOWN"):
            self.bad_data += 1
            return
        if self.target_system is not None and msg.get_srcSystem() != self.target_system:
            return
        if not addressed_to_gcs(msg):
            return
        if kind == "HEARTBEAT":
            if not is_vehicle_heartbeat(msg, self.target_system):
                return
            if self.heartbeat is None or msg.get_srcSystem() == self.target[0]:
                self.heartbeat = msg
        self._n += 1
        q = self._kept.get(kind)
        if q is None:
            q = self._kept[kind] = deque(maxlen=KEEP_PER_TYPE)
        q.append((self._n, msg))
        for listen in self._listeners:
            listen(msg)
        if kind == "STATUSTEXT":
            text = self._texts.add(msg)
            if text is not None:
                self.statustexts.append((msg.severity, text))
                if self.on_statustext is not None:
                    self.on_statustext(msg.severity, text)
        elif kind == "MISSION_ITEM_REACHED":
            self.reached.append(msg.seq)

    def pump(self, timeout: float) -> None:
        """Wait up to ``timeout`` for data (running the periodic senders), decode what came."""
        end = self.clock() + max(timeout, 0.0)
        while True:
            wait = min(self._run_periodic(), max(end - self.clock(), 0.0))
            if self.link.wait(wait):
                data = self.link.recv()
                if data:
                    try:
                        msgs = self.parser.parse_buffer(data) or []
                    except M.MAVError:  # garbage on the link: drop it, keep listening
                        self.bad_data += 1
                        msgs = []
                    for msg in msgs:
                        self._take(msg)
                    return
            if self.clock() >= end:
                return

    def _find(self, kinds: tuple[str, ...], predicate, after: int):
        best = None
        for kind in kinds:
            for n, msg in self._kept.get(kind, ()):
                if n > after and (predicate is None or predicate(msg)):
                    if best is None or n < best[0]:
                        best = (n, msg)
                    break
        return best

    def wait_for(self, kinds, predicate=None, timeout: float = 1.0, after: int | None = None):
        """(number, message) of the first message of ``kinds`` (a type or a tuple) received
        after ``after`` (default: now) that satisfies ``predicate``; (None, None) on timeout."""
        kinds = (kinds,) if isinstance(kinds, str) else tuple(kinds)
        after = self._n if after is None else after
        end = self.clock() + timeout
        while True:
            found = self._find(kinds, predicate, after)
            if found is not None:
                return found
            left = end - self.clock()
            if left <= 0:
                return None, None
            self.pump(left)

    def wait_message(self, kind, predicate=None, timeout: float = 1.0):
        """The next message of ``kind`` (type name or tuple) satisfying ``predicate``, or None."""
        return self.wait_for(kind, predicate, timeout)[1]

    def latest(self, kind: str):
        q = self._kept.get(kind)
        return q[-1][1] if q else None

    def wait_heartbeat(self, timeout: float):
        _, hb = self.wait_for("HEARTBEAT", timeout=timeout, after=0)
        if hb is None:
            raise NoVehicle(self.spec, timeout)
        if self.target_system is None:
            self.target_system = hb.get_srcSystem()
        self.target = (hb.get_srcSystem(), hb.get_srcComponent())
        self.heartbeat = hb
        return hb

    # --- state -------------------------------------------------------------------------------
    @property
    def armed(self) -> bool:
        hb = self.heartbeat
        return bool(hb is not None and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def mode(self) -> str:
        return "UNKNOWN" if self.heartbeat is None else mode_name(self.heartbeat.custom_mode)

    def last_statustext(self, min_severity: int = M.MAV_SEVERITY_WARNING) -> str:
        """The last STATUSTEXT at least as severe as ``min_severity`` ('' if none)."""
        for sev, text in reversed(self.statustexts):
            if sev <= min_severity:
                return text
        return ""

    # --- commands ----------------------------------------------------------------------------
    def command(self, cmd: int, params: Iterable[float] = (), timeout: float = 1.0,
                retries: int = 3) -> int:
        """Send COMMAND_LONG, return the MAV_RESULT of its COMMAND_ACK (see module doc)."""
        params = tuple(params)
        for attempt in range(retries + 1):
            mark = self.mark()
            self.send(command_long(self.target, cmd, params, attempt))
            end = self.clock() + timeout
            while True:
                n, ack = self.wait_for("COMMAND_ACK", lambda m: m.command == cmd,
                                       max(end - self.clock(), 0.0), after=mark)
                if ack is None:
                    break
                mark = n
                if ack.result != M.MAV_RESULT_IN_PROGRESS:
                    return int(ack.result)
                end = self.clock() + timeout
        raise ClientError(f"no COMMAND_ACK for {command_name(cmd)} after {retries + 1} tries")

    def require(self, cmd: int, params: Iterable[float] = (), what: str = "",
                timeout: float = 1.0, retries: int = 3) -> None:
        """:meth:`command`, raising CommandRefused (with the vehicle's reason) unless ACCEPTED."""
        n0 = len(self.statustexts)
        result = self.command(cmd, params, timeout, retries)
        if result == M.MAV_RESULT_ACCEPTED:
            return
        self.pump(0.05)  # the reason follows the ACK
        reasons = [t for s, t in self.statustexts[n0:] if s <= M.MAV_SEVERITY_WARNING]
        why = f" ({reasons[-1]})" if reasons else ""
        raise CommandRefused(f"{what or command_name(cmd)} refused: {result_name(result)}{why}")

    def set_mode(self, name: str, timeout: float = 1.0) -> None:
        self.require(M.MAV_CMD_DO_SET_MODE, set_mode_params(name), f"mode {name.upper()}",
                     timeout)

    def arm(self, force: bool = False, timeout: float = 1.0) -> None:
        self.require(M.MAV_CMD_COMPONENT_ARM_DISARM, (1, 21196 if force else 0), "arm", timeout)

    def disarm(self, force: bool = False, timeout: float = 1.0) -> None:
        self.require(M.MAV_CMD_COMPONENT_ARM_DISARM, (0, 21196 if force else 0), "disarm",
                     timeout)

    def takeoff(self, alt_m: float, timeout: float = 1.0) -> None:
        """NAV_TAKEOFF to ``alt_m`` above home (param7 is AMSL: home altitude + alt_m)."""
        home_alt = self.home(timeout)[2]
        nan = math.nan
        self.require(M.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, nan, nan, nan, home_alt + alt_m),
                     "takeoff", timeout)

    def land(self, timeout: float = 1.0) -> None:
        self.require(M.MAV_CMD_NAV_LAND, (0, 0, 0, math.nan, math.nan, math.nan, math.nan),
                     "land", timeout)

    def home(self, timeout: float = 1.0) -> tuple[float, float, float]:
        """HOME_POSITION (lat rad, lon rad, alt m AMSL), requested once and cached."""
        if self._home is None:
            mark = self.mark()
            self.require(M.MAV_CMD_REQUEST_MESSAGE, (M.MAVLINK_MSG_ID_HOME_POSITION,),
                         "request HOME_POSITION", timeout)
            _, hp = self.wait_for("HOME_POSITION", timeout=timeout, after=mark)
            if hp is None:
                raise ClientError(f"no HOME_POSITION within {timeout:g} s")
            self._home = (math.radians(hp.latitude * 1e-7), math.radians(hp.longitude * 1e-7),
                          hp.altitude * 1e-3)
        return self._home

    # --- parameters --------------------------------------------------------------------------
    def params(self, timeout: float = 5.0, retries: int = 3) -> dict[str, float]:
        """Every parameter, in index order (PARAM_REQUEST_LIST + re-requests of missing ones).

        Every PARAM_VALUE is collected as it is decoded, so a list longer than the per-type
        window (PX4 sends about a thousand) arriving in one burst loses nothing."""
        got: dict[int, tuple[str, float]] = {}
        seen = [None, 0]  # param_count, messages collected since the last round

        def collect(msg) -> None:
            if msg.get_type() != "PARAM_VALUE":
                return
            seen[0] = msg.param_count
            seen[1] += 1
            if 0 <= msg.param_index < msg.param_count:
                got[msg.param_index] = (msg.param_id, float(msg.param_value))

        self._listeners.append(collect)
        try:
            self.send(M.MAVLink_param_request_list_message(*self.target))
            end = self.clock() + timeout
            rounds = 0
            while seen[0] is None or len(got) < seen[0]:
                before = seen[1]  # wait until half a second passes without a PARAM_VALUE
                quiet_until = self.clock() + min(0.5, max(end - self.clock(), 0.0))
                while seen[1] == before and self.clock() < quiet_until:
                    self.pump(quiet_until - self.clock())
                if seen[1] > before:
                    continue
                count = seen[0]
                if self.clock() >= end or rounds >= retries:
                    have = "nothing" if count is None else f"{len(got)} of {count}"
                    raise ParamError(f"parameter list incomplete after {timeout:g} s ({have})")
                rounds += 1
                if count is None:
                    self.send(M.MAVLink_param_request_list_message(*self.target))
                else:
                    for idx in range(count):
                        if idx not in got:
                            self.send(M.MAVLink_param_request_read_message(*self.target, b"",
                                                                           idx))
        finally:
            self._listeners.remove(collect)
        return {name: value for _, (name, value) in sorted(got.items())}

    def param_get(self, name: str, timeout: float = 1.0, retries: int = 3) -> float:
        pid = param_id_bytes(name)
        key = pid.decode()
        for _ in range(retries + 1):
            mark = self.mark()
            self.send(M.MAVLink_param_request_read_message(*self.target, pid, -1))
            _, pv = self.wait_for("PARAM_VALUE", lambda m: m.param_id == key, timeout, mark)
            if pv is not None:
                return float(pv.param_value)
        raise ParamError(f"no PARAM_VALUE for {key}" + self._reason_suffix())

    def param_set(self, name: str, value: float, timeout: float = 1.0,
                  retries: int = 3) -> float:
        """Set ``name``; the value the vehicle reports. ParamError if refused or unanswered."""
        pid = param_id_bytes(name)
        key = pid.decode()
        want = float32(float(value))
        if not math.isfinite(want):
            raise ValueError(f"{key}: value {value!r} is not a finite REAL32")
        n0 = len(self.statustexts)
        for _ in range(retries + 1):
            mark = self.mark()
            self.send(M.MAVLink_param_set_message(*self.target, pid, want,
                                                  M.MAV_PARAM_TYPE_REAL32))
            _, pv = self.wait_for("PARAM_VALUE", lambda m: m.param_id == key, timeout, mark)
            if pv is None:
                continue
            got = float(pv.param_value)
            if got != want:
                self.pump(0.05)
                why = [t for s, t in self.statustexts[n0:] if s <= M.MAV_SEVERITY_WARNING]
                raise ParamError(f"{key} = {value:g} refused, vehicle kept {f32_text(got)}"
                                 + (f" ({why[-1]})" if why else ""))
            return got
        raise ParamError(f"no PARAM_VALUE for {key}" + self._reason_suffix())

    def _reason_suffix(self) -> str:
        text = self.last_statustext()
        return f" (vehicle: {text})" if text else ""

    # --- missions ----------------------------------------------------------------------------
    def _mission_reply(self, kinds, predicate, timeout, after, mission_type=0):
        def pred(m):
            return getattr(m, "mission_type", 0) == mission_type and \
                (predicate is None or predicate(m))
        return self.wait_for(kinds, pred, timeout, after)

    def mission_upload(self, items: list, timeout: float = 5.0, retries: int = 5,
                       step_timeout: float = 1.0, mission_type: int = 0) -> None:
        """Upload MISSION_ITEM_INT messages (any target; re-addressed here) of ``mission_type``
        (0 mission, 1 fence, 2 rally). MissionError unless the vehicle answers MISSION_ACK
        ACCEPTED."""
        n = len(items)
        mark = self.mark()
        count_msg = M.MAVLink_mission_count_message(*self.target, n, mission_type)
        self.send(count_msg)
        end = self.clock() + timeout
        sent: set[int] = set()
        misses = 0
        while True:
            left = end - self.clock()
            if left <= 0:
                raise MissionError(f"mission upload timed out after {timeout:g} s "
                                   f"({len(sent)} of {n} items requested)")
            k, msg = self._mission_reply(("MISSION_REQUEST_INT", "MISSION_REQUEST",
                                          "MISSION_ACK"), None, min(step_timeout, left), mark,
                                         mission_type)
            if msg is None:
                misses += 1
                if misses > retries:
                    raise MissionError(f"mission upload: no answer after {retries + 1} tries")
                if not sent:
                    self.send(count_msg)
                continue
            mark, misses = k, 0
            if msg.get_type() == "MISSION_ACK":
                if msg.type != M.MAV_MISSION_ACCEPTED:
                    self.pump(0.05)
                    raise MissionError(f"vehicle refused the mission: "
                                       f"{mission_result_name(msg.type)}{self._reason_suffix()}")
                if len(sent) < n:
                    raise MissionError(f"vehicle accepted after {len(sent)} of {n} items")
                return
            if not 0 <= msg.seq < n:
                raise MissionError(f"vehicle requested item {msg.seq} of {n}")
            it = items[msg.seq]
            it.target_system, it.target_component = self.target
            self.send(it)
            sent.add(msg.seq)

    def mission_download(self, timeout: float = 5.0, retries: int = 5,
                         step_timeout: float = 1.0, mission_type: int = 0) -> list:
        """The vehicle's list of ``mission_type`` as MISSION_ITEM_INT messages, seq 0..N-1."""
        end = self.clock() + timeout

        def ask(msg, kinds, predicate, what):
            for _ in range(retries + 1):
                mark = self.mark()
                self.send(msg)
                left = end - self.clock()
                if left <= 0:
                    break
                _, got = self._mission_reply(kinds, predicate, min(step_timeout, left), mark,
                                             mission_type)
                if got is not None:
                    if got.get_type() == "MISSION_ACK":
                        raise MissionError(f"download refused at {what}: "
                                           f"{mission_result_name(got.type)}")
                    return got
            raise MissionError(f"mission download: no {what} after {retries + 1} tries")

        cnt = ask(M.MAVLink_mission_request_list_message(*self.target, mission_type),
                  ("MISSION_COUNT",), None, "MISSION_COUNT")
        items = []
        for seq in range(cnt.count):
            items.append(ask(M.MAVLink_mission_request_int_message(*self.target, seq,
                                                                   mission_type),
                             ("MISSION_ITEM_INT", "MISSION_ACK"),
                             lambda m, s=seq: m.get_type() == "MISSION_ACK" or m.seq == s,
                             f"item {seq}"))
        self.send(M.MAVLink_mission_ack_message(*self.target, M.MAV_MISSION_ACCEPTED,
                                                mission_type))
        return items

    def mission_clear(self, timeout: float = 1.0, retries: int = 3) -> None:
        for _ in range(retries + 1):
            mark = self.mark()
            self.send(M.MAVLink_mission_clear_all_message(*self.target, 0))
            _, ack = self._mission_reply("MISSION_ACK", None, timeout, mark)
            if ack is not None:
                if ack.type != M.MAV_MISSION_ACCEPTED:
                    raise MissionError(f"clear refused: {mission_result_name(ack.type)}")
                return
        raise MissionError(f"no MISSION_ACK for MISSION_CLEAR_ALL after {retries + 1} tries")


def connect(spec: str, timeout: float, *, target_system: int | None = None) -> VehicleClient:
    """Open ``spec`` and wait up to ``timeout`` s for a vehicle HEARTBEAT (NoVehicle if none).
    ValueError for a bad connection string; OSError if the link cannot be opened."""
    link = open_link(spec, role="gcs")
    client = VehicleClient(link, spec, target_system=target_system)
    try:
        client.wait_heartbeat(timeout)
    except BaseException:
        client.close()
        raise
    return client
