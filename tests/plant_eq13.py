"""Test-only plant: the control-design model Eq. 13 (plus optional lateral rotor thrust), RK4.

State x = (p (3), v (3), eta (3), omega (3)), NED / FRD / Euler ZYX, plain floats. Inputs are
T_z and tau = (L, M, N) held over a step; loads F_ext (inertial, N) and M_ext (body, N m) are
functions of time evaluated at the RK4 stages. ``lateral`` adds the rotor force Eq. 13 neglects,
R (T_x, T_y, 0) with (T_x, T_y) = (-M/d, L/d) (ERRATA), as the full simulator does.

Two drivers: :func:`simulate_discrete` runs a :class:`autopilot.control.controller.Controller` at
its rate (one RK4 step per control period, zero-order hold), :func:`simulate_continuous` integrates
plant + (T_z, T_z') + the continuous state-feedback law together (RK4 on the joint state), for
the exact-cancellation tests.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from autopilot.control.allocation import forward_exact
from glmav.params import VehicleParams
from glmav.signals import Measurement, Reference

Vec = tuple[float, ...]
LoadFn = Callable[[float], tuple[Vec, Vec]]


def no_loads(t: float) -> tuple[Vec, Vec]:
    return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)


def scenario2_loads(t: float) -> tuple[Vec, Vec]:
    """Paper Eq. 47: F = 1 + 0.2 sin(0.5 t) N per inertial axis, M = 1.5 + 0.3 sin(0.5 t) mN m."""
    f = 1.0 + 0.2 * math.sin(0.5 * t)
    mm = 1e-3 * (1.5 + 0.3 * math.sin(0.5 * t))
    return (f, f, f), (mm, mm, mm)


def derivative(x: Vec, tz: float, tau: Vec, f_ext: Vec, m_ext: Vec, vp: VehicleParams,
               lateral: tuple[float, float] = (0.0, 0.0)) -> Vec:
    """Eq. 13: p' = v, v' = (T_z R e3 + m g e3 + F)/m, eta' = Q w, w' = J^-1(-w x Jw + tau + M)."""
    _, _, _, vx, vy, vz, ph, th, ps, wx, wy, wz = x
    m, g = vp.mass_kg, vp.gravity_m_s2
    jx, jy, jz = vp.jxx_kg_m2, vp.jyy_kg_m2, vp.jzz_kg_m2
    cf, sf = math.cos(ph), math.sin(ph)
    ct, st = math.cos(th), math.sin(th)
    cp, sp = math.cos(ps), math.sin(ps)
    r = (ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp,
         ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp,
         -st, sf * ct, cf * ct)
    bx, by, bz = lateral[0], lateral[1], tz
    ax = (r[0] * bx + r[1] * by + r[2] * bz + f_ext[0]) / m
    ay = (r[3] * bx + r[4] * by + r[5] * bz + f_ext[1]) / m
    az = (r[6] * bx + r[7] * by + r[8] * bz + f_ext[2]) / m + g
    tt = st / ct
    phd = wx + sf * tt * wy + cf * tt * wz
    thd = cf * wy - sf * wz
    psd = (sf * wy + cf * wz) / ct
    wxd = (-(jz - jy) * wy * wz + tau[0] + m_ext[0]) / jx
    wyd = (-(jx - jz) * wz * wx + tau[1] + m_ext[1]) / jy
    wzd = (-(jy - jx) * wx * wy + tau[2] + m_ext[2]) / jz
    return (vx, vy, vz, ax, ay, az, phd, thd, psd, wxd, wyd, wzd)


def _axpy(x: Vec, k: Vec, h: float) -> Vec:
    return tuple(a + h * b for a, b in zip(x, k, strict=True))


def rk4(f: Callable[[float, Vec], Vec], t: float, x: Vec, h: float) -> Vec:
    """One classical RK4 step of x' = f(t, x)."""
    k1 = f(t, x)
    k2 = f(t + 0.5 * h, _axpy(x, k1, 0.5 * h))
    k3 = f(t + 0.5 * h, _axpy(x, k2, 0.5 * h))
    k4 = f(t + h, _axpy(x, k3, h))
    return tuple(a + h / 6.0 * (b + 2.0 * c + 2.0 * d + e)
                 for a, b, c, d, e in zip(x, k1, k2, k3, k4, strict=True))


def measure(t: float, x: Vec) -> Measurement:
    return Measurement(t, tuple(x[0:3]), tuple(x[3:6]), tuple(x[6:9]), tuple(x[9:12]))


