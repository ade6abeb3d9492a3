"""Finite-time disturbance observers (FTDO) and the FTDO-hierarchical baseline (a reconstruction).

The baseline of the paper's §4.5 after its reference [21] (Mokhtari, Cherki, Braham, ISA Trans.
67, 2017), whose full text was not at hand: the loops of :mod:`autopilot.control.hierarchical`
with the disturbances from Levant's second-order robust exact differentiator used as a
finite-time observer (:mod:`autopilot.control.levant`), per axis:

- on the velocity: y = v, known input f = g e3 + (T_z/m) R e3, z1 -> d_p (|d_p''| <= L_p);
- on the body rate: y = w, known input f = J^-1 (tau - w x J w), z1 -> d_w (|d_w''| <= L_w).

(lambda2, lambda1, lambda0) = (3, 1.5, 1.1); the bounds L are preset values (units in the key
names). Discretised at the control rate (autopilot.control.levant); see docs/baselines.md for
the chattering this brings.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from autopilot.control.hierarchical import HierarchicalGains, HierarchicalLaw
from autopilot.control.levant import LEVANT_LAMBDAS, levant_step
from glmav.config import load_dataclass, require_positive
from glmav.params import VehicleParams
from glmav.signals import Measurement, Vec3

__all__ = ["FtdoEstimator", "FtdoGains", "load_ftdo_gains", "make_ftdo"]


@dataclass(frozen=True)
class FtdoGains(HierarchicalGains):
    """The hierarchical loops plus the two Levant bounds."""

    lp_m_s4: float  # L on |d_p''|, m/s^4
    lw_rad_s4: float  # L on |d_w''|, rad/s^4

    def validate(self) -> None:
        super().validate()
        require_positive(self, "lp_m_s4", "lw_rad_s4")


class FtdoEstimator:
    """Six Levant observers (3 on v, 3 on w); state = (z0, z1, z2) per axis, v axes first.
    ``kernel_form`` names its compiled form (:mod:`autopilot.control.hierarchical_kernel`)."""

    kernel_form = "ftdo"

    def __init__(self, lp: float, lw: float, dt: float,
                 lambdas: tuple[float, float, float] = LEVANT_LAMBDAS) -> None:
        l2, l1, l0 = lambdas
        self.dt = dt
        self._kp = (l2 * lp ** (1.0 / 3.0), l1 * lp ** 0.5, l0 * lp)
        self._kw = (l2 * lw ** (1.0 / 3.0), l1 * lw ** 0.5, l0 * lw)

    def kernel_constants(self) -> tuple[float, ...]:
        """(k2, k1, k0) on v, on w, and dt: the compiled step's constants."""
        return self._kp + self._kw + (self.dt,)

    def initial(self, meas: Measurement) -> tuple[float, ...]:
        v, w = meas.v_ned_m_s, meas.omega_frd_rad_s
        return (v[0], 0.0, 0.0, v[1], 0.0, 0.0, v[2], 0.0, 0.0,
                w[0], 0.0, 0.0, w[1], 0.0, 0.0, w[2], 0.0, 0.0)

    def estimates(self, est: tuple[float, ...]) -> tuple[Vec3, Vec3]:
        return (est[1], est[4], est[7]), (est[10], est[13], est[16])

    def step(self, est: tuple[float, ...], meas: Measurement, accel_known: Vec3,
             alpha_known: Vec3) -> tuple[float, ...]:
        dt = self.dt
        a2, a1, a0 = self._kp
        b2, b1, b0 = self._kw
        v, w = meas.v_ned_m_s, meas.omega_frd_rad_s
        return (levant_step(est[0], est[1], est[2], v[0], accel_known[0], a2, a1, a0, dt)
                + levant_step(est[3], est[4], est[5], v[1], accel_known[1], a2, a1, a0, dt)
                + levant_step(est[6], est[7], est[8], v[2], accel_known[2], a2, a1, a0, dt)
                + levant_step(est[9], est[10], est[11], w[0], alpha_known[0], b2, b1, b0, dt)
                + levant_step(est[12], est[13], est[14], w[1], alpha_known[1], b2, b1, b0, dt)
                + levant_step(est[15], est[16], est[17], w[2], alpha_known[2], b2, b1, b0, dt))


def load_ftdo_gains(path: str | Path) -> FtdoGains:
    """An FTDO preset, loaded strictly."""
    return load_dataclass(FtdoGains, path)


def make_ftdo(name: str, vehicle: VehicleParams, g: FtdoGains, rate_hz: float | None = None,
              *, kernel: str = "auto") -> HierarchicalLaw:
    """The FTDO-hierarchical law with gains ``g`` at ``rate_hz`` (default: the preset's);
    ``kernel`` as :class:`HierarchicalLaw`'s."""
    rate = g.rate_hz if rate_hz is None else float(rate_hz)
    return HierarchicalLaw(name, vehicle, g, FtdoEstimator(g.lp_m_s4, g.lw_rad_s4, 1.0 / rate),
                           rate, kernel=kernel)
