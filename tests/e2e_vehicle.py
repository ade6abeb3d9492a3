"""A real vehicle on loopback (glmav-sitl + glmav-autopilot) driven by plain pymavlink.

``Vehicle`` starts both processes, listens where the autopilot sends script telemetry
(udpin:127.0.0.1:14540 + K) with ``source_system=255`` as a user's script would, and offers the
few waits the end-to-end tests need. Instances K are taken from 100..140 (ports 14540 + K,
14550 + K, 14580 + K, 18570 + K free) so parallel runs of other tests do not collide, and what
the script sends always goes to its own autopilot (not to whichever process sent last).
"""

from __future__ import annotations

import math
import threading
import time

from pymavlink import mavutil

from tests.procs import Proc, free_instance, free_port

M = mavutil.mavlink
HOME_ALT_M = 488.0  # scenarios/ground.toml
PX4_OFFBOARD = 6 << 16
_used: set[int] = set()
_lock = threading.Lock()


def pick_instance() -> int:
    with _lock:
        # 131..140 first: their ports (14540 + K ...) stay clear of the 30..90 instances of
        # tests/processes/test_gcs_cli_e2e.py, whose vehicles send to 14550 + K (up to 14640)
        k = free_instance([*range(131, 141), *range(100, 131)], _used)
        if k is None:
            raise RuntimeError("no free instance in 100..140")
        _used.add(k)
        return k


