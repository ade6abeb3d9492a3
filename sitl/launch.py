"""The launch world: tube, ballistic flight with the rotors folded, deployment, then Eq. 1-11.

Same state layout as :mod:`sitl.model` (15 floats: ``p_ned, v_ned, q_wxyz (body FRD -> NED),
omega_frd, Omega1, Omega2``), so the hand-over to the vehicle model is the identity on the state.
Parameters: :class:`LaunchParams` (``sitl/data/launch.toml``, every value with its source or
marked as an assumption); the vehicle is a :class:`glmav.params.VehicleParams` whose rotor lag is
replaced by the launch file's ``rotor_time_constant_s`` when that is > 0 (the rotors spin up from
rest through :mod:`sitl.model`'s rotor lag). Full description: ``docs/launch.md``.

Geometry. The shaft is body z. The nose (rotor hub end) is -z_body, the tail +z_body: fired
upright (elevation 90 deg) the projectile leaves the tube in the hover attitude, and at the peak
of a shot the shaft is horizontal, pitch -90 deg, where the Euler ZYX description is singular.
The line of fire u = (cos e cos az, cos e sin az, -sin e) (NED) is -R e3 in the tube:
Euler (0, -(pi/2 - e), az).

Phases (:class:`Phase`), one pure derivative each, dispatched by :func:`derivative`:

- ``TUBE``: at rest in the tube until ``fire_time_s``, then a constant acceleration
  a = v_exit^2 / (2 L) along the tube and a spin about the shaft growing with the speed (rifling),
  the attitude otherwise held by the tube. Integrated in closed form (:func:`tube_state`), so
  the muzzle state is exact; the step that contains the exit time is split there.
- ``BALLISTIC``: gravity and the projectile's quadratic drag F = -1/2 rho C_D A |V| V, V the air
  velocity of the centre of pressure (body velocity + omega x r_cp - wind), applied at r_cp
  = [0, 0, x_cp] (FRD): its moment r_cp x F makes the shaft weathercock into the flow, and since
  V is taken at the point the force acts on, the aerodynamic power F . V is never positive
  (mechanical energy only decreases in still air). Folded inertia; rotors folded and at rest
  (Omega = 0, no rotor force or moment, the command is ignored).
- ``DEPLOYING``: the arms unfold over ``deploy_duration_s``; with the smoothstep fraction
  s(t) in [0, 1] (zero slope at both ends), the non-gravitational force and the moment are
  (1 - s) x projectile + s x vehicle (the vehicle's from :func:`sitl.model.derivative`: rotor
  thrust Eq. 5 and moments Eq. 10 of the current rotor speeds, drag Eq. 7), the inertia is
  J(s) = J_folded + s (J_deployed - J_folded) and Euler's equation carries the dJ/dt omega term
  (angular momentum is conserved through the unfolding: the shaft spin slows). The rotors follow
  the command through the rotor lag from rest.
- ``FLYING``: exactly :func:`sitl.model.derivative` / :func:`sitl.model.rk4_step`.

At s = 1 the deploying derivative IS the flying one, and at s = 0 its rigid-body part is the
ballistic one, so the hand-over is continuous. External loads F_ext / M_ext of the
:class:`sitl.model.Environment` act unscaled in every phase after the tube; wind enters the drag.

Deployment trigger (``deploy_trigger``): ``"timer"`` (``deploy_timer_s`` after firing) or
``"command"``: the autopilot raises HIL_ACTUATOR_CONTROLS.controls[DEPLOY_CHANNEL] (index 4)
above 0.5 (:func:`deploy_requested`); a request before the muzzle is ignored, one after it latches
(deployment cannot be undone). Phase changes happen at step boundaries (:func:`step`).

Not modelled here: the ground (a shot that lands before deploying just keeps falling; the
scenario's ground contact belongs to the simulator loop), rotor gyroscopic torques (neglected as
in the paper), the tube's recoil and muzzle blast.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Literal, NamedTuple

from glmav import frames
from glmav.config import load_dataclass, require_nonnegative, require_positive
from glmav.params import VehicleParams
from glmav.signals import ActuatorCommand, Vec3
from sitl import model
from sitl.model import DT_S, ZERO3, ZERO_ENV, Environment
from sitl.vehicle import load_true_vehicle

DEPLOY_CHANNEL = 4  # HIL_ACTUATOR_CONTROLS.controls[4] > 0.5 commands the deployment
DEPLOY_THRESHOLD = 0.5


class Phase(enum.IntEnum):
    """Flight phase of the launch world (its integer value is what a truth log records)."""

    TUBE = 0  # in the tube: at rest until fire_time_s, then accelerated to the muzzle
    BALLISTIC = 1  # free flight, rotors folded
    DEPLOYING = 2  # arms unfolding, rotors spinning up
    FLYING = 3  # the Eq. 1-11 vehicle


class LaunchMode(NamedTuple):
    """The discrete part of the launch state: the phase and when deployment started."""

    phase: Phase
    t_deploy_s: float = math.nan  # start of the deployment (NaN before it)


@dataclass(frozen=True)
class LaunchParams:
    """Launch, folded configuration and deployment (``sitl/data/launch.toml`` documents each)."""

    exit_speed_m_s: float
    elevation_deg: float
    azimuth_deg: float
    spin_rate_rad_s: float
    tube_length_m: float
    muzzle_height_m: float
    fire_time_s: float
    drag_coefficient: float
    reference_area_m2: float
    centre_of_pressure_offset_m: float  # along +z_body (aft) from G; > 0 statically stable
    jxx_folded_kg_m2: float
    jyy_folded_kg_m2: float
    jzz_folded_kg_m2: float
    deploy_trigger: Literal["timer", "command"]
    deploy_timer_s: float
    deploy_duration_s: float
    rotor_time_constant_s: float

    def validate(self) -> None:
        require_positive(self, "exit_speed_m_s", "tube_length_m", "reference_area_m2",
                         "jxx_folded_kg_m2", "jyy_folded_kg_m2", "jzz_folded_kg_m2",
                         "deploy_timer_s", "deploy_duration_s")
        require_nonnegative(self, "muzzle_height_m", "fire_time_s", "drag_coefficient",
                            "rotor_time_constant_s")
        if not 0.0 < self.elevation_deg <= 90.0:
            raise ValueError(
                f"key 'elevation_deg': must lie in (0, 90], got {self.elevation_deg!r}")
        if not -360.0 <= self.azimuth_deg <= 360.0:
            raise ValueError(
                f"key 'azimuth_deg': must lie in [-360, 360], got {self.azimuth_deg!r}")
        j = (self.jxx_folded_kg_m2, self.jyy_folded_kg_m2, self.jzz_folded_kg_m2)
        if max(j) > sum(j) - max(j):
            raise ValueError("keys 'j*_folded_kg_m2': violate the triangle inequality of an "
                             "inertia (each must be <= the sum of the other two)")
        if self.deploy_timer_s <= self.tube_time_s:
            raise ValueError(f"key 'deploy_timer_s': must exceed the time in the tube "
                             f"({self.tube_time_s:.4g} s), got {self.deploy_timer_s!r}")

    @property
    def tube_time_s(self) -> float:
        """Time from firing to the muzzle: 2 L / v_exit (constant acceleration)."""
        return 2.0 * self.tube_length_m / self.exit_speed_m_s


def default_launch_path() -> Path:
    """The packaged launch file."""
    return Path(str(resources.files("sitl").joinpath("data", "launch.toml")))


def load_launch(path: str | Path | None = None) -> LaunchParams:
    """Load a launch file strictly (glmav.config); by default ``sitl/data/launch.toml``."""
    return load_dataclass(LaunchParams, default_launch_path() if path is None else path)


@dataclass(frozen=True)
class LaunchWorld:
    """A launch and the vehicle it deploys, with the values derived from them once."""

    launch: LaunchParams
    vehicle: VehicleParams  # the deployed vehicle, with the launch file's rotor lag
    direction_ned: Vec3  # u, the line of fire
    q_tube: tuple[float, float, float, float]  # attitude in the tube before the spin
    p_breech_ned: Vec3  # where the vehicle rests before firing
    accel_m_s2: float  # in the tube
    t_exit_s: float  # time at the muzzle
    k_drag: float  # 1/2 rho C_D A
    j_folded: Vec3
    j_deployed: Vec3
    mass: float
    g: float

    @classmethod
    def build(cls, launch: LaunchParams, vehicle: VehicleParams) -> LaunchWorld:
        if launch.rotor_time_constant_s > 0.0:
            vehicle = dataclasses.replace(vehicle,
                                          rotor_time_constant_s=launch.rotor_time_constant_s)
        e, az = math.radians(launch.elevation_deg), math.radians(launch.azimuth_deg)
        u = (math.cos(e) * math.cos(az), math.cos(e) * math.sin(az), -math.sin(e))
        q = frames.quat_from_euler((0.0, -(0.5 * math.pi - e), az))
        muzzle = (0.0, 0.0, -launch.muzzle_height_m)
        lt = launch.tube_length_m
        return cls(
            launch=launch, vehicle=vehicle, direction_ned=u, q_tube=q,
            p_breech_ned=(muzzle[0] - lt * u[0], muzzle[1] - lt * u[1], muzzle[2] - lt * u[2]),
            accel_m_s2=launch.exit_speed_m_s ** 2 / (2.0 * lt),
            t_exit_s=launch.fire_time_s + launch.tube_time_s,
            k_drag=0.5 * vehicle.air_density_kg_m3 * launch.drag_coefficient
            * launch.reference_area_m2,
            j_folded=(launch.jxx_folded_kg_m2, launch.jyy_folded_kg_m2, launch.jzz_folded_kg_m2),
            j_deployed=(vehicle.jxx_kg_m2, vehicle.jyy_kg_m2, vehicle.jzz_kg_m2),
            mass=vehicle.mass_kg, g=vehicle.gravity_m_s2,
        )


def load_world(launch: str | Path | LaunchParams | None = None,
               vehicle: str | Path | VehicleParams | None = None) -> LaunchWorld:
    """A :class:`LaunchWorld` from files or parameter objects (None: the packaged files)."""
    lp = launch if isinstance(launch, LaunchParams) else load_launch(launch)
    vp = vehicle if isinstance(vehicle, VehicleParams) else load_true_vehicle(vehicle)
    return LaunchWorld.build(lp, vp)


# --- the discrete part ---------------------------------------------------------------------------


def deploy_requested(controls: Sequence[float]) -> bool:
    """True if HIL_ACTUATOR_CONTROLS ``controls`` command the deployment (controls[4] > 0.5)."""
    return len(controls) > DEPLOY_CHANNEL and controls[DEPLOY_CHANNEL] > DEPLOY_THRESHOLD


def initial_mode() -> LaunchMode:
    return LaunchMode(Phase.TUBE)


def initial_state(world: LaunchWorld) -> tuple[float, ...]:
    """At rest in the tube (the state before firing)."""
    return tube_state(0.0, world)


def advance(t: float, mode: LaunchMode, deploy: bool, world: LaunchWorld) -> LaunchMode:
    """The phase at step boundary ``t`` (start of deployment by command or timer; the tube exit
    and the end of the deployment are handled inside :func:`step`). Pure."""
    if mode.phase is not Phase.BALLISTIC:
        return mode
    lp = world.launch
    if lp.deploy_trigger == "command":
        start = deploy
    else:
        start = t >= lp.fire_time_s + lp.deploy_timer_s - 1e-12
    return LaunchMode(Phase.DEPLOYING, t) if start else mode


def deploy_fraction(t: float, mode: LaunchMode, world: LaunchWorld) -> tuple[float, float]:
    """(s, ds/dt): the unfolded fraction, smoothstep s = 3 xi^2 - 2 xi^3 of the elapsed share xi
    of ``deploy_duration_s`` (0 before, 1 after; slope 0 at both ends)."""
    if mode.phase is Phase.FLYING:
        return 1.0, 0.0
    if mode.phase is not Phase.DEPLOYING:
        return 0.0, 0.0
    dur = world.launch.deploy_duration_s
    xi = (t - mode.t_deploy_s) / dur
    if xi <= 0.0:
        return 0.0, 0.0
    if xi >= 1.0:
        return 1.0, 0.0
    return xi * xi * (3.0 - 2.0 * xi), 6.0 * xi * (1.0 - xi) / dur


# --- phase dynamics ------------------------------------------------------------------------------


def tube_state(t: float, world: LaunchWorld) -> tuple[float, ...]:
    """Closed-form state in the tube at time ``t`` (clamped to [0, t_exit]): constant
    acceleration along the line of fire from ``fire_time_s``, shaft spin growing linearly with
    the speed to ``spin_rate_rad_s`` at the muzzle."""
    lp = world.launch
    tau = min(max(t - lp.fire_time_s, 0.0), lp.tube_time_s)
    a, u, p0 = world.accel_m_s2, world.direction_ned, world.p_breech_ned
    s = 0.5 * a * tau * tau
    v = a * tau
    wz = lp.spin_rate_rad_s * tau / lp.tube_time_s
    half = 0.25 * lp.spin_rate_rad_s * tau * tau / lp.tube_time_s  # half the spin angle
    c, sn = math.cos(half), math.sin(half)
    qw, qx, qy, qz = world.q_tube
    return (p0[0] + s * u[0], p0[1] + s * u[1], p0[2] + s * u[2],
            v * u[0], v * u[1], v * u[2],
            qw * c - qz * sn, qx * c + qy * sn, qy * c - qx * sn, qz * c + qw * sn,
            0.0, 0.0, wz, 0.0, 0.0)


def tube_derivative(t: float, x: Sequence[float], world: LaunchWorld) -> tuple[float, ...]:
    """x_dot in the tube (what the sensors see): zero at rest, then the constant acceleration
    along the tube and the spin-up about the shaft."""
    lp = world.launch
    firing = lp.fire_time_s <= t < world.t_exit_s
    a = world.accel_m_s2 if firing else 0.0
    u = world.direction_ned
    qw, qx, qy, qz = x[6:10]
    wz = x[12]
    return (x[3], x[4], x[5], a * u[0], a * u[1], a * u[2],
            -0.5 * qz * wz, 0.5 * qy * wz, -0.5 * qx * wz, 0.5 * qw * wz,
            0.0, 0.0, lp.spin_rate_rad_s / lp.tube_time_s if firing else 0.0, 0.0, 0.0)


def projectile_aero(x: Sequence[float], world: LaunchWorld, wind_ned: Vec3 = ZERO3
                    ) -> tuple[Vec3, Vec3, tuple[float, ...]]:
    """(F_frd, M_frd, R rows) of the folded projectile: F = -1/2 rho C_D A |V| V with V the air
    velocity of the centre of pressure, M = r_cp x F, r_cp = [0, 0, x_cp] (FRD)."""
    rot = frames.quat_rotation_rows(x[6], x[7], x[8], x[9])
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot
    vx, vy, vz = x[3] - wind_ned[0], x[4] - wind_ned[1], x[5] - wind_ned[2]
    c = world.launch.centre_of_pressure_offset_m
    wp, wq = x[10], x[11]
    # body air velocity of the CP: R^T (v - w) + omega x r_cp, omega x [0,0,c] = c [q, -p, 0]
    bx = r00 * vx + r10 * vy + r20 * vz + c * wq
    by = r01 * vx + r11 * vy + r21 * vz - c * wp
    bz = r02 * vx + r12 * vy + r22 * vz
    k = -world.k_drag * math.sqrt(bx * bx + by * by + bz * bz)
    f = (k * bx, k * by, k * bz)
    return f, (-c * f[1], c * f[0], 0.0), rot


def _rigid_body(x: Sequence[float], rot: tuple[float, ...], f_ned: Vec3, gamma: Vec3, j: Vec3,
                jdot: Vec3, world: LaunchWorld, rotor_dot: tuple[float, float]
                ) -> tuple[float, ...]:
    """x_dot of a rigid body with the non-gravitational force ``f_ned`` (NED), moment ``gamma``
    (FRD) and a diagonal inertia ``j`` changing at ``jdot``: J w' = Gamma - w x J w - J' w."""
    wp, wq, wr = x[10], x[11], x[12]
    qw, qx, qy, qz = x[6:10]
    jx, jy, jz = j
    im = 1.0 / world.mass
    return (
        x[3], x[4], x[5],
        f_ned[0] * im, f_ned[1] * im, f_ned[2] * im + world.g,
        0.5 * (-qx * wp - qy * wq - qz * wr),
        0.5 * (qw * wp + qy * wr - qz * wq),
        0.5 * (qw * wq - qx * wr + qz * wp),
        0.5 * (qw * wr + qx * wq - qy * wp),
        (gamma[0] - (jz - jy) * wq * wr - jdot[0] * wp) / jx,
        (gamma[1] - (jx - jz) * wr * wp - jdot[1] * wq) / jy,
        (gamma[2] - (jy - jx) * wp * wq - jdot[2] * wr) / jz,
        rotor_dot[0], rotor_dot[1],
    )


def _to_ned(rot: tuple[float, ...], f: Vec3) -> Vec3:
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot
    return (r00 * f[0] + r01 * f[1] + r02 * f[2], r10 * f[0] + r11 * f[1] + r12 * f[2],
            r20 * f[0] + r21 * f[1] + r22 * f[2])


def ballistic_derivative(t: float, x: Sequence[float], world: LaunchWorld,
                         env: Environment = ZERO_ENV) -> tuple[float, ...]:
    """x_dot of the folded projectile: gravity, drag at the centre of pressure, loads; rotors
    at rest. Pure; time-invariant."""
    f_b, m_b, rot = projectile_aero(x, world, env.wind_ned)
    fn = _to_ned(rot, f_b)
    fe, me = env.force_ned, env.moment_frd
    return _rigid_body(x, rot, (fn[0] + fe[0], fn[1] + fe[1], fn[2] + fe[2]),
                       (m_b[0] + me[0], m_b[1] + me[1], m_b[2] + me[2]),
                       world.j_folded, ZERO3, world, (0.0, 0.0))


def deploying_derivative(t: float, x: Sequence[float], u: ActuatorCommand, world: LaunchWorld,
                         mode: LaunchMode, env: Environment = ZERO_ENV) -> tuple[float, ...]:
    """x_dot while the arms unfold: projectile and vehicle (sitl.model.derivative, Eq. 1-11)
    forces and moments blended by the unfolded fraction s(t), inertia J(s) with its dJ/dt term,
    rotor lag towards the command. Pure."""
    s, sd = deploy_fraction(t, mode, world)
    veh = world.vehicle
    xf = model.derivative(t, x, u, veh, Environment(ZERO3, ZERO3, env.wind_ned))
    f_b, m_b, rot = projectile_aero(x, world, env.wind_ned)
    fp = _to_ned(rot, f_b)
    m_, g = world.mass, world.g
    wp, wq, wr = x[10], x[11], x[12]
    jdx, jdy, jdz = world.j_deployed
    # the vehicle's moment from its Euler equation: Gamma = J w' + w x J w
    gv = (jdx * xf[10] + (jdz - jdy) * wq * wr, jdy * xf[11] + (jdx - jdz) * wr * wp,
          jdz * xf[12] + (jdy - jdx) * wp * wq)
    fv = (m_ * xf[3], m_ * xf[4], m_ * (xf[5] - g))
    fe, me = env.force_ned, env.moment_frd
    r = 1.0 - s
    f_ned = tuple(r * fp[i] + s * fv[i] + fe[i] for i in range(3))
    gamma = tuple(r * m_b[i] + s * gv[i] + me[i] for i in range(3))
    jf = world.j_folded
    jd = world.j_deployed
    j = tuple(jf[i] + s * (jd[i] - jf[i]) for i in range(3))
    jdot = tuple(sd * (jd[i] - jf[i]) for i in range(3))
    return _rigid_body(x, rot, f_ned, gamma, j, jdot, world, (xf[13], xf[14]))  # type: ignore


def derivative(t: float, x: Sequence[float], u: ActuatorCommand, world: LaunchWorld,
               mode: LaunchMode, env: Environment = ZERO_ENV) -> tuple[float, ...]:
    """x_dot = f(t, x, u) of the launch world in phase ``mode.phase`` (module doc). FLYING is
    exactly :func:`sitl.model.derivative`. Pure."""
    phase = mode.phase
    if phase is Phase.FLYING:
        return model.derivative(t, x, u, world.vehicle, env)
    if phase is Phase.DEPLOYING:
        return deploying_derivative(t, x, u, world, mode, env)
    if phase is Phase.BALLISTIC:
        return ballistic_derivative(t, x, world, env)
    return tube_derivative(t, x, world)


def specific_force_frd(t: float, x: Sequence[float], u: ActuatorCommand, world: LaunchWorld,
                       mode: LaunchMode, env: Environment = ZERO_ENV) -> Vec3:
    """What an ideal accelerometer at G reads (FRD, m/s^2): R^T (a - g e3). Near zero in the
    ballistic phase (drag only), -g R^T e3 at rest in the tube, the tube's kick while firing."""
    xd = derivative(t, x, u, world, mode, env)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = frames.quat_rotation_rows(*x[6:10])
    ax, ay, az = xd[3], xd[4], xd[5] - world.g
    return (r00 * ax + r10 * ay + r20 * az, r01 * ax + r11 * ay + r21 * az,
            r02 * ax + r12 * ay + r22 * az)