def hover_state(p: Vec = (0.0, 0.0, -100.0), psi: float = 0.0) -> Vec:
    return tuple(p) + (0.0, 0.0, 0.0, 0.0, 0.0, psi, 0.0, 0.0, 0.0)


def simulate_discrete(ctrl, x0: Vec, t_end: float, ref_fn: Callable[[float], Reference],
                      loads: LoadFn = no_loads, lateral: bool = False,
                      noise: Callable[[Measurement], Measurement] | None = None,
                      record: Callable | None = None) -> dict[str, np.ndarray]:
    """Run ``ctrl`` at its rate on the Eq. 13 plant (truth ``ctrl.params``), RK4 per period.

    Returns arrays t (n), x (n, 12), ref_p (n, 3), ref_psi (n), tz (n), singular (n), and the
    controller outputs r_p (n, 3), r_psi (n), phi_p_hat (n, 3) of each update.
    """
    vp = ctrl.params
    dt = ctrl.dt
    steps = int(round(t_end / dt))
    x = tuple(x0)
    ref = ref_fn(0.0)
    meas = measure(0.0, x)
    st = ctrl.initial_state(noise(meas) if noise else meas, ref)
    out = {k: [] for k in ("t", "x", "ref_p", "ref_psi", "tz", "singular", "r_p", "r_psi",
                           "phi_p_hat", "sat")}
    d = vp.rotor2_offset_d_m
    for k in range(steps):
        t = k * dt
        ref = ref_fn(t)
        meas = measure(t, x)
        st, o = ctrl.update(st, noise(meas) if noise else meas, ref)
        tz, el, em, en = forward_exact(vp, o.command)
        tau = (el, em, en)
        lat = (-em / d, el / d) if lateral else (0.0, 0.0)
        out["t"].append(t)
        out["x"].append(x)
        out["ref_p"].append(ref.p[0])
        out["ref_psi"].append(ref.psi[0])
        out["tz"].append(tz)
        out["singular"].append(o.singular)
        out["r_p"].append(o.r_p)
        out["r_psi"].append(o.r_psi)
        out["phi_p_hat"].append(o.phi_p_hat)
        out["sat"].append(o.saturation.any)
        if record is not None:
            record(t, x, o)

        def f(ts: float, xs: Vec, tz=tz, tau=tau, lat=lat) -> Vec:
            fe, me = loads(ts)
            return derivative(xs, tz, tau, fe, me, vp, lat)

        x = rk4(f, t, x, dt)
        if not all(math.isfinite(v) for v in x):
            break
    return {k: np.asarray(v) for k, v in out.items()}


def simulate_continuous(ctrl, x0: Vec, t_end: float, dt: float,
                        ref_fn: Callable[[float], Reference], loads: LoadFn = no_loads
                        ) -> dict[str, np.ndarray]:
    """Plant + (T_z, T_z') + ``ctrl.law`` (state feedback) as one ODE, RK4 with step ``dt``.

    Joint state: x (12), T_z, T_z'; the law is evaluated at every RK4 stage, so the closed loop
    is the continuous one of Theorem 1 up to RK4 accuracy. Returns t, x, tz, and the r_p (n, 3),
    r_psi (n) the law reports, which use the model's a and a' (exact when F_ext = 0).
    """
    vp = ctrl.params

    def f(t: float, z: Vec) -> Vec:
        x, tz, tzd = z[:12], z[12], z[13]
        law = ctrl.law(tz, tzd, measure(t, x), ref_fn(t))
        fe, me = loads(t)
        return derivative(x, tz, law.tau_Nm, fe, me, vp) + (tzd, law.t_z_ddot_N_s2)

    z = tuple(x0) + (-vp.weight_N, 0.0)
    steps = int(round(t_end / dt))
    ts, zs, rp, rpsi = [], [], [], []
    for k in range(steps + 1):
        t = k * dt
        law = ctrl.law(z[12], z[13], measure(t, z[:12]), ref_fn(t))
        ts.append(t)
        zs.append(z)
        rp.append(law.r_p)
        rpsi.append(law.r_psi)
        if k < steps:
            z = rk4(f, t, z, dt)
    za = np.asarray(zs)
    return {"t": np.asarray(ts), "x": za[:, :12], "tz": za[:, 12], "r_p": np.asarray(rp),
            "r_psi": np.asarray(rpsi)}
