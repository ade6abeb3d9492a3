"""The hand-over from the recovery law to the selected control law (after a gun launch).

Any law of the :class:`autopilot.control.contract.ControlLaw` contract takes over from
:class:`autopilot.control.recovery.RecoveryController` in two stages (docs/launch.md, "The
hand-over"); nothing here depends on which law it is:

1. **Warm-up** (``warmup_s``, the recovery law keeps flying): a complementary filter runs on the
   live measurements (started during the recovery, once the tilt is below ``filter_tilt_rad``).
   Position and attitude are noisy, their rates much less so (the paper's relative noise is
   3 % of |p - p_ref| against 3 % of |v| and |omega|, small at rest), so the filter follows
   the rates at high frequency and the measured values at low frequency, with no
   lag on a ramp (:func:`complementary_step`):

       p_f'   = v + (p - p_f) / tau
       eta_f' = W(eta_f) omega + wrap(eta - eta_f) / tau      (W: the ZYX Euler-rate matrix)

   v and omega pass through. Discretely p_f <- p_pred + k (p - p_pred) with p_pred the rate
   propagation over the step and k = max(1 / (n + 1), 1 - exp(-dt / tau)) (:func:`filter_gain`):
   a running mean of the propagated samples first (sigma / sqrt(n) after n samples: 5 % of
   sigma after the 400 of the warm-up), then a first-order filter (a white noise of std sigma
   leaves sigma sqrt(k / (2 - k)), 2.2 % for dt = 1 ms, tau = 1 s). At the end the filtered
   measurement is where the law starts (``ControlLaw.initial_state(filtered, reference)``) and
   (p_f, psi_f) is the point to hold: neither is one noisy sample any more.
2. **Blend** (``blend_s``): both laws run on the live measurements and the actuator command is

       u = (1 - s) u_recovery + s u_law,   s = 3 x^2 - 2 x^3,   x = (t - t_0) / blend_s

   (smoothstep, zero slope at both ends). The actuator box is convex, so every blended command is
   inside the limits; per step the blend adds at most max|ds| |u_law - u_recovery| =
   1.5 dt / blend_s |u_law - u_recovery| to the laws' own changes (:func:`blend_step_bound`):
   the switch is bumpless.
3. **After** (``keep_filter``): the filter keeps running and the autopilot flies on its p_f and
   eta_f (v, omega as measured). It is transparent to consistent measurements (p_f = p and
   eta_f = eta when p' = v and eta' = W omega, up to the O(dt^2) of one step) and removes only
   what the rates contradict: with the paper's relative noise, whose position std grows with
   the distance from the noise's reference point (3 % of 30 m is 0.9 m each sample), a law fed
   raw positions after a fast deployment is flying on that noise, whatever its start was.

Pure functions and NamedTuples of floats; no numpy, no clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from glmav.config import require_positive
from glmav.frames import wrap_pi
from glmav.signals import ActuatorCommand, Measurement, Vec3

__all__ = ["FilterState", "HandoverConfig", "blend_commands", "blend_step_bound",
           "blend_weight", "complementary_step", "euler_rates", "filter_gain", "filter_start",
           "filtered_measurement"]


@dataclass(frozen=True)
class HandoverConfig:
    """Durations of the hand-over (module doc)."""

    warmup_s: float = 0.4  # the recovery law flies while the filter averages (400 samples)
    blend_s: float = 0.4  # the command ramp from the recovery law to the selected one
    filter_tau_s: float = 3.0  # complementary filter's time constant (after its running mean)
    keep_filter: bool = True  # the filter stays as the selected law's p, eta after the blend
    filter_tilt_rad: float = math.radians(30.0)  # the filter starts below this tilt

    def validate(self) -> None:
        require_positive(self, "filter_tau_s")
        if not 0.0 < self.filter_tilt_rad < 0.5 * math.pi:
            raise ValueError(f"filter_tilt_rad must lie in (0, pi/2), got {self.filter_tilt_rad!r}")
        for name in ("warmup_s", "blend_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")


class FilterState(NamedTuple):
    """The complementary filter: time of the last sample, filtered p (NED) and eta (ZYX), and
    the number of samples taken in (the gain's running-mean start)."""

    t_s: float
    p_ned_m: Vec3
    eta_rad: Vec3
    n: int = 1


def euler_rates(eta: Vec3, omega: Vec3) -> Vec3:
    """ZYX Euler-angle rates from body rates: eta' = W(eta) omega (finite away from
    theta = +-90 deg; the hand-over runs near hover)."""
    phi, theta = eta[0], eta[1]
    p, q, r = omega
    s, c = math.sin(phi), math.cos(phi)
    qs_rc = q * s + r * c
    ct = math.cos(theta)
    return (p + qs_rc * math.sin(theta) / ct, q * c - r * s, qs_rc / ct)


def filter_start(meas: Measurement) -> FilterState:
    """The filter at one measurement."""
    return FilterState(meas.t_s, tuple(meas.p_ned_m), tuple(meas.eta_rad), 1)


def filter_gain(n: int, dt_s: float, tau_s: float) -> float:
    """The correction gain of the (n+1)-th sample: 1 / (n + 1) while that is larger (the filter
    is then the running mean of the rate-propagated samples: sigma / sqrt(n) after n), then
    1 - exp(-dt / tau) (exact for a held rate: the correction decays by exp(-dt / tau))."""
    return max(1.0 / (n + 1), 1.0 - math.exp(-dt_s / tau_s))


def complementary_step(state: FilterState, meas: Measurement, tau_s: float) -> FilterState:
    """One step of the module doc's filter over dt = meas.t_s - state.t_s, with the gain of
    :func:`filter_gain`."""
    dt = meas.t_s - state.t_s
    if dt <= 0.0:
        return state
    k = filter_gain(state.n, dt, tau_s)
    v, p, pf = meas.v_ned_m_s, meas.p_ned_m, state.p_ned_m
    ef, e = state.eta_rad, meas.eta_rad
    de = euler_rates(ef, meas.omega_frd_rad_s)
    p_pred = (pf[0] + dt * v[0], pf[1] + dt * v[1], pf[2] + dt * v[2])
    e_pred = (ef[0] + dt * de[0], ef[1] + dt * de[1], ef[2] + dt * de[2])
    p_new = tuple(p_pred[i] + k * (p[i] - p_pred[i]) for i in range(3))
    e_new = (e_pred[0] + k * (e[0] - e_pred[0]), e_pred[1] + k * (e[1] - e_pred[1]),
             wrap_pi(e_pred[2] + k * wrap_pi(e[2] - e_pred[2])))
    return FilterState(meas.t_s, p_new, e_new, state.n + 1)


def filtered_measurement(state: FilterState, meas: Measurement) -> Measurement:
    """``meas`` with the filtered position and attitude (v, omega as measured)."""
    return Measurement(meas.t_s, state.p_ned_m, meas.v_ned_m_s, state.eta_rad,
                       meas.omega_frd_rad_s)


def blend_weight(t_s: float, t0_s: float, blend_s: float) -> float:
    """s(t): 0 before t0, smoothstep over ``blend_s``, 1 after (blend_s = 0: a switch)."""
    if blend_s <= 0.0:
        return 1.0 if t_s >= t0_s else 0.0
    x = (t_s - t0_s) / blend_s
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    return x * x * (3.0 - 2.0 * x)


def blend_commands(recovery: ActuatorCommand, law: ActuatorCommand, s: float
                   ) -> ActuatorCommand:
    """(1 - s) recovery + s law, per actuator."""
    return ActuatorCommand(*((1.0 - s) * a + s * b for a, b in zip(recovery, law, strict=True)))


def blend_step_bound(dt_s: float, blend_s: float) -> float:
    """The largest change of s over one step: max |s'| dt = 1.5 dt / blend_s (1 for a switch)."""
    return 1.0 if blend_s <= 0.0 else min(1.0, 1.5 * dt_s / blend_s)
