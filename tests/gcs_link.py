"""The ground-station client against the autopilot's real GcsSurface in memory (shared by the
gcs_tools tests; fixtures in tests/conftest.py): an in-memory link on a fake clock that can lose
messages, and a plant behind it that flies (position = reference, clamped at the ground).
No sockets, no processes, deterministic."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from autopilot.mavlink.telemetry import Snapshot
from gcs_tools.vehicle import client as gc
from glmav.signals import ActuatorCommand
from tests.gcs_surface import make, meas, step

M = mavlink
DT = 0.02  # s: the plant's step


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


class SurfaceLink:
    """The client's link to an in-process GcsSurface. Time advances only in wait(); the
    surface ticks (heartbeats, mission retries) on that clock. ``drop(pred)`` loses matching
    messages in either direction, once each."""

    def __init__(self, surface, clock: FakeClock, *, heartbeat=True):
        self.s, self.clock = surface, clock
        self.queue: list[bytes] = []
        self.sent: list = []
        self.drops: list = []
        self.heartbeat = heartbeat
        self._next_hb = 0.0
        self._parser = M.MAVLink(None)
        self._out_parser = M.MAVLink(None)

    def drop(self, pred):
        self.drops.append(pred)

    def _dropped(self, msg) -> bool:
        for k, pred in enumerate(self.drops):
            if pred(msg):
                del self.drops[k]
                return True
        return False

    def send(self, data: bytes) -> None:
        for msg in self._parser.parse_buffer(data) or []:
            self.sent.append(msg)
            if self._dropped(msg):
                continue
            self._deliver(self.s.handle(msg, self.clock.t, "gcs"))

    def _deliver(self, frames):
        for f in frames:
            msgs = self._out_parser.parse_buffer(f) or []
            if not any(self._dropped(m) for m in msgs):
                self.queue.append(f)

    def recv(self) -> bytes:
        out, self.queue = b"".join(self.queue), []
        return out

    def wait(self, timeout: float) -> bool:
        if not self.queue:
            self.clock.t += max(timeout, 1e-3)
            if self.heartbeat and self.clock.t >= self._next_hb:
                self._next_hb = self.clock.t + 1.0
                self._deliver([self.s.pack(self.s.heartbeat())])
            self._deliver(self.s.mission.tick(self.clock.t))
        return bool(self.queue)

    def close(self) -> None:
        pass


def surface_client(heartbeat=True):
    """(client, link, surface, flight manager): a VehicleClient on a SurfaceLink."""
    surface, fm = make()
    clock = FakeClock()
    link = SurfaceLink(surface, clock, heartbeat=heartbeat)
    c = gc.VehicleClient(link, "fake:", clock=clock)
    return c, link, surface, fm



class PlantLink(SurfaceLink):
    """SurfaceLink whose vehicle flies: while the client waits, the flight manager is stepped
    with a measurement equal to its last reference (on the ground: z = 0, at rest)."""

    def __init__(self, surface, fm, clock, hook=None):
        super().__init__(surface, clock, heartbeat=False)
        self.fm, self.hook = fm, hook
        self.p, self.v, self.t_sim = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0
        self.path: list[tuple[float, tuple]] = []

    def wait(self, timeout: float) -> bool:
        if self.queue:
            return True
        target = self.clock.t + max(timeout, 1e-3)
        while self.t_sim + DT <= target + 1e-12 and not self.queue:
            self.t_sim += DT
            self.clock.t = self.t_sim
            m = meas(self.t_sim, self.p, self.v)
            ref = step(self.fm, m)
            if ref is None:
                self.v = (0.0, 0.0, 0.0)
            else:
                p, v = ref.p[0], ref.p[1]
                self.p, self.v = ((p[0], p[1], 0.0), (0.0, 0.0, 0.0)) if p[2] >= 0 else (p, v)
            self.path.append((self.t_sim, self.p))
            snap = Snapshot(self.t_sim, m, ref, None, ActuatorCommand(0, 0, 0, 0),
                            self.fm.armed(), self.fm.mode, int(self.fm.landed))
            self._deliver(self.s.tick(self.t_sim, snap))
            if self.hook is not None:
                self.hook(self)
        self.clock.t = max(self.clock.t, target) if not self.queue else self.clock.t
        return bool(self.queue)


def plant_client(hook=None):
    """(client, link, flight manager): a VehicleClient on a flying PlantLink, heartbeat heard."""
    surface, fm = make()
    clock = FakeClock()
    link = PlantLink(surface, fm, clock, hook)
    c = gc.VehicleClient(link, "plant:", clock=clock)
    c.wait_heartbeat(3.0)
    return c, link, fm