# --- integration ---------------------------------------------------------------------------------


def rk4_step(t: float, x: Sequence[float], u: ActuatorCommand, world: LaunchWorld,
             mode: LaunchMode, env: Environment = ZERO_ENV, dt: float = DT_S
             ) -> tuple[float, ...]:
    """One classical RK4 step of :func:`derivative` in a held phase, as :func:`sitl.model.rk4_step`
    does it: quaternion renormalised; rotors at rest while BALLISTIC, and with no rotor lag the
    rotor state becomes the clipped command. FLYING is :func:`sitl.model.rk4_step` itself."""
    phase = mode.phase
    veh = world.vehicle
    if phase is Phase.FLYING:
        return model.rk4_step(t, x, u, veh, env, dt)
    if phase is Phase.TUBE:
        raise ValueError("the tube phase is integrated in closed form (tube_state), not by RK4")
    c = model.model_constants(veh)
    if phase is Phase.DEPLOYING:
        model.check_step_size(c, dt)
    h = 0.5 * dt
    k1 = derivative(t, x, u, world, mode, env)
    k2 = derivative(t + h, [a + h * b for a, b in zip(x, k1, strict=True)], u, world, mode, env)
    k3 = derivative(t + h, [a + h * b for a, b in zip(x, k2, strict=True)], u, world, mode, env)
    k4 = derivative(t + dt, [a + dt * b for a, b in zip(x, k3, strict=True)], u, world, mode,
                    env)
    s6 = dt / 6.0
    xn = [a + s6 * (b1 + 2.0 * (b2 + b3) + b4)
          for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4, strict=True)]
    qw, qx, qy, qz = xn[6:10]
    n = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    xn[6:10] = (qw * n, qx * n, qy * n, qz * n)
    if phase is Phase.BALLISTIC:
        xn[13] = xn[14] = 0.0
    elif c.tau_s == 0.0:
        xn[13], xn[14] = model.clip_command(u, c)[:2]
    return tuple(xn)