class Vehicle:
    """sitl + autopilot processes and a pymavlink connection (see module doc)."""

    def __init__(self, *, speed: float = 1.0, ap_args: tuple[str, ...] = (),
                 signing_key: bytes | None = None) -> None:
        self.k = pick_instance()
        self.sysid = 1 + self.k
        self.speed = speed
        self.sim_port = free_port()
        self.ap_addr = ("127.0.0.1", 14580 + self.k)  # the autopilot's script link
        self.ap_args = ap_args
        self.texts: list[tuple[float, str]] = []
        self.text_vt: list[tuple[float, str]] = []  # (vehicle time s, text)
        self.t_vehicle = 0.0  # the vehicle's boot time (s) in the latest state message
        self.last: dict[str, object] = {}
        self.stream: tuple[float, float, float] | None = None  # setpoint streamed while waiting
        self.stream_hz = 20.0
        self.last_sp_t = 0.0  # wall time of the last setpoint sent
        self.on_message = None  # callback(msg) for every message from the vehicle
        self.sim = self._start_sim()
        self.ap = Proc("autopilot.server", "--scenario", "ground", "--preset", "robust",
                       "--sim-port", str(self.sim_port), "--instance", str(self.k), *ap_args)
        self.mav = mavutil.mavlink_connection(f"udpin:127.0.0.1:{14540 + self.k}",
                                              source_system=255, source_component=190)
        # pymavlink starts a link in MAVLink 1 unless MAVLINK20 is set and switches at the first
        # MAVLink 2 frame by building a new parser - which forgets setup_signing(); switch now
        if self.mav.WIRE_PROTOCOL_VERSION != "2.0":
            self.mav.auto_mavlink_version(b"\xfd")
        if signing_key is not None:
            self.mav.setup_signing(signing_key, sign_outgoing=True)

    def _start_sim(self) -> Proc:
        return Proc("sitl.server", "--scenario", "ground", "--speed", str(self.speed),
                    "--port", str(self.sim_port))

    def restart_sim(self) -> None:
        self.sim = self._start_sim()

    def close(self) -> None:
        for p in (self.ap, self.sim):
            p.terminate()
        self.mav.close()
        with _lock:
            _used.discard(self.k)

    # --- receiving ---------------------------------------------------------------------------
    def _note(self, msg) -> None:
        kind = msg.get_type()
        if msg.get_srcSystem() != self.sysid:
            return
        self.last[kind] = msg
        if kind in ("LOCAL_POSITION_NED", "ATTITUDE"):
            self.t_vehicle = msg.time_boot_ms * 1e-3
        elif kind == "STATUSTEXT":
            self.texts.append((time.monotonic(), msg.text))
            self.text_vt.append((self.t_vehicle, msg.text))
        if self.on_message is not None:
            self.on_message(msg)

    def _pump(self) -> float:
        """Send the streamed setpoint when due; the time until the next one (or inf)."""
        if self.stream is None:
            return math.inf
        now = time.monotonic()
        period = 1.0 / self.stream_hz
        if now - self.last_sp_t >= period:
            self.setpoint(*self.stream)
            self.last_sp_t = now
        return self.last_sp_t + period - now

    def recv(self, timeout: float = 0.05):
        """One message (or None after ``timeout``), streaming the setpoint meanwhile."""
        end = time.monotonic() + timeout
        while True:
            wait = min(self._pump(), end - time.monotonic())
            msg = self.mav.recv_match(blocking=wait > 0, timeout=max(wait, 0.0))
            self.mav.clients.intersection_update({self.ap_addr})  # send to our vehicle only
            if msg is not None:
                self._note(msg)
                return msg
            if time.monotonic() >= end:
                return None

    def logs(self) -> str:
        return "\n--- autopilot:\n" + self.ap.text() + "\n--- sitl:\n" + self.sim.text()

    def wait(self, kind: str | tuple[str, ...], pred=None, timeout: float = 5.0):
        """The first message of ``kind`` from the vehicle satisfying ``pred``, or None."""
        kinds = (kind,) if isinstance(kind, str) else kind
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            msg = self.recv(min(0.05, max(end - time.monotonic(), 0.001)))
            if msg is not None and msg.get_srcSystem() == self.sysid \
                    and msg.get_type() in kinds and (pred is None or pred(msg)):
                return msg
        return None

    def wait_text(self, fragment: str, timeout: float = 5.0, since: float = 0.0):
        """Arrival time of a STATUSTEXT containing ``fragment`` (received after ``since``)."""
        end = time.monotonic() + timeout
        while True:
            for t, text in self.texts:
                if t >= since and fragment in text:
                    return t
            if time.monotonic() > end:
                return None
            self.recv(0.05)

    def drain(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.recv(0.02)

    def settle(self, sim_seconds: float, wall_timeout: float = 60.0) -> bool:
        """Receive (and stream) until the vehicle's clock advanced ``sim_seconds``: waits that
        stay right when a loaded machine runs the simulation slower than asked."""
        self.wait(("LOCAL_POSITION_NED", "ATTITUDE"), timeout=5.0)
        t0 = self.t_vehicle
        end = time.monotonic() + wall_timeout
        while self.t_vehicle - t0 < sim_seconds:
            if time.monotonic() > end:
                return False
            self.recv(0.02)
        return True

    def text_time(self, fragment: str) -> float | None:
        """Vehicle time of the first STATUSTEXT containing ``fragment`` (None if none yet)."""
        return next((t for t, text in self.text_vt if fragment in text), None)

    # --- sending -----------------------------------------------------------------------------
    def command(self, cmd: int, *params: float, timeout: float = 3.0):
        """COMMAND_LONG; the matching COMMAND_ACK (or None)."""
        p = list(params) + [0.0] * (7 - len(params))
        self.mav.mav.command_long_send(self.sysid, 1, cmd, 0, *p)
        return self.wait("COMMAND_ACK", lambda m: m.command == cmd, timeout)

    def heartbeat(self, timeout: float = 5.0):
        return self.wait("HEARTBEAT", timeout=timeout)

    def ready(self, timeout: float = 20.0):
        """The first HEARTBEAT past MAV_STATE_BOOT (the autopilot beats while it waits for the
        simulator, and only a measurement makes it STANDBY)."""
        return self.wait("HEARTBEAT", lambda m: m.system_status != M.MAV_STATE_BOOT, timeout)

    def armed(self, timeout: float = 2.0) -> bool:
        hb = self.heartbeat(timeout)
        return bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

    def position(self, timeout: float = 2.0) -> tuple[float, float, float]:
        m = self.wait("LOCAL_POSITION_NED", timeout=timeout)
        return (m.x, m.y, m.z)

    def setpoint(self, x: float, y: float, z: float, yaw: float = 0.0) -> None:
        mask = (M.POSITION_TARGET_TYPEMASK_VX_IGNORE | M.POSITION_TARGET_TYPEMASK_VY_IGNORE
                | M.POSITION_TARGET_TYPEMASK_VZ_IGNORE | M.POSITION_TARGET_TYPEMASK_AX_IGNORE
                | M.POSITION_TARGET_TYPEMASK_AY_IGNORE | M.POSITION_TARGET_TYPEMASK_AZ_IGNORE
                | M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
        self.mav.mav.set_position_target_local_ned_send(
            0, self.sysid, 1, M.MAV_FRAME_LOCAL_NED, mask, x, y, z, 0, 0, 0, 0, 0, 0, yaw, 0)

    def set_param(self, name: str, value: float, timeout: float = 3.0):
        self.mav.mav.param_set_send(self.sysid, 1, name.encode(), value,
                                    M.MAV_PARAM_TYPE_REAL32)
        return self.wait("PARAM_VALUE", lambda m: m.param_id == name, timeout)

    def takeoff(self, alt_m: float):
        return self.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan,
                            HOME_ALT_M + alt_m)

    def climb_to(self, alt_m: float, timeout: float) -> bool:
        """Arm, take off to ``alt_m`` and wait until z is within 10 cm of -alt_m."""
        ack = self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED, ack
        ack = self.takeoff(alt_m)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED, ack
        m = self.wait("LOCAL_POSITION_NED", lambda m: abs(m.z + alt_m) < 0.1, timeout)
        return m is not None
