"""What the commander tells the ground station: one :class:`Event` per transition.

The MAVLink layer (autopilot.mavlink.surface) drains them from the FlightManager and sends each as
STATUSTEXT(severity, text), and a ``reached_seq`` as MISSION_ITEM_REACHED.
"""

from __future__ import annotations

from typing import NamedTuple

# MAV_SEVERITY values
EMERGENCY, CRITICAL, WARNING, NOTICE, INFO = 0, 2, 4, 5, 6
TEXT_MAX = 50  # STATUSTEXT.text is 50 characters


class Event(NamedTuple):
    """A transition for the GCS: STATUSTEXT(severity, text); reached_seq -> MISSION_ITEM_REACHED."""

    t_s: float
    severity: int
    text: str
    reached_seq: int | None = None


def event(t_s: float, severity: int, text: str, reached_seq: int | None = None) -> Event:
    """An Event with its text cut to what STATUSTEXT carries."""
    return Event(float(t_s), severity, text[:TEXT_MAX], reached_seq)
