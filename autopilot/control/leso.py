"""Linear extended state observers (LESO) and the LESO-hierarchical baseline (a reconstruction).

The baseline of the paper's §4.5 after its reference [20] (Mokhtari, Braham, Cherki, ISA Trans.
61, 2016), whose full text was not at hand: the loops of :mod:`autopilot.control.hierarchical`
with each channel's lumped disturbance from a LESO with bandwidth-parameterised gains (Gao's
rule: all observer poles at -omega_o). See docs/baselines.md.

Position channel (position measured, three states, per NED axis):

    z1' = z2 + 3 w_o (y - z1)
    z2' = z3 + u + 3 w_o^2 (y - z1)       u = a_known = (T_z/m) R e3 + g e3
    z3' = w_o^3 (y - z1)                  z3 -> d_p

Rate channel (body rate measured, two states, per FRD axis):

    z1' = z2 + u + 2 w_a (y - z1)         u = alpha_known = J^-1 (tau - w x J w)
    z2' = w_a^2 (y - z1)                  z2 -> d_w

Both are the chain observer of :class:`autopilot.control.observer.ZohObserver` (Eq. 38's form
with the input on another row), discretised exactly for inputs held over the control period.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from autopilot.control.hierarchical import HierarchicalGains, HierarchicalLaw
from autopilot.control.observer import ZohObserver
from glmav.config import load_dataclass, require_positive
from glmav.params import VehicleParams
from glmav.signals import Measurement, Vec3

__all__ = ["LesoEstimator", "LesoGains", "leso_gains_position", "leso_gains_rate",
           "load_leso_gains", "make_leso"]


@dataclass(frozen=True)
class LesoGains(HierarchicalGains):
    """The hierarchical loops plus the two observer bandwidths."""

    wo_pos_rad_s: float  # position LESO bandwidth omega_o
    wo_rate_rad_s: float  # body-rate LESO bandwidth omega_a

    def validate(self) -> None:
        super().validate()
        require_positive(self, "wo_pos_rad_s", "wo_rate_rad_s")


def leso_gains_position(wo: float) -> tuple[float, float, float]:
    """(3 w_o, 3 w_o^2, w_o^3): s^3 + b1 s^2 + b2 s + b3 = (s + w_o)^3."""
    return 3.0 * wo, 3.0 * wo * wo, wo * wo * wo


def leso_gains_rate(wo: float) -> tuple[float, float]:
    """(2 w_o, w_o^2): s^2 + b1 s + b2 = (s + w_o)^2."""
    return 2.0 * wo, wo * wo


class LesoEstimator:
    """Position LESO (3 x 3 states) and rate LESO (3 x 2 states); state = their flat concat.
    ``kernel_form`` names its compiled form (:mod:`autopilot.control.hierarchical_kernel`)."""

    kernel_form = "leso"

    def __init__(self, wo_position: float, wo_rate: float, dt: float) -> None:
        self.position = ZohObserver(leso_gains_position(wo_position), dt, chi_row=1, axes=3)
        self.rate = ZohObserver(leso_gains_rate(wo_rate), dt, chi_row=0, axes=3)

    def kernel_constants(self) -> tuple[float, ...]:
        """The two observers' coefficients, row by row as their steps sum them (position 15,
        then rate 8): the compiled step's constants."""
        return self.position._k + self.rate._k

    def initial(self, meas: Measurement) -> tuple[float, ...]:
        p, v, w = meas.p_ned_m, meas.v_ned_m_s, meas.omega_frd_rad_s
        return (p[0], v[0], 0.0, p[1], v[1], 0.0, p[2], v[2], 0.0,
                w[0], 0.0, w[1], 0.0, w[2], 0.0)

    def estimates(self, est: tuple[float, ...]) -> tuple[Vec3, Vec3]:
        return (est[2], est[5], est[8]), (est[10], est[12], est[14])

    def step(self, est: tuple[float, ...], meas: Measurement, accel_known: Vec3,
             alpha_known: Vec3) -> tuple[float, ...]:
        return (self.position.step(est[:9], meas.p_ned_m, accel_known)
                + self.rate.step(est[9:], meas.omega_frd_rad_s, alpha_known))


def load_leso_gains(path: str | Path) -> LesoGains:
    """A LESO preset, loaded strictly."""
    return load_dataclass(LesoGains, path)


def make_leso(name: str, vehicle: VehicleParams, g: LesoGains, rate_hz: float | None = None,
              *, kernel: str = "auto") -> HierarchicalLaw:
    """The LESO-hierarchical law with gains ``g`` at ``rate_hz`` (default: the preset's);
    ``kernel`` as :class:`HierarchicalLaw`'s."""
    rate = g.rate_hz if rate_hz is None else float(rate_hz)
    est = LesoEstimator(g.wo_pos_rad_s, g.wo_rate_rad_s, 1.0 / rate)
    return HierarchicalLaw(name, vehicle, g, est, rate, kernel=kernel)
