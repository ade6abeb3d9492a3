"""Arming: the pre-arm check and the armed state with its auto-disarm timer.

Armed idle on the ground (HOLD, motors stopped) for ``disarm_preflt_s`` disarms again (PX4
COM_DISARM_PRFLT; 0 = off). The FlightManager decides when to arm and disarm; this module keeps
the state and says when the idle time is up.
"""

from __future__ import annotations

import math

from glmav.signals import Measurement


def prearm_refusal(meas: Measurement | None, *, singular: bool, link_healthy: bool,
                   may_fly: bool) -> str:
    """Why the vehicle may not arm ("" if it may): a finite measurement, a regular controller,
    a healthy sim link, and on the ground (``may_fly``: or the airborne scenario)."""
    if meas is None:
        return "no measurement"
    if not all(math.isfinite(v) for v in (meas.t_s, *meas.p_ned_m, *meas.v_ned_m_s,
                                          *meas.eta_rad, *meas.omega_frd_rad_s)):
        return "measurement not finite"
    if singular:
        return "controller singular"
    if not link_healthy:
        return "sim link unhealthy"
    if not may_fly:
        return "not on the ground"
    return ""


class Arming:
    """Armed or not, and since when the armed vehicle idles on the ground."""

    def __init__(self, armed: bool = False) -> None:
        self.armed = armed
        # since when it idles (None: not idling; idle_expired with idle False leaves it None)
        self.idle_since: float | None = None

    def arm(self, t_s: float) -> None:
        self.armed = True
        self.idle_since = t_s

    def disarm(self) -> None:
        self.armed = False

    def idle_expired(self, t_s: float, idle: bool, timeout_s: float) -> bool:
        """Time the idling (``idle``: armed in HOLD on the ground); True once it lasted
        ``timeout_s`` (0 = never)."""
        if not idle:
            self.idle_since = None
        elif self.idle_since is None:
            self.idle_since = t_s
        elif timeout_s > 0.0 and t_s - self.idle_since >= timeout_s:
            return True
        return False
