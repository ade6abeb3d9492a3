"""Controller equations (Eq. 15-46 with ERRATA): known answers, finite differences, guards."""

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

import autopilot.control.controller as ctl
from autopilot.control.controller import Controller
from autopilot.control.gains import UnstableRateError, load_gains, min_stable_rate_hz
from glmav import frames
from glmav.params import load_vehicle
from glmav.signals import Measurement, Reference
from tests.plant_eq13 import derivative, rk4

VP = load_vehicle(nominal=True)
M, G = VP.mass_kg, VP.gravity_m_s2
J = (VP.jxx_kg_m2, VP.jyy_kg_m2, VP.jzz_kg_m2)
JM = np.diag(J)
E3 = np.array([0.0, 0.0, 1.0])
PAPER = load_gains("paper")
ZERO_REF = Reference.hold((0.0, 0.0, 0.0))

rng = np.random.default_rng(7)
STATES = [  # (eta, omega, T_z, T_z')
    ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), -VP.weight_N, 0.0),
    ((0.2, -0.3, 1.0), (0.5, -0.4, 0.8), -5.0, 0.7),
    ((-0.6, 0.5, -2.5), (-1.0, 0.3, -0.6), -3.0, -1.2),
    (tuple(rng.uniform(-1, 1, 3)), tuple(rng.uniform(-2, 2, 3)), -6.5, 2.0),
]


def c_matrix(tz, eta):
    """C of Eq. 34 with numpy and glmav.frames (independent of the closed forms)."""
    r = frames.rotation_matrix(eta)
    q = frames.euler_rate_matrix(eta)
    c = np.zeros((4, 4))
    c[:3, :3] = -tz / M * r @ frames.skew(E3) @ np.linalg.inv(JM)
    c[:3, 3] = r @ E3 / M
    c[3, :3] = E3 @ q @ np.linalg.inv(JM)
    return c


@pytest.mark.parametrize("eta, w, tz, tzd", STATES)
def test_drifts_match_frames(eta, w, tz, tzd):
    r = frames.rotation_matrix(eta)
    w_ = np.array(w)
    wt = frames.skew(w_)
    jwj = np.linalg.inv(JM) @ np.cross(w_, JM @ w_)
    drift = (2 * tzd * r @ wt @ E3 + tz * r @ wt @ wt @ E3 + tz * r @ frames.skew(E3) @ jwj) / M
    assert_allclose(ctl.snap_drift_eq20(tz, tzd, tuple(r.ravel()), w, *J, M), drift, atol=1e-12)
    q = frames.euler_rate_matrix(eta)
    qd = frames.euler_rate_matrix_dot(eta, q @ w_)
    ydrift = E3 @ (qd @ w_ - q @ jwj)
    assert_allclose(ctl.yaw_drift_eq26(eta, w, *J), ydrift, atol=1e-12)


@pytest.mark.parametrize("eta, w, tz, tzd", STATES)
def test_solve_eq33_and_det_eq35_match_numpy(eta, w, tz, tzd):
    c = c_matrix(tz, eta)
    x = np.array([0.3, -1.2, 2.0, 0.7])
    tau, tzdd = ctl.solve_eq33(tuple(x[:3]), x[3], tz, frames.rotation_rows(*eta), eta[0], eta[1],
                               *J, M)
    assert_allclose(np.r_[tau, tzdd], np.linalg.solve(c, x), rtol=1e-10)
    assert_allclose(ctl.det_c_eq35(tz, eta[0], eta[1], M, *J), np.linalg.det(c), rtol=1e-10)


def _flow(x, tz, tzd, tzdd, tau, m_ext, h):
    """Eq. 13 plant over time h with T_z(t) quadratic (T_z'' held) and tau held, fine RK4."""
    n = 20
    dt = h / n
    for k in range(n):
        t = k * dt
        x = rk4(lambda s, xs: derivative(xs, tz + tzd * s + 0.5 * tzdd * s * s, tau, (0, 0, 0),
                                         m_ext, VP), t, x, dt)
    return x, tz + tzd * h + 0.5 * tzdd * h * h, tzd + tzdd * h


