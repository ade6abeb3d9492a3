"""Full 6-DOF GLMAV model (paper Eq. 1-11, Table 1): pure derivative, fixed-step RK4.

State ``x`` (15 floats, a tuple): ``p_ned (3), v_ned (3), q_wxyz (4, body FRD -> NED),
omega_frd (3), Omega1, Omega2`` (actual rotor speeds, rad/s). Input ``u`` =
:class:`glmav.signals.ActuatorCommand`, clipped to the :class:`VehicleParams` limits
(:func:`clip_command`). Environment held over a step: :class:`Environment` (F_ext inertial NED [N],
M_ext body FRD [N m], wind V_w inertial NED [m/s]).

Model, one function per equation: thrust with its lateral components T_x, T_y (Eq. 5,
:func:`rotor_thrust`), air velocity (Eq. 6, :func:`air_velocity`), drag (Eq. 7,
:func:`aerodynamic_force`), gravity (Eq. 8, :func:`gravity_body`), total force (Eq. 9,
:func:`total_force`), rotor moments (Eq. 10, :func:`rotor_moments`), total moment (Eq. 11,
:func:`total_moment`); rigid body Eq. 1 with Euler's equation including the gyroscopic term
-omega x J omega, and the attitude kinematics of Eq. 3 in quaternion form (q_dot = q * [0, omega]
/ 2; the quaternion is renormalised after every step), in :func:`derivative`. The rotor
gyroscopic torque is neglected, as in the paper (no rotor inertia in Table 1).

Rotor downwash V_r (Eq. 6), ``params.downwash_model``:

- ``"momentum"``: V_r = [0, 0, v_i] in FRD (the wash blows down the body), v_i =
  sqrt(|T_z| / (2 rho S_prop)) from momentum theory over the rotor disc. Table 1's alpha and beta
  are NET coefficients identified on the whole vehicle in hover: they already contain the
  still-air download of the rotor wash on the body. The model therefore applies
  f_w(V) - f_w(V_r), i.e. only what wind and motion change: exactly zero in still-air hover, while
  V_r still raises ||V|| and so the lateral drag in a side wind.
- ``"none"``: V_r = 0 and the drag is f_w(V) itself.

Rotor lag: with ``rotor_time_constant_s`` tau > 0 the rotor states follow the clipped command as
Omega_dot = (Omega_cmd - Omega) / tau (integrated by RK4; dt must stay below 2.5 tau). With tau = 0
the rotor state IS the clipped command: :func:`derivative` ignores x's rotor entries and returns 0
for them, and :func:`rk4_step` writes the command into the next state.

Ground contact lives in :mod:`sitl.ground` (``step``: this RK4 step plus a ground plane).

Hot path: plain Python floats and tuples (numpy on 3-vectors costs ~1 us a call). Everything
constant over the four RK4 stages is prepared once per step (:func:`_prepare`): clipped command,
sin/cos of the swashplate angles, and with tau = 0 the thrust, moment, downwash and its drag. Eq. 5
and Eq. 10 are linear in Omega_i^2, so with tau > 0 the step evaluates them once on unit squared
speeds and the stages scale those columns. Derived constants live in :class:`ModelConstants`,
computed once per :class:`VehicleParams` (:func:`model_constants`); every public function takes
either.

Two forms (docs/architecture.md, "Twins"): this module is the reference
(:func:`reference_step`, :func:`reference_specific_force`); :mod:`sitl.model_kernel` is the same
arithmetic in the same order compiled (:func:`compiled_step`, :func:`compiled_specific_force`),
~2.5 us a step against ~20 us here, held to the reference float for float
(``tests/twins/test_model_kernel.py``). ``kernel="auto" | "compiled" | "reference"``
(:func:`glmav.jit.choose`) picks one: :func:`forms`, and the ``kernel`` argument of
:func:`rk4_step`, :func:`specific_force_frd`, :func:`sitl.ground.step` and SimCore.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

from glmav import frames, jit
from glmav.params import VehicleParams
from glmav.rotor import rotor_moments_eq10, rotor_thrust_eq5
from glmav.signals import ActuatorCommand, Vec3
from sitl import model_kernel

STATE_SIZE = 15
DT_S = 1e-3  # default step, 1 kHz
ZERO3: Vec3 = (0.0, 0.0, 0.0)
# RK4 on the rotor lag is stable for dt/tau < 2.785; keep a margin.
_MAX_DT_OVER_TAU = 2.5


class Environment(NamedTuple):
    """Held over one step: F_ext (inertial NED, N), M_ext (body FRD, N m), wind V_w (NED, m/s)."""

    force_ned: Vec3 = ZERO3
    moment_frd: Vec3 = ZERO3
    wind_ned: Vec3 = ZERO3


ZERO_ENV = Environment()


@dataclass(frozen=True, slots=True)
class ModelConstants:
    """Values derived once from :class:`VehicleParams` (never typed in by hand)."""

    params: VehicleParams
    kx: float  # rho S_c C_x / 2 (Eq. 7)
    ky: float  # rho S_c C_y / 2
    kz: float  # rho S_s C_z / 2
    downwash_k: float  # 1 / (2 rho S_prop); 0 with downwash_model "none"
    mass: float
    inv_mass: float
    g: float
    weight: float  # m g
    jxx: float
    jyy: float
    jzz: float
    ex: float  # (Jyy - Jzz) / Jxx: Euler's equation, p_dot = ex q r + L / Jxx
    ey: float  # (Jzz - Jxx) / Jyy
    ez: float  # (Jxx - Jyy) / Jzz
    inv_jxx: float
    inv_jyy: float
    inv_jzz: float
    tau_s: float  # rotor time constant; 0 = instantaneous
    inv_tau: float
    o1_min: float
    o1_max: float
    o2_min: float
    o2_max: float
    delta_max: float
    # the same values as the compiled step takes them (sitl.model_kernel.constants), derived
    kernel: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "kernel", model_kernel.constants(self))

    @classmethod
    def from_params(cls, p: VehicleParams) -> ModelConstants:
        half_rho = 0.5 * p.air_density_kg_m3
        tau = p.rotor_time_constant_s
        return cls(
            params=p,
            kx=half_rho * p.cylinder_area_sc_m2 * p.cx_drag,
            ky=half_rho * p.cylinder_area_sc_m2 * p.cy_drag,
            kz=half_rho * p.half_sphere_area_ss_m2 * p.cz_drag,
            downwash_k=(
                1.0 / (2.0 * p.air_density_kg_m3 * p.rotor_disc_area_sprop_m2)
                if p.downwash_model == "momentum" else 0.0
            ),
            mass=p.mass_kg,
            inv_mass=1.0 / p.mass_kg,
            g=p.gravity_m_s2,
            weight=p.mass_kg * p.gravity_m_s2,
            jxx=p.jxx_kg_m2,
            jyy=p.jyy_kg_m2,
            jzz=p.jzz_kg_m2,
            ex=(p.jyy_kg_m2 - p.jzz_kg_m2) / p.jxx_kg_m2,
            ey=(p.jzz_kg_m2 - p.jxx_kg_m2) / p.jyy_kg_m2,
            ez=(p.jxx_kg_m2 - p.jyy_kg_m2) / p.jzz_kg_m2,
            inv_jxx=1.0 / p.jxx_kg_m2,
            inv_jyy=1.0 / p.jyy_kg_m2,
            inv_jzz=1.0 / p.jzz_kg_m2,
            tau_s=tau,
            inv_tau=1.0 / tau if tau > 0.0 else 0.0,
            o1_min=p.omega1_min_rad_s,
            o1_max=p.omega1_max_rad_s,
            o2_min=p.omega2_min_rad_s,
            o2_max=p.omega2_max_rad_s,
            delta_max=p.delta_max_rad,
        )


_CACHE: dict[int, tuple[VehicleParams, ModelConstants]] = {}


def model_constants(params: VehicleParams | ModelConstants) -> ModelConstants:
    """The :class:`ModelConstants` of ``params`` (cached by identity; a ModelConstants passes)."""
    if params.__class__ is ModelConstants:
        return params  # type: ignore[return-value]
    hit = _CACHE.get(id(params))
    if hit is not None and hit[0] is params:
        return hit[1]
    c = ModelConstants.from_params(params)  # type: ignore[arg-type]
    if len(_CACHE) >= 64:
        _CACHE.clear()
    _CACHE[id(params)] = (params, c)  # the stored reference keeps id(params) from being reused
    return c


def clip_command(u: ActuatorCommand, params: VehicleParams | ModelConstants) -> ActuatorCommand:
    """``u`` clipped to the actuator limits (rotor speed ranges, |delta| <= delta_max)."""
    c = model_constants(params)
    o1, o2, dx, dy = u
    dm = c.delta_max
    return ActuatorCommand(
        c.o1_min if o1 < c.o1_min else (c.o1_max if o1 > c.o1_max else float(o1)),
        c.o2_min if o2 < c.o2_min else (c.o2_max if o2 > c.o2_max else float(o2)),
        -dm if dx < -dm else (dm if dx > dm else float(dx)),
        -dm if dy < -dm else (dm if dy > dm else float(dy)),
    )


def hover_command(params: VehicleParams | ModelConstants) -> ActuatorCommand:
    """Still-air hover: Omega = ``VehicleParams.hover_omegas()`` (T_z = -m g, N = 0), delta = 0."""
    w1, w2 = model_constants(params).params.hover_omegas()
    return ActuatorCommand(w1, w2, 0.0, 0.0)


# --- the paper's equations --------------------------------------------------------------------


def rotor_thrust(omega1: float, omega2: float, delta_cx: float, delta_cy: float,
                 params: VehicleParams | ModelConstants) -> Vec3:
    """Rotor thrust T = [T_x, T_y, T_z] in FRD (paper Eq. 5, :func:`glmav.rotor.rotor_thrust_eq5`
    of the true vehicle), lateral components included."""
    return rotor_thrust_eq5(omega1, omega2, delta_cx, delta_cy, model_constants(params).params)


def rotor_moments(omega1: float, omega2: float, delta_cx: float, delta_cy: float,
                  params: VehicleParams | ModelConstants) -> Vec3:
    """Rotor moments tau = [L, M, N] in FRD (paper Eq. 10, :func:`glmav.rotor.rotor_moments_eq10`
    of the true vehicle); T_x = -M/d, T_y = L/d."""
    return rotor_moments_eq10(omega1, omega2, delta_cx, delta_cy, model_constants(params).params)


def downwash_velocity(t_z: float, params: VehicleParams | ModelConstants) -> Vec3:
    """Rotor downwash V_r of Eq. 6 in FRD: [0, 0, sqrt(|T_z| / (2 rho S_prop))] (module doc)."""
    k = model_constants(params).downwash_k
    return (0.0, 0.0, math.sqrt(abs(t_z) * k)) if k else ZERO3


def air_velocity(v_r: Vec3, v_b: Vec3, v_w: Vec3) -> Vec3:
    """Air velocity relative to the body, V = V_r - V_b + V_w, all in FRD (paper Eq. 6)."""
    return (v_r[0] - v_b[0] + v_w[0], v_r[1] - v_b[1] + v_w[1], v_r[2] - v_b[2] + v_w[2])


def aerodynamic_force(v_air: Vec3, params: VehicleParams | ModelConstants) -> Vec3:
    """Body drag f_w = rho/2 [S_c C_x V_x, S_c C_y V_y, S_s C_z V_z] ||V|| in FRD (paper Eq. 7)."""
    c = model_constants(params)
    vx, vy, vz = v_air
    n = math.sqrt(vx * vx + vy * vy + vz * vz)
    return (c.kx * vx * n, c.ky * vy * n, c.kz * vz * n)


def gravity_body(q_wxyz: Sequence[float], params: VehicleParams | ModelConstants) -> Vec3:
    """Gravity in FRD, f_g = R^T [0, 0, m g] (paper Eq. 8), R = R(q) body -> NED."""
    mg = model_constants(params).weight
    w, x, y, z = q_wxyz
    s = 2.0 * mg / (w * w + x * x + y * y + z * z)
    return (s * (x * z - w * y), s * (y * z + w * x), mg - s * (x * x + y * y))


def total_force(thrust: Vec3, f_g: Vec3, f_ext: Vec3) -> Vec3:
    """Total body force f = T + f_g + f_ext in FRD (paper Eq. 9)."""
    return (thrust[0] + f_g[0] + f_ext[0], thrust[1] + f_g[1] + f_ext[1],
            thrust[2] + f_g[2] + f_ext[2])


def total_moment(tau: Vec3, m_ext: Vec3) -> Vec3:
    """Total body moment Gamma = tau + M_ext in FRD (paper Eq. 11)."""
    return (tau[0] + m_ext[0], tau[1] + m_ext[1], tau[2] + m_ext[2])


# --- integration ------------------------------------------------------------------------------


def _prepare_command(u: ActuatorCommand, c: ModelConstants) -> tuple:
    """The part of :func:`_prepare` that depends on the command only."""
    o1, o2, dx, dy = clip_command(u, c)
    if c.tau_s > 0.0:
        cols = (rotor_thrust(1.0, 0.0, dx, dy, c), rotor_thrust(0.0, 1.0, dx, dy, c),
                rotor_moments(1.0, 0.0, dx, dy, c), rotor_moments(0.0, 1.0, dx, dy, c))
        return (o1, o2, None, None, None, None, cols)
    thrust = rotor_thrust(o1, o2, dx, dy, c)
    v_r = downwash_velocity(thrust[2], c)
    return (o1, o2, thrust, rotor_moments(o1, o2, dx, dy, c), v_r, aerodynamic_force(v_r, c),
            None)


# (u, c, _prepare_command(u, c)) of the last call, u an immutable tuple: the simulator asks twice
# for the same command object (the RK4 step, then the next step's accelerometer). Identity, not
# equality (-0.0 == 0.0); the entry keeps u alive, so its id cannot be reused; one assignment.
_LAST_COMMAND: tuple = (None, None, None)
_IMMUTABLE = (ActuatorCommand, tuple)


def _prepare(u: ActuatorCommand, c: ModelConstants, env: Environment) -> tuple:
    """Everything constant over the four RK4 stages of one step."""
    global _LAST_COMMAND
    last_u, last_c, pc = _LAST_COMMAND
    if last_u is not u or last_c is not c:
        pc = _prepare_command(u, c)
        if u.__class__ in _IMMUTABLE:
            _LAST_COMMAND = (u, c, pc)
    o1, o2, thrust, tau, v_r, f_wr, cols = pc
    f_ext = env.force_ned if any(env.force_ned) else None
    wind = env.wind_ned if any(env.wind_ned) else None
    m_ext = env.moment_frd
    if cols is not None:
        return (o1, o2, None, None, None, None, cols, m_ext, f_ext, wind)
    return (o1, o2, thrust, total_moment(tau, m_ext), v_r, f_wr, None, m_ext, f_ext, wind)


def _stage(x: Sequence[float], c: ModelConstants, pre: tuple) -> tuple[float, ...]:
    """x_dot at ``x`` (Eq. 1, Eq. 3 in quaternion form) for prepared inputs ``pre``."""
    _, _, _, vx, vy, vz, qw, qx, qy, qz, wp, wq, wr, o1, o2 = x
    cmd1, cmd2, thrust, gamma, v_r, f_wr, cols, m_ext, f_ext, wind = pre
    if cols is None:
        do1 = do2 = 0.0
    else:  # rotor lag: Eq. 5 / Eq. 10 columns scaled by the current Omega_i^2
        w1, w2 = o1 * o1, o2 * o2
        a1, a2, b1, b2 = cols
        thrust = (a1[0] * w1 + a2[0] * w2, a1[1] * w1 + a2[1] * w2, a1[2] * w1 + a2[2] * w2)
        gamma = total_moment(
            (b1[0] * w1 + b2[0] * w2, b1[1] * w1 + b2[1] * w2, b1[2] * w1 + b2[2] * w2), m_ext)
        v_r = downwash_velocity(thrust[2], c)
        f_wr = aerodynamic_force(v_r, c)
        do1 = (cmd1 - o1) * c.inv_tau
        do2 = (cmd2 - o2) * c.inv_tau
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = frames.quat_rotation_rows(qw, qx, qy, qz)
    v_b = (r00 * vx + r10 * vy + r20 * vz, r01 * vx + r11 * vy + r21 * vz,
           r02 * vx + r12 * vy + r22 * vz)
    if wind is None:
        v_w = ZERO3
    else:
        nx, ny, nz = wind
        v_w = (r00 * nx + r10 * ny + r20 * nz, r01 * nx + r11 * ny + r21 * nz,
               r02 * nx + r12 * ny + r22 * nz)
    f_w = aerodynamic_force(air_velocity(v_r, v_b, v_w), c)
    if f_ext is None:
        f_ext_b = (f_w[0] - f_wr[0], f_w[1] - f_wr[1], f_w[2] - f_wr[2])
    else:
        nx, ny, nz = f_ext
        f_ext_b = (f_w[0] - f_wr[0] + r00 * nx + r10 * ny + r20 * nz,
                   f_w[1] - f_wr[1] + r01 * nx + r11 * ny + r21 * nz,
                   f_w[2] - f_wr[2] + r02 * nx + r12 * ny + r22 * nz)
    fx, fy, fz = total_force(thrust, gravity_body((qw, qx, qy, qz), c), f_ext_b)
    im = c.inv_mass
    gl, gm, gn = gamma
    return (
        vx, vy, vz,
        (r00 * fx + r01 * fy + r02 * fz) * im,
        (r10 * fx + r11 * fy + r12 * fz) * im,
        (r20 * fx + r21 * fy + r22 * fz) * im,
        0.5 * (-qx * wp - qy * wq - qz * wr),
        0.5 * (qw * wp + qy * wr - qz * wq),
        0.5 * (qw * wq - qx * wr + qz * wp),
        0.5 * (qw * wr + qx * wq - qy * wp),
        c.ex * wq * wr + gl * c.inv_jxx,
        c.ey * wr * wp + gm * c.inv_jyy,
        c.ez * wp * wq + gn * c.inv_jzz,
        do1, do2,
    )


def derivative(t: float, x: Sequence[float], u: ActuatorCommand,
               params: VehicleParams | ModelConstants,
               env: Environment = ZERO_ENV) -> tuple[float, ...]:
    """x_dot = f(t, x, u): rigid body (paper Eq. 1, Euler's equation with the gyroscopic term
    -omega x J omega) and attitude kinematics (Eq. 3 in quaternion form, q_dot = q * [0, omega]/2),
    forces Eq. 5-9, moments Eq. 10-11. Pure; time-invariant (``t`` kept for the signature)."""
    c = model_constants(params)
    return _stage(x, c, _prepare(u, c, env))


def _rk4(x: Sequence[float], c: ModelConstants, pre: tuple, dt: float) -> tuple[float, ...]:
    h = 0.5 * dt
    k1 = _stage(x, c, pre)
    k2 = _stage([a + h * b for a, b in zip(x, k1, strict=True)], c, pre)
    k3 = _stage([a + h * b for a, b in zip(x, k2, strict=True)], c, pre)
    k4 = _stage([a + dt * b for a, b in zip(x, k3, strict=True)], c, pre)
    h = dt / 6.0
    xn = [a + h * (b1 + 2.0 * (b2 + b3) + b4)
          for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4, strict=True)]
    qw, qx, qy, qz = xn[6:10]
    n = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    xn[6:10] = (qw * n, qx * n, qy * n, qz * n)
    if pre[6] is None:  # no rotor lag: the rotor state is the clipped command
        xn[13], xn[14] = pre[0], pre[1]
    return tuple(xn)


# --- the two forms of the step: this module's reference, sitl.model_kernel's compiled one ----

def reference_step(x: Sequence[float], c: ModelConstants, u: ActuatorCommand,
                   env: Environment, dt: float) -> tuple[float, ...]:
    """One RK4 step with ``u`` and ``env`` held (no ground, no step-size check): the
    reference, this module's functions."""
    return _rk4(x, c, _prepare(u, c, env), dt)


