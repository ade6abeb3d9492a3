"""The reference of the prefilter modes: HOLD, TAKEOFF, LAND, OFFBOARD (and a mission's brake and
descent) fly through a :class:`autopilot.navigation.prefilter.Prefilter` toward a target.

One prefilter per speed limit (``main`` max_speed_m_s with the vertical limits max_climb_m_s /
max_descent_m_s, ``climb`` climb_speed_m_s, ``land`` land_speed_m_s). A new target continues the
current reference (so the vehicle brakes or turns
smoothly) or, without one, starts at rest at the measurement. In OFFBOARD the latest setpoint
overrides the target per axis (an ignored axis holds the filter's position) and adds its
velocity/acceleration feed-forward; an acceleration alone (no position, no velocity) is
integrated into the velocity feed-forward from the reference's velocity (bounded by the speed
limit), so it accelerates the vehicle as PX4's acceleration setpoints do; a yaw rate without a
yaw becomes a yaw target ahead of the filter's yaw.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from autopilot.navigation.prefilter import Prefilter, PrefilterState
from autopilot.navigator.params import NavigatorParams
from glmav.signals import Measurement, Reference


class Setpoint(NamedTuple):
    """One OFFBOARD setpoint (NED m, m/s, m/s^2, rad, rad/s); None = ignored (per axis: NaN)."""

    t_s: float
    p: tuple | None
    v: tuple | None
    a: tuple | None
    yaw: float | None
    yaw_rate: float | None


def state_from_reference(ref: Reference) -> PrefilterState:
    """A prefilter state continuing ``ref`` (p .. p^(4), psi .. psi''; command u = v)."""
    psi = (ref.psi[0], ref.psi[1], ref.psi[2], 0.0, 0.0)
    rows = [tuple(ref.p[k]) + (psi[k],) for k in range(5)]
    rows.append(tuple(ref.p[1]) + (ref.psi[1],))
    return PrefilterState(tuple(tuple(float(x) for x in r) for r in rows))


def hold_state(ref: Reference | None, meas: Measurement | None):
    """(p, psi) to hold: the measured position and yaw (or the reference's without one)."""
    if meas is not None:
        return tuple(meas.p_ned_m), meas.eta_rad[2]
    if ref is not None:
        return tuple(ref.p[0]), ref.psi[0]
    return None


class Glide:
    """The prefilter state, which prefilter runs, and its target (p, psi, ff_v, ff_a)."""

    def __init__(self, config: NavigatorParams) -> None:
        self.kind = "main"
        self.state: PrefilterState | None = None
        self.target = None
        self._t: float | None = None
        self._v_acc: list[float] | None = None  # integrated acceleration-only setpoint
        self.configure(config)

    def configure(self, config: NavigatorParams) -> None:
        c = config
        kw = dict(max_accel_m_s2=c.max_accel_m_s2, bandwidth_rad_s=c.bandwidth_rad_s,
                  max_yaw_rate_rad_s=c.yaw_rate_rad_s, max_yaw_accel_rad_s2=c.yaw_acc_rad_s2)
        self._filters = {"main": Prefilter(c.max_speed_m_s, max_climb_m_s=c.max_climb_m_s,
                                           max_descent_m_s=c.max_descent_m_s, **kw),
                         "climb": Prefilter(c.climb_speed_m_s, **kw),
                         "land": Prefilter(c.land_speed_m_s, **kw)}

    @property
    def prefilter(self) -> Prefilter:
        return self._filters[self.kind]

    def reset(self) -> None:
        """Forget the state (a new world: the old reference is meaningless)."""
        self.state = None

    def start(self, t: float, kind: str, target, ref: Reference | None,
              meas: Measurement | None) -> None:
        """Run prefilter ``kind`` toward target = (p, psi) from ``ref`` (None: from rest at
        ``meas``; neither: keep the state)."""
        self.kind = kind
        if ref is not None:
            self.state = state_from_reference(ref)
        elif meas is not None:
            self.state = self.prefilter.initial_state(meas.p_ned_m, meas.eta_rad[2])
        self._t = t
        self.target = (target[0], target[1], None, None)
        self._v_acc = None

    def _integrate_accel(self, z, acc, dt: float) -> tuple:
        """The velocity an acceleration-only setpoint has reached (from the reference's)."""
        if self._v_acc is None:
            self._v_acc = [z[1][0], z[1][1], z[1][2]]
        if dt > 0.0:
            self._v_acc = [x + dt * c for x, c in zip(self._v_acc, acc, strict=True)]
        n = math.sqrt(sum(x * x for x in self._v_acc))
        vmax = self.prefilter.max_speed_m_s
        if n > vmax:
            self._v_acc = [x * vmax / n for x in self._v_acc]
        return tuple(self._v_acc)

    def step(self, t: float, ref: Reference | None, meas: Measurement | None,
             setpoint: Setpoint | None = None) -> Reference | None:
        """The reference at ``t`` (``setpoint``: OFFBOARD's latest); without a state, start
        holding ``meas`` from ``ref``; None without either."""
        if self.state is None:
            if meas is None:
                return None
            self.start(t, "main", hold_state(None, meas), ref, meas)
        z = self.state.z
        p_sp, psi_sp, ff_v, ff_a = self.target
        if setpoint is not None:
            _, p, v, a, yaw, yaw_rate = setpoint
            p_sp = tuple(z[0][i] if p is None or math.isnan(p[i]) else p[i] for i in range(3))
            ff_v = None if v is None else tuple(0.0 if math.isnan(c) else c for c in v)
            ff_a = None if a is None else tuple(0.0 if math.isnan(c) else c for c in a)
            if p is None and v is None and ff_a is not None:
                ff_v = self._integrate_accel(z, ff_a, t - self._t)
            else:
                self._v_acc = None
            if yaw is not None:
                psi_sp = yaw
            elif yaw_rate is not None:  # target rate k_p e = yaw_rate (inside the limits)
                psi_sp = z[0][3] + yaw_rate / self.prefilter.k_p
            else:
                psi_sp = z[0][3]
        dt = t - self._t
        if not dt > 0.0:
            return self.prefilter.reference(self.state)
        self._t = t
        self.state, out = self.prefilter.update(self.state, p_sp, psi_sp, dt, ff_v, ff_a)
        return out