@pytest.mark.parametrize("eta, w, tz, tzd", STATES)
def test_eq18_20_26_37_by_finite_differences(eta, w, tz, tzd):
    # delta_p3 = d/dt delta_p2, and d/dt delta_p3 = chi + Phi_p (Eq. 20, 36, 37, ERRATA 2's
    # Phi_p), d/dt delta_psi1 = known part + e3' Q J^-1 M_ext (Eq. 26), along the Eq. 13 plant.
    x = (1.0, -2.0, -100.0, 0.3, 0.1, -0.2) + tuple(eta) + tuple(w)
    tzdd, tau, m_ext = 3.0, (2e-3, -1e-3, 4e-4), (1.5e-3, -1e-3, 5e-4)

    def errs(state):
        xs, a, ad = state
        rot = frames.rotation_rows(*xs[6:9])
        d = ctl.tracking_errors_eq15_18(xs[0:3], xs[3:6], a, ad, rot, xs[9:12], ZERO_REF.p, M, G)
        return np.array(d[2]), np.array(d[3]), ctl.yaw_errors_eq22_25(xs[6:9], xs[9:12],
                                                                     ZERO_REF.psi)[1]

    h = 1e-4
    ap, bp, cp_ = errs(_flow(x, tz, tzd, tzdd, tau, m_ext, h))
    am, bm, cm = errs(_back(x, tz, tzd, tzdd, tau, m_ext, h))
    _, b0, _ = errs((x, tz, tzd))
    assert_allclose((ap - am) / (2 * h), b0, rtol=1e-7, atol=1e-8)
    rot = frames.rotation_rows(*eta)
    drift = ctl.snap_drift_eq20(tz, tzd, rot, w, *J, M)
    chi = np.array(ctl.chi_eq37(tzdd, tau, tz, rot, drift, (0, 0, 0), J[0], J[1], M))
    r = frames.rotation_matrix(eta)
    phi_p = -tz / M * r @ frames.skew(E3) @ np.linalg.inv(JM) @ np.array(m_ext)
    assert_allclose((bp - bm) / (2 * h), chi + phi_p, rtol=1e-6, atol=1e-6)
    q = frames.euler_rate_matrix(eta)
    ydr = ctl.yaw_drift_eq26(eta, w, *J)
    known = ctl.yaw_chi_eq26(ydr, tau, eta[0], eta[1], J[1], J[2], 0.0)
    phi_psi = E3 @ q @ np.linalg.inv(JM) @ np.array(m_ext)
    assert_allclose((cp_ - cm) / (2 * h), known + phi_psi, rtol=1e-6, atol=1e-6)


def _back(x, tz, tzd, tzdd, tau, m_ext, h):
    """The plant state h earlier: integrate the same ODE backwards in time."""
    n = 20
    dt = -h / n
    for k in range(n):
        t = k * dt
        x = rk4(lambda s, xs: derivative(xs, tz + tzd * s + 0.5 * tzdd * s * s, tau, (0, 0, 0),
                                         m_ext, VP), t, x, dt)
    return x, tz - tzd * h + 0.5 * tzdd * h * h, tzd - tzdd * h