def step(t: float, x: Sequence[float], mode: LaunchMode, u: ActuatorCommand, world: LaunchWorld,
         deploy: bool = False, env: Environment = ZERO_ENV, dt: float = DT_S
         ) -> tuple[tuple[float, ...], LaunchMode]:
    """Advance the launch world from ``t`` to ``t + dt``: (state, mode) at ``t + dt``.

    ``deploy`` is the autopilot's deployment command of this step (:func:`deploy_requested`).
    The phase changes at the step start (deployment by command or timer, :func:`advance`); the
    step holding the muzzle exit is split at it (closed-form tube, then RK4 ballistic); the
    deployment ends at the first boundary at or after ``t_deploy + deploy_duration_s`` (the
    deploying derivative equals the flying one from then on, so nothing jumps)."""
    mode = advance(t, mode, deploy, world)
    if mode.phase is Phase.TUBE:
        t1 = t + dt
        if t1 < world.t_exit_s - 1e-12:
            return tube_state(t1, world), mode
        mode = LaunchMode(Phase.BALLISTIC)
        x_exit = tube_state(world.t_exit_s, world)
        rest = t1 - world.t_exit_s
        if rest <= 1e-12:
            return x_exit, mode
        return rk4_step(world.t_exit_s, x_exit, u, world, mode, env, rest), mode
    xn = rk4_step(t, x, u, world, mode, env, dt)
    if (mode.phase is Phase.DEPLOYING
            and t + dt >= mode.t_deploy_s + world.launch.deploy_duration_s - 1e-12):
        mode = LaunchMode(Phase.FLYING, mode.t_deploy_s)
    return xn, mode
