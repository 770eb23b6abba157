import control
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.linalg import expm, solve_continuous_lyapunov

from codegen.programs import design
from derive.params import ParamError, load

from ..conftest import PARAMS

robots = st.fixed_dictionaries({
    "L": st.floats(0.2, 1.0), "m": st.floats(1.0, 10.0), "M": st.floats(0.5, 5.0),
    "y_m": st.floats(0.01, 0.08), "b": st.floats(0.5, 10.0),
    "mu1": st.floats(-12.0, -1.0), "mu2": st.floats(-12.0, -1.0),
    "s_o": st.floats(-40.0, -12.5), "Ts": st.sampled_from([0.002, 0.005, 0.01]),
})


def _design(draw: dict, model: str):
    base = load(PARAMS[0])
    p = base.replace(L=draw["L"], m=draw["m"], M=draw["M"], y_m=draw["y_m"], b=draw["b"],
                     poles=(draw["mu1"], draw["mu2"]), observer_pole=draw["s_o"], Ts=draw["Ts"],
                     y_max=10.0)
    try:
        return design(p, model)
    except ParamError as exc:  # refused as near singular (derive/design.py): not a design
        assume("near singular" not in str(exc))
        raise


def _eq12(d):
    A = np.array([[0.0, 1.0], [-d.first.a, 0.0]])
    B = np.array([[0.0], [d.first.b]])
    return A, B


@settings(max_examples=40, deadline=None)
@given(robots, st.sampled_from(["paper", "corrected"]))
def test_continuous_gains_place_the_poles(draw, model):
    d = _design(draw, model)
    A, B = _eq12(d)
    eig = np.sort(np.linalg.eigvals(A - B @ np.array([d.tilt_loop.K])).real)
    assert eig == pytest.approx(sorted([draw["mu1"], draw["mu2"]]), rel=1e-4, abs=1e-4)
    K_acker = np.asarray(control.acker(A, B, [draw["mu1"], draw["mu2"]])).ravel()
    assert pytest.approx(K_acker, rel=1e-6) == d.tilt_loop.K


@settings(max_examples=40, deadline=None)
@given(robots, st.sampled_from(["paper", "corrected"]))
def test_discrete_design_puts_poles_at_exp_mu_ts(draw, model):
    d = _design(draw, model)
    A, B = _eq12(d)
    Ts = draw["Ts"]
    Phi = np.array([[d.tilt_loop.Phi_aa, d.tilt_loop.Phi_ab], [d.tilt_loop.Phi_ba, d.tilt_loop.Phi_bb]])
    assert Phi == pytest.approx(expm(A * Ts), rel=1e-9)
    Gamma = np.array([[d.tilt_loop.Gamma_a], [d.tilt_loop.Gamma_b]])
    sysd = control.c2d(control.ss(A, B, np.eye(2), np.zeros((2, 1))), Ts, method="zoh")
    assert Gamma.ravel() == pytest.approx(np.asarray(sysd.B).ravel(), rel=1e-6)
    z = np.sort(np.linalg.eigvals(Phi - Gamma @ np.array([d.tilt_loop.K_d])).real)
    assert z == pytest.approx(np.sort(np.exp(np.array([draw["mu1"], draw["mu2"]]) * Ts)), abs=1e-6)
    assert d.tilt_loop.obs_x2 == pytest.approx(np.exp(draw["s_o"] * Ts), rel=1e-9)


@settings(max_examples=30, deadline=None)
@given(robots)
def test_lyapunov_p_solves_eq31(draw):
    d = _design(draw, "paper")
    Q = np.eye(2)
    P = np.array(d.mrac.P)
    assert pytest.approx(solve_continuous_lyapunov(d.A_m.T, -Q), rel=1e-9) == P
    assert np.all(np.linalg.eigvalsh(P) > 0)