@pytest.mark.parametrize("eta, w, tz, tzd", STATES[1:])
def test_theta_bounds_dominate_phi(eta, w, tz, tzd):
    # ERRATA 2-3: the element-wise Theta_p (and Theta_psi) bound |Phi_p| (|Phi_psi|) for every
    # load with |M_ext,i| <= M_bar per component and |F''_i| <= F2_bar, and are tight at a
    # vertex of that box. The scalar bound (|T_z| M_bar/min(Jxx, Jyy) + F2_bar)/m bounds the
    # L1 ball |M_ext|_1 <= M_bar of Assumption 1 (it can be below the box bound, by up to sqrt 2).
    mbar, f2bar = 6e-3, 5e2
    rot = frames.rotation_rows(*eta)
    th = np.array(ctl.theta_p_errata2(tz, rot, mbar, f2bar, M, J[0], J[1], False))
    ths = np.array(ctl.theta_p_errata2(tz, rot, mbar, f2bar, M, J[0], J[1], True))
    thpsi = ctl.theta_psi_errata3(eta[0], eta[1], mbar, J[1], J[2])
    r = frames.rotation_matrix(eta)
    a = -tz / M * r @ frames.skew(E3) @ np.linalg.inv(JM)
    q3 = E3 @ frames.euler_rate_matrix(eta) @ np.linalg.inv(JM)
    box = np.array([(sx, sy, sz) for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * mbar
    ball = np.vstack([np.eye(3), -np.eye(3)]) * mbar
    assert_allclose(np.abs(box @ a.T).max(axis=0) + f2bar / M, th, rtol=1e-12)
    assert_allclose(np.abs(box @ q3).max(), thpsi, rtol=1e-12)
    assert np.all(np.abs(ball @ a.T).max(axis=0) + f2bar / M <= ths * (1 + 1e-12))


@pytest.mark.parametrize("psi, psi_d, expected", [(3.0, -3.0, 6.0 - 2 * math.pi),
                                                  (-3.0, 3.0, 2 * math.pi - 6.0),
                                                  (0.5, 0.2, 0.3), (math.pi, -math.pi, 0.0)])
def test_yaw_error_wrapped_eq22(psi, psi_d, expected):
    d0, _ = ctl.yaw_errors_eq22_25((0.0, 0.0, psi), (0.0, 0.0, 0.0), (psi_d, 0.0, 0.0))
    assert_allclose(d0, expected, atol=1e-12)


# --- guards and start-up checks -------------------------------------------------------------


def _meas(eta=(0.0, 0.0, 0.0), w=(0.0, 0.0, 0.0)):
    return Measurement(0.0, (0.0, 0.0, -100.0), (0.0, 0.0, 0.0), eta, w)


@pytest.mark.parametrize("tz, eta", [(-0.05, (0.0, 0.0, 0.0)), (0.0, (0.1, 0.0, 0.0)),
                                     (-VP.weight_N, (0.0, 1.5533, 0.0)),
                                     (-VP.weight_N, (-1.5533, 0.0, 0.3)),
                                     (-0.08 * VP.weight_N, (0.0, 0.0, 0.0))])
def test_singularity_guard_trips_and_returns_safe_command(tz, eta):
    c = Controller(VP, PAPER)
    ref = Reference.hold((0.0, 0.0, -100.0))
    meas = _meas(eta, (0.2, -0.1, 0.3))
    st = c.initial_state(meas, ref)._replace(t_z_N=tz)
    st2, out = c.update(st, meas, ref)
    assert out.singular
    assert_allclose(out.t_z_N, -VP.weight_N, rtol=1e-9)  # hover thrust
    assert_allclose(st2.t_z_N, -VP.weight_N, rtol=1e-12)
    assert st2.t_z_dot_N_s == 0.0
    # level-attitude PD: moments oppose the tilt and the rates
    assert_allclose(out.tau_Nm, c.safe_moments(meas), rtol=1e-12)
    assert all(math.isfinite(v) for v in out.command)


def test_guard_quiet_at_hover_and_det_threshold():
    c = Controller(VP, PAPER)
    ref = Reference.hold((0.0, 0.0, -100.0))
    meas = _meas()
    st = c.initial_state(meas, ref)
    _, out = c.update(st, meas, ref)
    assert not out.singular
    assert_allclose(out.command[:2], VP.hover_omegas(), rtol=1e-9)
    # |det C| ratio (T_z/mg)^2 c(phi)/c(theta) = 0.01 at |T_z| = 0.1 m g: tzmin alone would pass
    g = dataclasses.replace(PAPER, tzmin_N=1e-3, detmin_ratio=0.0101)
    c2 = Controller(VP, g)
    law = c2.law(-0.1 * VP.weight_N, 0.0, meas, ref, st.obs_p, st.obs_psi)
    assert law.singular
    assert not c2.law(-0.11 * VP.weight_N, 0.0, meas, ref, st.obs_p, st.obs_psi).singular


def test_rate_check_rejects_250_hz_with_paper_gains():
    with pytest.raises(UnstableRateError, match="yaw"):
        Controller(VP, PAPER, 250.0)
    Controller(VP, PAPER, 1000.0)
    # ERRATA: the yaw robust pole ~ -1105 1/s; a ZOH loop needs K dt < 2 (here with margin 1.25)
    k = 1.25 * (PAPER.cpsi_per_s + PAPER.mbar_Nm / J[2] / PAPER.epspsi_rad_s)
    assert_allclose(min_stable_rate_hz(VP, PAPER), k / 2.0, rtol=0.03)
    Controller(VP, load_gains("robust"), 250.0)


def _yaw_residual(rate_hz, monkeypatch):
    """Simulate a yaw step with the paper gains at rate_hz; return late |r_psi| amplitude."""
    monkeypatch.setattr(ctl, "check_rate", lambda *a: {})
    c = Controller(VP, PAPER, rate_hz)
    from tests.plant_eq13 import hover_state, simulate_discrete
    ref = Reference.hold((0.0, 0.0, -100.0), 0.2)
    r = simulate_discrete(c, hover_state(), 3.0, lambda t: ref)
    late = r["t"] > 2.5
    return np.abs(r["r_psi"][late]).max()


def test_rate_check_agrees_with_simulation(monkeypatch):
    # 1 kHz converges; 500 Hz (rejected by the check) does not: it limit-cycles in yaw
    assert _yaw_residual(1000.0, monkeypatch) < 1e-2
    assert _yaw_residual(500.0, monkeypatch) > 1e-2


# --- presets -----------------------------------------------------------------------------------


def test_paper_preset_has_the_published_gains():
    g = PAPER
    assert (g.cp_per_s, g.kp0_per_s3, g.kp1_per_s2, g.kp2_per_s, g.cpsi_per_s, g.kpsi0_per_s,
            g.f2bar_N_per_s2, g.mbar_Nm, g.epsp_m_s3, g.epspsi_rad_s, g.h1_per_s, g.h2_per_s2,
            g.h3_per_s3) == (2.5, 1.5, 2.5, 2.5, 2.5, 2.5, 5e2, 6e-3, 2e2, 2e-2, 50, 500, 5000)
    assert (g.feedback, g.robust_fn, g.extended) == ("output", "tanh", False)
    assert all(len(f.name) <= 16 for f in dataclasses.fields(g))


@pytest.mark.parametrize("extra, match", [("bogus = 1.0\n", "unknown key"),
                                          ("h4_per_s4 = 1e9\n", "Hurwitz"),
                                          ("robust_fn = \"sign\"\n", "robust_fn")])
def test_preset_loading_is_strict(tmp_path, extra, match):
    from autopilot.control.gains import preset_path
    from glmav.config import ConfigError
    p = tmp_path / "bad.toml"
    p.write_text(preset_path("paper").read_text().replace('robust_fn = "tanh"\n', "") + extra)
    with pytest.raises(ConfigError, match=match):
        load_gains(p)
