"""Controller gain presets (paper §4 gains and the project's ``robust`` design).

A preset is a TOML file loaded strictly (unknown keys are errors) into :class:`Gains` through
:func:`glmav.config.load_dataclass`. Field names carry their units and are at most 16 characters,
so that ``name.upper()`` can be exposed as a MAVLink parameter id (e.g. ``KP0_PER_S3``).

Units: the filtered position error r_p (Eq. 16) is a jerk (m/s^3), so ``epsp_m_s3`` is one; the
yaw filtered error r_psi (Eq. 23) is a rate (rad/s). The bounds of Assumption 1 are ``f2bar`` on
|F_ext''| (N/s^2) and ``mbar_Nm`` on |M_ext| (N m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Literal

import numpy as np

from autopilot.control.bounds import HOVER_ROTATION, theta_p_errata2, theta_psi_errata3
from autopilot.control.observer import ZohObserver
from glmav.config import load_dataclass, require_nonnegative, require_positive
from glmav.params import VehicleParams

PRESETS = ("paper", "robust")

#: The robust terms' slopes (Theta/eps, hover values) are multiplied by this factor in the
#: start-up rate check: Theta_psi grows as 1/cos(theta), so 1.25 covers ~35 deg of tilt.
RATE_GAIN_MARGIN = 1.25


class UnstableRateError(ValueError):
    """The preset's discrete closed loop is unstable at the requested control rate."""


@dataclass(frozen=True)
class Gains:
    """One controller preset. See docs/paper-law.md for every field's role and the design."""

    # --- filtered-error gains (Eq. 16, 23, 33) -------------------------------------------------
    cp_per_s: float  # c_p, r_p decay rate
    kp0_per_s3: float  # s^3 + kp2 s^2 + kp1 s + kp0 Hurwitz
    kp1_per_s2: float
    kp2_per_s: float
    cpsi_per_s: float  # c_psi, r_psi decay rate
    kpsi0_per_s: float  # k_psi0
    # --- robust term (Theta_p after Eq. 29, Theta_psi after Eq. 32; ERRATA 2-3) ---------------
    f2bar_N_per_s2: float  # bound on |F_ext''|
    mbar_Nm: float  # bound on |M_ext|
    epsp_m_s3: float  # tanh boundary layer of the position robust term (Eq. 46)
    epspsi_rad_s: float  # tanh boundary layer of the yaw robust term (Eq. 46)
    # --- high-gain observer (Eq. 38; ERRATA 7) ------------------------------------------------
    h1_per_s: float
    h2_per_s2: float
    h3_per_s3: float
    h4_per_s4: float = 0.0  # extended state Phi_p (robust preset); 0 = the paper's observer
    # --- yaw disturbance observer (robust preset); both 0 = off -------------------------------
    lpsi1_per_s: float = 0.0
    lpsi2_per_s2: float = 0.0
    # --- options ----------------------------------------------------------------------------
    feedback: Literal["output", "state"] = "output"  # Eq. 45-46 or Eq. 33-34
    robust_fn: Literal["tanh", "sgn"] = "tanh"
    # ERRATA 2: "elementwise" bounds loads with |M_ext,i| <= M_bar per component (row sums);
    # "scalar" bounds the L1 ball |M_ext|_1 <= M_bar of Assumption 1 (can be smaller)
    theta_p_bound: Literal["elementwise", "scalar"] = "elementwise"
    allocation: Literal["exact", "small_angle"] = "exact"  # ERRATA Eq. 14
    rate_hz: float = 1000.0  # control rate; checked at start-up (Controller)
    # --- singularity guard (Eq. 35) and safe command -----------------------------------------
    tzmin_N: float = 0.4  # |T_z| below this is singular
    tiltmax_rad: float = 1.3962634015954636  # 80 deg on |phi| or |theta|
    detmin_ratio: float = 0.01  # |det C| / |det C at hover| below this is singular
    safe_katt_s2: float = 100.0  # safe command: level-attitude PD, J (k_att eta + k_rate w)
    safe_krate_s: float = 20.0

    def validate(self) -> None:
        """Reject presets that violate the paper's sign and Hurwitz conditions."""
        pos = ("cp_per_s", "kp0_per_s3", "kp1_per_s2", "kp2_per_s", "cpsi_per_s",
               "kpsi0_per_s", "epsp_m_s3", "epspsi_rad_s", "h1_per_s", "h2_per_s2",
               "h3_per_s3", "rate_hz", "tzmin_N", "tiltmax_rad", "safe_katt_s2",
               "safe_krate_s")
        require_positive(self, *pos)
        require_nonnegative(self, "f2bar_N_per_s2", "mbar_Nm", "h4_per_s4", "lpsi1_per_s",
                            "lpsi2_per_s2", "detmin_ratio")
        if not self.kp2_per_s * self.kp1_per_s2 > self.kp0_per_s3:
            raise ValueError("keys 'kp0/kp1/kp2': s^3 + kp2 s^2 + kp1 s + kp0 is not Hurwitz "
                             "(need kp2 kp1 > kp0)")
        h1, h2, h3, h4 = self.h1_per_s, self.h2_per_s2, self.h3_per_s3, self.h4_per_s4
        if h4 == 0.0:
            if not h1 * h2 > h3:
                raise ValueError("keys 'h1/h2/h3': observer not Hurwitz (ERRATA 7: h1 h2 > h3)")
        elif not (h1 * h2 * h3 > h3 * h3 + h1 * h1 * h4):
            raise ValueError("keys 'h1..h4': extended observer not Hurwitz "
                             "(Routh: h1 h2 h3 > h3^2 + h1^2 h4)")
        if (self.lpsi1_per_s == 0.0) != (self.lpsi2_per_s2 == 0.0):
            raise ValueError("keys 'lpsi1/lpsi2': set both (> 0) or neither")
        if not self.tiltmax_rad < 1.5707963267948966:
            raise ValueError("key 'tiltmax_rad': must be < pi/2")

    @property
    def extended(self) -> bool:
        """True when the observer carries the 4th state (lumped disturbance Phi_p)."""
        return self.h4_per_s4 > 0.0

    @property
    def observer_gains(self) -> tuple[float, ...]:
        """(h1, h2, h3) of Eq. 38, with h4 appended for the extended observer."""
        hs = (self.h1_per_s, self.h2_per_s2, self.h3_per_s3)
        return hs + (self.h4_per_s4,) if self.extended else hs

    @property
    def yaw_observer_gains(self) -> tuple[float, float]:
        """(l_psi1, l_psi2) of the yaw disturbance observer."""
        return self.lpsi1_per_s, self.lpsi2_per_s2

    @property
    def yaw_observer(self) -> bool:
        """True when the yaw disturbance Phi_psi is estimated."""
        return self.lpsi1_per_s > 0.0


