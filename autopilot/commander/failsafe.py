"""The link failsafes' state: the OFFBOARD setpoint stream, the GCS heartbeat, the sim link, and
the delayed landing that follows a hold.

Each object only keeps its state and answers "lost?"; the FlightManager (autopilot.commander.modes)
takes the action: offboard stream older than ``offboard_loss_s`` in OFFBOARD -> HOLD, then LAND
after ``offboard_land_s``; GCS heartbeat lost for ``gcs_timeout_s`` (0 = off; armed in the air
only, after a first heartbeat) -> HOLD, then LAND after ``gcs_land_after_s``; sim link lost while
armed in the air -> LAND.
"""

from __future__ import annotations

from autopilot.navigator.glide import Setpoint


class OffboardStream:
    """The last OFFBOARD setpoint; the stream is fresh while it is younger than ``loss_s``."""

    def __init__(self) -> None:
        self.setpoint: Setpoint | None = None

    def feed(self, setpoint: Setpoint) -> None:
        self.setpoint = setpoint

    def fresh(self, t_s: float, loss_s: float) -> bool:
        return self.setpoint is not None and t_s - self.setpoint.t_s <= loss_s


class GcsLoss:
    """GCS heartbeat loss: trips once when the heartbeat is older than the timeout."""

    def __init__(self) -> None:
        self.last_heartbeat_s: float | None = None
        self.lost = False

    def heartbeat(self, t_s: float) -> None:
        self.last_heartbeat_s = float(t_s)

    def trips(self, t_s: float, timeout_s: float, *, on_ground: bool, landing: bool) -> bool:
        """True at the step the heartbeat is lost (timeout 0 = off; never on the ground, before
        a first heartbeat, or while landing already)."""
        if timeout_s <= 0.0 or self.last_heartbeat_s is None or on_ground:
            return False
        lost = t_s - self.last_heartbeat_s > timeout_s
        trip = lost and not self.lost and not landing
        self.lost = lost
        return trip


class SimLink:
    """The sim link's health as the server reports it."""

    def __init__(self) -> None:
        self.healthy = True

    def report(self, healthy: bool) -> str:
        """"lost", "restored" or "" (no change)."""
        was, self.healthy = self.healthy, bool(healthy)
        if was and not self.healthy:
            return "lost"
        if self.healthy and not was:
            return "restored"
        return ""


class LandTimer:
    """The LAND that follows a failsafe hold, unless the user takes over first."""

    def __init__(self) -> None:
        self.deadline_s: float | None = None

    def start(self, t_s: float, after_s: float) -> None:
        self.deadline_s = t_s + after_s

    def cancel(self) -> None:
        self.deadline_s = None

    def due(self, t_s: float) -> bool:
        """True once, when the deadline has passed."""
        if self.deadline_s is None or t_s < self.deadline_s:
            return False
        self.deadline_s = None
        return True
