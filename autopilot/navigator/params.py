"""The parameters the navigator reads (a contract met by autopilot.commander.config.FlightConfig,
which the commander hands over; tests/autopilot/navigator/test_navigator.py checks it)."""

from __future__ import annotations

from typing import Protocol


class NavigatorParams(Protocol):
    """Speed and acceleration limits of the prefilter modes, the takeoff and return altitudes,
    the acceptance radius, the ceiling and the return's destinations (names and units as in
    FlightConfig)."""

    takeoff_alt_m: float
    climb_speed_m_s: float
    land_speed_m_s: float
    max_speed_m_s: float
    max_accel_m_s2: float
    bandwidth_rad_s: float
    yaw_rate_rad_s: float
    yaw_acc_rad_s2: float
    wp_speed_m_s: float
    accept_radius_m: float
    max_climb_m_s: float
    max_descent_m_s: float
    rtl_return_alt_m: float
    rtl_land_alt_m: float
    fence_max_alt_m: float
    rtl_type: float