def test_matching_conditions_hold():
    d = design(load(PARAMS[0]), "paper")
    p = d.params
    A = np.array([[0.0, 1.0], [0.0, -p.b / p.M]])
    B = np.array([[0.0], [1.0 / p.M]])
    Kx = np.array([[d.mrac.K_x[0], d.mrac.K_x[1]]])
    assert A + B @ Kx == pytest.approx(d.A_m)
    assert (B * d.mrac.K_r) == pytest.approx(d.B_m)


def test_paper_reference_model_has_negative_dc_gain():
    """Eq. 18 as printed steers the cart to -(b/M) r: a finding, kept as published."""
    m = design(load(PARAMS[0]), "paper").to_json()["mrac"]
    assert m["reference_dc_gain"] == pytest.approx(m["K_r"] / load(PARAMS[0]).M)
    assert m["reference_dc_gain"] < 0


@pytest.mark.parametrize("path", PARAMS, ids=lambda p: p.stem)
def test_shipped_designs_linearisation_is_unstable_open_loop(path):
    for model in ("paper", "corrected"):
        A, _ = design(load(path), model).linear()
        assert max(np.linalg.eigvals(A).real) > 0


ankle_draws = st.fixed_dictionaries({
    "mu_a1": st.floats(-15.0, -2.0), "mu_a2": st.floats(-15.0, -2.0),
    "s_a": st.floats(-60.0, -20.0), "Ts": st.sampled_from([0.002, 0.005, 0.01]),
    "y_m": st.floats(0.02, 0.06), "half_width": st.floats(0.02, 0.08),
})


def _ankle_design(draw: dict):
    p = load(PARAMS[0]).replace(ankle_poles=(draw["mu_a1"], draw["mu_a2"]), y_m=draw["y_m"],
                                ankle_observer_pole=draw["s_a"], Ts=draw["Ts"],
                                half_width=draw["half_width"], y_max=10.0)
    return design(p, "ankle-assist")


@settings(max_examples=30, deadline=None)
@given(ankle_draws)
def test_ankle_loop_places_its_poles(draw):
    """theta_dd = c*theta + b_tau*tau: place the poles, then check the eigenvalues."""
    d = _ankle_design(draw)
    A = np.array([[0.0, 1.0], [d.own_loop.c, 0.0]])
    B = np.array([[0.0], [d.own_loop.b_tau]])
    K = np.array([[d.own_loop.k1, d.own_loop.k2]])
    assert np.sort(np.linalg.eigvals(A - B @ K).real) == pytest.approx(
        sorted([draw["mu_a1"], draw["mu_a2"]]), rel=1e-4, abs=1e-4)
    Ts = draw["Ts"]
    sysd = control.c2d(control.ss(A, B, np.eye(2), np.zeros((2, 1))), Ts, method="zoh")
    Phi, Gamma = np.asarray(sysd.A), np.asarray(sysd.B)
    K_d = np.array([[d.own_loop.k1_d, d.own_loop.k2_d]])
    z = np.sort(np.linalg.eigvals(Phi - Gamma @ K_d).real)
    assert z == pytest.approx(np.sort(np.exp(np.array([draw["mu_a1"], draw["mu_a2"]]) * Ts)),
                              abs=1e-6)
    assert d.own_loop.obs_x2 == pytest.approx(np.exp(draw["s_a"] * Ts), rel=1e-9)
    p = d.params
    assert d.own_loop.tau_max == pytest.approx(p.cop_margin * (p.m + p.M) * p.g * draw["half_width"])


def _ankle_closed_loop(d) -> np.ndarray:
    """Continuous linear closed loop [theta, theta_dot, y, y_dot, xi] with full-state ankle
    feedback, the matched cart controller and xi_dot = k_b*tau."""
    A, B = d.linear()
    B_tau = d.linear_model().column("tau")[:, None]
    K_a = np.array([[d.own_loop.k1, d.own_loop.k2, 0.0, 0.0, 0.0]])
    K_u = np.array([[0.0, 0.0, d.mrac.K_x[0], d.mrac.K_x[1], d.mrac.K_r]])  # r = y_eq + xi, y about y_eq
    A5 = np.zeros((5, 5))
    A5[:4, :4] = A
    A5[:4] += -B_tau @ K_a + B @ K_u
    A5[4] = -d.own_loop.k_b * K_a[0]
    return A5