def preset_path(name: str) -> Path:
    """Path of a packaged preset (``paper`` or ``robust``)."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r} (known: {', '.join(PRESETS)})")
    return Path(str(resources.files("autopilot").joinpath("presets", f"{name}.toml")))


def load_gains(name_or_path: str | Path) -> Gains:
    """Load a preset by name (``paper``, ``robust``) or from a TOML file path, strictly."""
    if isinstance(name_or_path, str) and name_or_path in PRESETS:
        return load_dataclass(Gains, preset_path(name_or_path))
    return load_dataclass(Gains, name_or_path)


# --- start-up rate check ----------------------------------------------------------------------


def _loop_radius(phi: np.ndarray, gam: np.ndarray, c: float, k: tuple[float, float, float],
                 obs: ZohObserver | None) -> float:
    """Spectral radius of one linearized discrete channel (plant z, observer xhat).

    Plant z = (d0, d1, d2, d3) (yaw: (d0, d1), k = (kpsi0, 0, 0)); control, as Eq. 33/45 after
    the exact cancellation, nu = -c r - (k0 d1 + k1 d2 + k2 d3) - Phi_hat with
    r = k0 d0 + k1 d1 + k2 d2 + d3; d2, d3 (and Phi_hat) come from the observer when there is one.
    The observer is driven by (d1, chi = nu) (Eq. 37 linearized).
    """
    nz = phi.shape[0]
    no = 0 if obs is None else obs.n
    kvec = np.zeros(nz + no)
    k0, k1, k2 = k
    if nz == 2:  # yaw: r = k0 d0 + d1, nu = -c r - k0 d1 - Phi_hat
        kvec[0] = -c * k0
        kvec[1] = -c - k0
        if obs is not None:
            kvec[nz + 1] = -1.0
    else:
        kvec[0] = -c * k0
        kvec[1] = -c * k1 - k0
        i2, i3 = (2, 3) if obs is None else (nz + 1, nz + 2)
        kvec[i2] += -c * k2 - k1
        kvec[i3] += -c - k2
        if obs is not None and obs.n == 4:
            kvec[nz + 3] = -1.0
    m = np.zeros((nz + no, nz + no))
    m[:nz, :nz] = phi
    if obs is not None:
        m[nz:, nz:] = obs.ad
        m[nz:, 1] = obs.bd[:, 0]
    bcol = np.concatenate([gam, obs.bd[:, 1] if obs is not None else np.zeros(0)])
    m += np.outer(bcol, kvec)
    return float(np.max(np.abs(np.linalg.eigvals(m))))


def loop_spectral_radii(params: VehicleParams, gains: Gains, rate_hz: float,
                        margin: float = RATE_GAIN_MARGIN) -> dict[str, float]:
    """Spectral radii of the discrete closed loop at ``rate_hz``, linearized at hover.

    Channels: ``x``, ``y`` (4-integrator snap chain, zero-order hold on tau), ``z`` (thrust held at
    the controller's integrated T_z, the T_z/T_z' integrator is part of the loop) and ``yaw``.
    The tanh robust terms enter as their slope Theta/eps at hover times ``margin``; the sgn term
    has no slope (it chatters with amplitude Theta dt instead) and is left out.
    """
    dt = 1.0 / rate_hz
    g = gains
    jx, jy, jz = params.jxx_kg_m2, params.jyy_kg_m2, params.jzz_kg_m2
    th = theta_p_errata2(params.weight_N, HOVER_ROTATION, g.mbar_Nm, g.f2bar_N_per_s2,
                         params.mass_kg, jx, jy, g.theta_p_bound == "scalar")
    tanh = g.robust_fn == "tanh"
    slope = [margin * t / g.epsp_m_s3 if tanh else 0.0 for t in th]
    slope_psi = (margin * theta_psi_errata3(0.0, 0.0, g.mbar_Nm, jy, jz) / g.epspsi_rad_s
                 if tanh else 0.0)
    obs = None
    if g.feedback == "output":
        obs = ZohObserver(g.observer_gains, dt, chi_row=2, axes=1)
    h = dt
    phi_h = np.array([[1, h, h**2 / 2, h**3 / 6], [0, 1, h, h**2 / 2], [0, 0, 1, h], [0, 0, 0, 1]])
    gam_h = np.array([h**4 / 24, h**3 / 6, h**2 / 2, h])
    # vertical: (d0, d1) plant with the thrust held; (T_z - T_hover, T_z')/m controller states
    phi_v = np.array([[1, h, h**2 / 2, 0], [0, 1, h, 0], [0, 0, 1, h], [0, 0, 0, 1]])
    gam_v = np.array([0.0, 0.0, h**2 / 2, h])
    k = (g.kp0_per_s3, g.kp1_per_s2, g.kp2_per_s)
    out = {
        "x": _loop_radius(phi_h, gam_h, g.cp_per_s + slope[0], k, obs),
        "y": _loop_radius(phi_h, gam_h, g.cp_per_s + slope[1], k, obs),
        "z": _loop_radius(phi_v, gam_v, g.cp_per_s + slope[2], k, obs),
    }
    yobs = (ZohObserver(g.yaw_observer_gains, dt, chi_row=0, axes=1)
            if g.yaw_observer else None)
    out["yaw"] = _loop_radius(np.array([[1, h], [0, 1]]), np.array([h**2 / 2, h]),
                              g.cpsi_per_s + slope_psi, (g.kpsi0_per_s, 0.0, 0.0), yobs)
    return out


def check_rate(params: VehicleParams, gains: Gains, rate_hz: float) -> dict[str, float]:
    """Raise UnstableRateError unless every channel of :func:`loop_spectral_radii` is < 1."""
    if not rate_hz > 0.0:
        raise UnstableRateError(f"control rate must be > 0 Hz, got {rate_hz!r}")
    radii = loop_spectral_radii(params, gains, rate_hz)
    bad = {k: v for k, v in radii.items() if not v < 1.0}
    if bad:
        worst = max(bad, key=bad.get)
        raise UnstableRateError(
            f"preset unstable at {rate_hz:g} Hz: discrete closed-loop spectral radius "
            f"{bad[worst]:.3f} >= 1 in channel {worst!r} (gain margin {RATE_GAIN_MARGIN} on "
            f"Theta/eps); minimum stable rate ~{min_stable_rate_hz(params, gains):.0f} Hz")
    return radii


def min_stable_rate_hz(params: VehicleParams, gains: Gains, hi_hz: float = 1e5) -> float:
    """Smallest control rate (Hz, to 1 %) at which :func:`loop_spectral_radii` is all < 1."""

    def ok(rate: float) -> bool:
        return max(loop_spectral_radii(params, gains, rate).values()) < 1.0

    if not ok(hi_hz):
        return math.inf
    lo, hi = 1.0, hi_hz
    while hi / lo > 1.01:
        mid = math.sqrt(lo * hi)
        if ok(mid):
            hi = mid
        else:
            lo = mid
    return hi
