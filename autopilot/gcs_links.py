"""The autopilot's ground-station links: UDP sockets around ``autopilot.gcs.GcsSurface``.

PX4 SITL's port plan (``glmav.mav.links``): vehicle i binds UDP 18570 + i (ground stations) and
14580 + i (scripts, MAVSDK) on loopback (``--gcs-host`` to widen), sends telemetry to 14550 + i and
14540 + i, and answers whoever talks back. Telemetry is timed by the simulator's clock (lockstep:
a run at 10x real time streams at 10x the rate); while the sim link is silent or down, a 1 Hz
HEARTBEAT + SYS_STATUS and every event's STATUSTEXT keep going on the wall clock
(``GcsSurface.keepalive``) so ground stations still see the vehicle and learn why.
"""

from __future__ import annotations

from autopilot.gcs import GcsSurface
from autopilot.runtime import AutopilotCore
from autopilot.telemetry import Snapshot
from glmav.mav.links import (
    API_LOCAL_PORT,
    API_REMOTE_PORT,
    GCS_LOCAL_PORT,
    GCS_REMOTE_PORT,
    UdpLink,
)

TICK_S = 0.005  # telemetry scheduling granularity in simulated time (streams run <= 50 Hz)


class GcsLinks:
    """Moves bytes between the UDP links and the GcsSurface (no protocol logic here)."""

    def __init__(self, surface: GcsSurface, core: AutopilotCore, *, instance: int = 0,
                 bind_host: str = "127.0.0.1", remote_host: str = "127.0.0.1"):
        self.surface, self.core = surface, core
        i = instance
        self.links = [
            UdpLink(bind_host, GCS_LOCAL_PORT + i, (remote_host, GCS_REMOTE_PORT + i)),
            UdpLink(bind_host, API_LOCAL_PORT + i, (remote_host, API_REMOTE_PORT + i)),
        ]
        self._next_tick = 0.0
        self._wall_next = 0.0
        self._t_sim = 0.0

    def open(self) -> GcsLinks:
        for link in self.links:
            link.open()
        return self

    def close(self) -> None:
        for link in self.links:
            link.close()

    def fds(self) -> list:
        return [link.sock for link in self.links]

    def _broadcast(self, frames: list[bytes]) -> None:
        for b in frames:
            for link in self.links:
                link.send(b)

    def poll_wall(self, now: float) -> None:
        """Handle whatever the ground stations sent; answers go back to the sender. A sender
        becomes a telemetry peer only once it sent a well-formed (signed) message: garbage or
        unsigned datagrams must not divert the telemetry from the ground stations."""
        trusted = self.surface.trusted_sources
        for link in self.links:
            for data, addr in link.recv():
                for reply in self.surface.handle_bytes(data, self._t_sim, addr):
                    link.send_to(reply, addr)
                if addr not in trusted and addr in link.peers:
                    link.peers.remove(addr)

    def tick_sim(self, core: AutopilotCore) -> None:
        """After each sim step: telemetry due at the simulator's time."""
        if core.meas is None:
            return
        t = core.meas.t_s
        self._t_sim = t
        if t + 1e-9 < self._next_tick:
            return
        self._next_tick = t + TICK_S
        self._broadcast(self.surface.tick(t, Snapshot.from_core(core, t)))

    def tick_wall(self, now: float) -> None:
        """Sim link silent or down: pending events at once, HEARTBEAT + SYS_STATUS at 1 Hz of
        wall time ``now`` (simulated time stands still, so the streams pause)."""
        due = now >= self._wall_next
        if due:
            self._wall_next = now + 1.0
        frames = self.surface.keepalive(heartbeat=due)
        if frames:
            self._broadcast(frames)
