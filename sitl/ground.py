"""Ground contact for the 6-DOF model: one simulator step = RK4 (:mod:`sitl.model`) + ground plane.

The ground is the plane z = ``ground_z`` (NED, z down; default 0 = home). After each RK4 step, if
the vehicle is at or below the plane (z >= ground_z), the model evaluates the net vertical force
on the *resting* vehicle (z = ground_z, v = 0, omega = 0, roll and pitch levelled, yaw kept, same
rotor speeds, command and environment; x, y and yaw are those at touchdown, i.e. of the stepped
state, or of the state before the step if that was already on the plane):

- it does not point up (net NED-z force >= 0): the vehicle rests in exactly that state and
  ``on_ground`` is True. The ground reaction is whatever holds it still (infinite friction: no
  sliding, no tipping over); a landing is perfectly inelastic, so there is no bounce;
- it points up: the vehicle lifts off. It keeps its flight state with z clamped to the plane and
  any downward velocity removed, and ``on_ground`` is False.

Either way it never goes through the plane. The decision is a pure function of the stepped state,
so the simulator carries no contact flag between steps. An accelerometer on the resting vehicle
reads ``sitl.model.specific_force_frd(..., on_ground=True)`` = -g R^T e3.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from glmav.params import VehicleParams
from glmav.signals import ActuatorCommand
from sitl.model import (
    DT_S,
    ZERO_ENV,
    Environment,
    ModelConstants,
    _prepare,
    _stage,
    check_step_size,
    forms,
    model_constants,
)


class StepResult(NamedTuple):
    """One simulator step: the next state and whether the vehicle rests on the ground."""

    x: tuple[float, ...]
    on_ground: bool


def resting_state(x: Sequence[float], ground_z: float = 0.0) -> tuple[float, ...]:
    """The resting state over ``x``: on the plane, still, roll and pitch levelled, yaw kept."""
    w, qx, qy, qz = x[6:10]
    half_psi = 0.5 * math.atan2(2.0 * (w * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return (float(x[0]), float(x[1]), float(ground_z), 0.0, 0.0, 0.0, math.cos(half_psi), 0.0,
            0.0, math.sin(half_psi), 0.0, 0.0, 0.0, float(x[13]), float(x[14]))


def step(t: float, x: Sequence[float], u: ActuatorCommand,
         params: VehicleParams | ModelConstants, env: Environment = ZERO_ENV,
         dt: float = DT_S, ground_z: float = 0.0, kernel: str = "auto") -> StepResult:
    """``sitl.model.rk4_step`` followed by ground contact at z = ``ground_z`` (module doc);
    ``kernel``: the step's form (``sitl.model.forms``)."""
    c = model_constants(params)
    check_step_size(c, dt)
    return contact(x, forms(kernel).step(x, c, u, env, dt), u, c, env, ground_z)


def contact(x: Sequence[float], xn: tuple[float, ...], u: ActuatorCommand, c: ModelConstants,
            env: Environment, ground_z: float = 0.0) -> StepResult:
    """The ground contact of :func:`step` after its RK4 step ``x`` -> ``xn`` (module doc)."""
    if xn[2] < ground_z:
        return StepResult(xn, False)
    pre = _prepare(u, c, env)
    # A vehicle already on the plane stays where it was (x, y, yaw): lateral forces and yaw
    # moments must not make it creep across the ground one RK4 step at a time.
    base = x if x[2] >= ground_z else xn
    rest = resting_state(base, ground_z)[:13] + xn[13:15]
    if _stage(rest, c, pre)[5] < 0.0:  # net force on the resting vehicle points up: lift-off
        xl = list(xn)
        xl[2] = float(ground_z)
        if xl[5] > 0.0:
            xl[5] = 0.0
        return StepResult(tuple(xl), False)
    return StepResult(rest, True)
