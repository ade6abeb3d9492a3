"""The one controller contract every control law implements (:class:`ControlLaw`).

A control law turns the measured state (p, v, eta, omega: the measurements the paper's
output-feedback law uses, §3.3) and the reference into the vehicle's thrust T_z and moments tau,
and sends them through the same allocation (Eq. 14, :mod:`autopilot.control.allocation`). It is
pure: ``update(state, measurement, reference) -> (state, ControllerOutput)`` at a fixed rate
``rate_hz`` (period ``dt``), with the law's own immutable ``state`` (a NamedTuple of floats);
``initial_state(measurement, reference)`` starts it. No I/O, no clock, no numpy in the update.

Implementations: the paper law (:class:`autopilot.control.controller.Controller`, presets
``paper`` and ``robust``) and the reconstructed baselines of the paper's §4.5 comparison (see
docs/baselines.md); :mod:`autopilot.control.registry` builds any of them by name, and a
user's own law by ``module:Class`` or entry point (:mod:`autopilot.control.plugins`).

:func:`check_law` (at build) and :func:`check_output` (at a law's first update) check a law
against the contract; a break is a :class:`ContractError` whose one-line message names the law.

Every law fills :class:`ControllerOutput` (defined with the paper law): ``command`` (allocated),
``t_z_N`` and ``tau_achieved_Nm`` (what the allocation achieved), ``t_z_ddot_N_s2`` and
``tau_Nm`` (what the law asked for), ``saturation``, ``singular`` (a guard returned the safe
command); the remaining fields are diagnostics (the paper law's filtered errors and observer
estimates; a baseline puts its disturbance estimates in ``phi_p_hat`` / ``phi_psi_hat`` and
zeros where a quantity does not exist for it).
"""

from __future__ import annotations

import math
from typing import Any, Protocol, runtime_checkable

from autopilot.control.controller import ControllerOutput
from glmav.signals import Measurement, Reference

__all__ = ["ContractError", "ControlLaw", "ControllerOutput", "check_law", "check_output"]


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


class ContractError(ValueError):
    """A law that breaks the :class:`ControlLaw` contract; the one-line message names it."""


def _finite_floats(v: Any, n: int) -> bool:
    try:
        xs = tuple(v)
    except TypeError:
        return False
    return len(xs) == n and all(isinstance(x, (int, float)) and math.isfinite(x) for x in xs)


def check_law(law: Any, name: str) -> None:
    """At build: ``law`` has the contract's attributes and methods, a finite positive
    ``rate_hz`` and ``dt = 1 / rate_hz``. Raises :class:`ContractError` naming ``name``."""
    if not isinstance(law, ControlLaw):
        missing = [a for a in ("name", "rate_hz", "dt", "initial_state", "update")
                   if not hasattr(law, a)]
        raise ContractError(f"controller {name!r} breaks the ControlLaw contract: "
                            f"{type(law).__name__} lacks {', '.join(missing)}")
    rate, dt = law.rate_hz, law.dt
    if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0.0):
        raise ContractError(f"controller {name!r} breaks the ControlLaw contract: rate_hz must "
                            f"be a finite number > 0, got {rate!r}")
    if not (isinstance(dt, (int, float)) and math.isclose(dt * rate, 1.0, rel_tol=1e-9)):
        raise ContractError(f"controller {name!r} breaks the ControlLaw contract: dt must be "
                            f"1 / rate_hz = {1.0 / rate:g} s, got {dt!r}")


def check_output(result: Any, name: str) -> None:
    """At the first update: ``result`` is (state, :class:`ControllerOutput`) with a finite
    4-command, thrust and 3-moments. Raises :class:`ContractError` naming ``name``."""
    head = f"controller {name!r} breaks the ControlLaw contract: update"
    if not (isinstance(result, tuple) and len(result) == 2):
        raise ContractError(f"{head} must return (state, ControllerOutput), got "
                            f"{type(result).__name__}")
    out = result[1]
    if not isinstance(out, ControllerOutput):
        raise ContractError(f"{head} must return a ControllerOutput, got {type(out).__name__}")
    for field, n in (("command", 4), ("tau_Nm", 3), ("tau_achieved_Nm", 3)):
        v = getattr(out, field)
        if not _finite_floats(v, n):
            shape = len(v) if hasattr(v, "__len__") else type(v).__name__
            raise ContractError(f"{head} returned {field} = {v!r}: expected {n} finite floats"
                                f" (got {shape})")
    for field in ("t_z_N", "t_z_ddot_N_s2"):
        v = getattr(out, field)
        if not (isinstance(v, (int, float)) and math.isfinite(v)):
            raise ContractError(f"{head} returned {field} = {v!r}: expected a finite float")
    if not hasattr(out.saturation, "any"):
        raise ContractError(f"{head} returned saturation = {out.saturation!r}: expected an "
                            "allocation Saturation")
