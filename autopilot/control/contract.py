"""The one controller contract every control law implements (:class:`ControlLaw`).

A control law turns the measured state (p, v, eta, omega: the measurements the paper's
output-feedback law uses, §3.3) and the reference into the vehicle's thrust T_z and moments tau,
and sends them through the same allocation (Eq. 14, :mod:`autopilot.control.allocation`). It is
pure: ``update(state, measurement, reference) -> (state, ControllerOutput)`` at a fixed rate
``rate_hz`` (period ``dt``), with the law's own immutable ``state`` (a NamedTuple of floats);
``initial_state(measurement, reference)`` starts it. No I/O, no clock, no numpy in the update.

Implementations: the paper law (:class:`autopilot.control.controller.Controller`, presets
``paper`` and ``robust``) and the reconstructed baselines of the paper's §4.5 comparison (see
docs/baselines.md); :mod:`autopilot.control.registry` builds any of them by name.

Every law fills :class:`ControllerOutput` (defined with the paper law): ``command`` (allocated),
``t_z_N`` and ``tau_achieved_Nm`` (what the allocation achieved), ``t_z_ddot_N_s2`` and
``tau_Nm`` (what the law asked for), ``saturation``, ``singular`` (a guard returned the safe
command); the remaining fields are diagnostics (the paper law's filtered errors and observer
estimates; a baseline puts its disturbance estimates in ``phi_p_hat`` / ``phi_psi_hat`` and
zeros where a quantity does not exist for it).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

from autopilot.control.controller import ControllerOutput
from glmav.signals import Measurement, Reference

__all__ = ["ControlLaw", "ControllerOutput"]


@runtime_checkable
class ControlLaw(Protocol):
    """A discrete control law (see the module doc). ``state`` is opaque to callers."""

    name: str  # the registry name (autopilot.control.registry.names())
    rate_hz: float  # the control rate the law was built for
    dt: float  # 1 / rate_hz, s

    def initial_state(self, measurement: Measurement, reference: Reference) -> Any:
        """The law's state for a start at ``measurement`` (thrust at hover, estimates at 0)."""
        ...

    def update(self, state: Any, measurement: Measurement, reference: Reference
               ) -> tuple[Any, ControllerOutput]:
        """One control period: (next state, output). Pure."""
        ...