def compiled_step(x: Sequence[float], c: ModelConstants, u: ActuatorCommand,
                  env: Environment, dt: float) -> tuple[float, ...]:
    """:func:`reference_step` compiled (:func:`sitl.model_kernel.step`): the same floats."""
    return model_kernel.step(x if x.__class__ is tuple else tuple(x), c.kernel, u, env, dt)


def reference_specific_force(x: Sequence[float], u: ActuatorCommand, c: ModelConstants,
                             env: Environment, on_ground: bool) -> Vec3:
    """What an ideal accelerometer at G measures (:func:`specific_force_frd`): the reference."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = frames.quat_rotation_rows(x[6], x[7], x[8], x[9])
    if on_ground:
        ax = ay = az = 0.0
    else:
        xdot = _stage(x, c, _prepare(u, c, env))
        ax, ay, az = xdot[3], xdot[4], xdot[5]
    az -= c.g
    return (r00 * ax + r10 * ay + r20 * az, r01 * ax + r11 * ay + r21 * az,
            r02 * ax + r12 * ay + r22 * az)


def compiled_specific_force(x: Sequence[float], u: ActuatorCommand, c: ModelConstants,
                            env: Environment, on_ground: bool) -> Vec3:
    """:func:`reference_specific_force` compiled (:func:`sitl.model_kernel.specific_force`)."""
    return model_kernel.specific_force(x if x.__class__ is tuple else tuple(x), c.kernel, u,
                                       env, on_ground)


class StepForms(NamedTuple):
    """The step and the accelerometer of one form (``kernel``): what :func:`forms` returns."""

    kernel: str  # 'compiled' or 'reference'
    step: Callable
    specific_force: Callable


_BY_FORM = {"compiled": StepForms("compiled", compiled_step, compiled_specific_force),
            "reference": StepForms("reference", reference_step, reference_specific_force)}
# every word of the switch, decided once (a dict lookup per step, not a choose call)
_FORMS = {k: _BY_FORM[jit.choose(k)] for k in jit.KERNEL_CHOICES}


def forms(kernel: str = "auto") -> StepForms:
    """The step the simulator runs: ``kernel`` ``'auto'`` or ``'compiled'`` (the compiled
    twin, the same floats: tests/twins/test_model_kernel.py) or ``'reference'``
    (:func:`glmav.jit.choose`; another word is its ValueError)."""
    f = _FORMS.get(kernel)
    if f is None:
        jit.choose(kernel)  # raises, naming the choices
    return f


def load_kernels(params: VehicleParams | ModelConstants, kernel: str = "auto") -> None:
    """Load the compiled step now (compile it, on a first run: seconds): a lockstep simulator
    calls this before it serves, so that no step waits for numba while the autopilot's link
    timeout runs. Pure (nothing kept but numba's own cache); nothing to do for the reference."""
    f = forms(kernel)
    if f.kernel == "compiled":
        c = model_constants(params)
        x = initial_state((0.0, 0.0, -1.0), ZERO3, ZERO3, ZERO3, c)
        u = hover_command(c)
        f.step(x, c, u, ZERO_ENV, DT_S)
        f.specific_force(x, u, c, ZERO_ENV, False)


def rk4_step(t: float, x: Sequence[float], u: ActuatorCommand,
             params: VehicleParams | ModelConstants, env: Environment = ZERO_ENV,
             dt: float = DT_S, kernel: str = "auto") -> tuple[float, ...]:
    """One classical RK4 step of :func:`derivative` with ``u`` and ``env`` held; no ground.

    The quaternion is renormalised; with no rotor lag the rotor entries become the clipped
    command. Raises ValueError if dt is too long for the rotor lag (dt > 2.5 tau). ``kernel``:
    which form (:func:`forms`)."""
    c = model_constants(params)
    check_step_size(c, dt)
    return forms(kernel).step(x, c, u, env, dt)


def _check_rotor_step(inv_tau: float, tau: float, dt: float) -> None:
    """The rule of both checks below: RK4 needs dt <= 2.5 tau (1 / tau = 0: no rotor lag)."""
    if inv_tau * dt > _MAX_DT_OVER_TAU:
        raise ValueError(f"dt = {dt} s is too long for rotor_time_constant_s = {tau} s")


def check_step_size(c: ModelConstants, dt: float) -> None:
    """Raise ValueError if ``dt`` is too long for the rotor lag (RK4 needs dt <= 2.5 tau)."""
    _check_rotor_step(c.inv_tau, c.tau_s, dt)


def check_vehicle_step_size(p: VehicleParams, dt: float) -> None:
    """``check_step_size(model_constants(p), dt)`` without building the constants (the same
    1 / tau as :meth:`ModelConstants.from_params`)."""
    tau = p.rotor_time_constant_s
    _check_rotor_step(1.0 / tau if tau > 0.0 else 0.0, tau, dt)


def specific_force_frd(x: Sequence[float], u: ActuatorCommand,
                       params: VehicleParams | ModelConstants, env: Environment = ZERO_ENV,
                       on_ground: bool = False, kernel: str = "auto") -> Vec3:
    """What an ideal accelerometer at G measures, FRD (m/s^2): the non-gravitational force / m,
    (T + f_ext) / m = R^T (a - g e3). On the ground the reaction cancels everything: -g R^T e3,
    [0, 0, -g] when level. ``kernel``: which form (:func:`forms`)."""
    return forms(kernel).specific_force(x, u, model_constants(params), env, on_ground)


# --- state helpers ----------------------------------------------------------------------------


def initial_state(p_ned: Sequence[float], v_ned: Sequence[float], eta: Sequence[float],
                  omega: Sequence[float], params: VehicleParams | ModelConstants,
                  hover_rotors: bool = True) -> tuple[float, ...]:
    """State tuple from position, velocity (NED), Euler ZYX angles and body rates (FRD); rotors at
    the hover speeds, or at their lower limits (stopped by default) if ``hover_rotors`` is False."""
    c = model_constants(params)
    rotors = c.params.hover_omegas() if hover_rotors else (c.o1_min, c.o2_min)
    q = frames.quat_from_euler([float(a) for a in eta])
    vals = (*p_ned, *v_ned, *q, *omega, *rotors)
    if len(vals) != STATE_SIZE:
        raise ValueError(f"expected 3-vectors for p, v, eta, omega; got {len(vals) - 6} floats")
    return tuple(float(a) for a in vals)


def unpack(x: Sequence[float]) -> tuple[Vec3, Vec3, tuple[float, float, float, float], Vec3,
                                        tuple[float, float]]:
    """(p_ned, v_ned, q_wxyz, omega_frd, (Omega1, Omega2)) of a state."""
    return (tuple(x[0:3]), tuple(x[3:6]), tuple(x[6:10]), tuple(x[10:13]),  # type: ignore
            tuple(x[13:15]))


def euler(x: Sequence[float]) -> Vec3:
    """Euler ZYX angles (phi, theta, psi) of a state's attitude (glmav.frames.euler_from_quat)."""
    phi, theta, psi = frames.euler_from_quat(x[6:10])
    return float(phi), float(theta), float(psi)