@pytest.mark.parametrize("path", PARAMS, ids=lambda p: p.stem)
def test_ankle_assist_linear_closed_loop_is_stable(path):
    d = design(load(path), "ankle-assist")
    eig = np.linalg.eigvals(_ankle_closed_loop(d))
    assert eig.real.max() < 0


@pytest.mark.parametrize("path", PARAMS, ids=lambda p: p.stem)
def test_balance_gain_gives_the_balance_pole(path):
    """Quasi-static: with theta held by the ankle, tau = G*(y - y_eq) and tau_dot = p_b*tau."""
    d = design(load(path), "ankle-assist")
    A, B = d.linear()  # the full linearisation, not the subsystem the gain was derived from
    B_tau, k1 = d.linear_model().column("tau"), d.own_loop.k1
    # at rest, theta_dd = y_dd = 0 for a cart offset dy = 1, tau = -k1*theta, u_c holding y
    rows = [1, 3]
    lhs = np.column_stack([A[rows, 0] - k1 * B_tau[rows], B[rows, 0]])
    theta, _ = np.linalg.solve(lhs, -A[rows, 2])
    G = -k1 * theta
    assert G * d.own_loop.k_b == pytest.approx(d.params.ankle_balance_pole, rel=1e-9)


def test_corrected_reference_model_has_unit_dc_gain():
    m = design(load(PARAMS[0]), "corrected").to_json()["mrac"]
    assert m["reference_dc_gain"] == pytest.approx(1.0)
    assert m["adaptation"]["projection"] is True


@pytest.mark.parametrize("name", ["paper", "corrected", "ankle-assist"])
def test_sensitivity_peak_matches_python_control(name):
    """S = 1/(1 - P K) with P: v -> theta (Eq. 12 ZOH, theta = X1 + lam v), K: theta_m -> v.
    The ankle loop is the same construction with v = tau, X1 = theta and lam = 0."""
    d = design(load(PARAMS[0]), name)
    v = d.held_loop
    Ts, lam = d.params.Ts, d.held_lambda
    Phi = np.array([[v.Phi_aa, v.Phi_ab], [v.Phi_ba, v.Phi_bb]])
    Gam = np.array([[v.Gamma_a], [v.Gamma_b]])
    P = control.ss(Phi, Gam, [[1.0, 0.0]], [[lam]], Ts)
    k1, k2, Ke = v.k1_d, v.k2_d, v.K_e_d
    loop = 1 - lam * (k1 + k2 * Ke)
    a_th, a_eta = -(k1 + k2 * Ke) / loop, -k2 / loop
    # eta+ = obs_x2 (eta + Ke X1m) + obs_x1 X1m + obs_v v, X1m = theta_m - lam v
    x1m_th, x1m_eta = 1 - lam * a_th, -lam * a_eta
    A_k = v.obs_x2 * (1 + Ke * x1m_eta) + v.obs_x1 * x1m_eta + v.obs_v * a_eta
    B_k = v.obs_x2 * Ke * x1m_th + v.obs_x1 * x1m_th + v.obs_v * a_th
    K = control.ss([[A_k]], [[B_k]], [[a_eta]], [[a_th]], Ts)
    S = control.feedback(control.ss([], [], [], [[1.0]], Ts), P * K, sign=1)
    w = np.linspace(1e-3, np.pi / Ts, 4000)
    mag = np.abs(np.asarray(S(np.exp(1j * w * Ts))).ravel())
    assert d.sensitivity()["peak"] == pytest.approx(mag.max(), rel=1e-3)


@settings(max_examples=25, deadline=None)
@given(robots)
def test_corrected_sensitivity_respects_the_rhp_bound(draw):
    """No design can beat |z + p|/|z - p|; the corrected design's peak must be above it."""
    s = _design(draw, "corrected").sensitivity()
    if s["rhp_zero"] is not None and np.isfinite(s["peak"]):
        assert s["peak"] >= s["lower_bound"] * (1 - 1e-3)
