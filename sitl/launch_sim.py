"""The launch world inside the simulator loop: the stepper :class:`sitl.runtime.SimCore` picks at
construction when its scenario has a ``[launch]`` table (``glmav/scenarios/launch.toml``).

It advances the phases of :mod:`sitl.launch` (tube, ballistic, deploying, flying) and, once the
vehicle flies, the normal step with ground contact (:func:`sitl.ground.step`), so a recovered
vehicle can land again. A shot that reaches the ground before it flies stops there (ground
contact of the folded projectile: it comes to rest, rotors at rest; the phase becomes FLYING so
the ground model holds it). The deployment command is HIL_ACTUATOR_CONTROLS.controls[4] > 0.5
(``sitl.wire`` latches it into ``SimCore.deploy``). What an ideal accelerometer reads comes from
:func:`sitl.launch.specific_force_frd` before the vehicle flies (near free fall while ballistic,
the tube's kick while firing) and from :func:`sitl.model.specific_force_frd` afterwards.
"""

from __future__ import annotations

from collections.abc import Sequence

from glmav.signals import ActuatorCommand, Vec3
from sitl import ground, launch, model
from sitl.launch import LaunchMode, LaunchParams, LaunchWorld, Phase
from sitl.model import Environment, ModelConstants


class LaunchStep:
    """The launch stepper of one SimCore: its world, phase and constants (module doc)."""

    def __init__(self, params: LaunchParams, vehicle, kernel: str = "auto") -> None:
        self.kernel = kernel  # the model step's form once it flies (sitl.model.forms)
        self.world: LaunchWorld = LaunchWorld.build(params, vehicle)
        self.c: ModelConstants = model.model_constants(self.world.vehicle)
        self.mode: LaunchMode = launch.initial_mode()

    @property
    def phase(self) -> Phase:
        return self.mode.phase

    def initial_state(self) -> tuple[float, ...]:
        return launch.initial_state(self.world)

    def step(self, t: float, x: Sequence[float], u: ActuatorCommand, env: Environment,
             deploy: bool, dt: float, ground_z: float) -> tuple[tuple[float, ...], bool]:
        """(state, on_ground) at t + dt; the phase advances in ``self.mode``."""
        if self.mode.phase is Phase.FLYING:
            res = ground.step(t, x, u, self.c, env, dt, ground_z, self.kernel)
            return res.x, res.on_ground
        xn, self.mode = launch.step(t, x, self.mode, u, self.world, deploy, env, dt)
        if self.mode.phase is not Phase.TUBE and xn[2] >= ground_z:
            # the ground before (or at the end of) the deployment: at rest there, levelled
            self.mode = LaunchMode(Phase.FLYING, self.mode.t_deploy_s)
            rest = ground.resting_state(xn, ground_z)
            return rest, True
        return xn, False

    def specific_force(self, t: float, x: Sequence[float], u: ActuatorCommand,
                       env: Environment, on_ground: bool) -> Vec3:
        if self.mode.phase is Phase.FLYING:
            return model.specific_force_frd(x, u, self.c, env, on_ground, self.kernel)
        return launch.specific_force_frd(t, x, u, self.world, self.mode, env)
