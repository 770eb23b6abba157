import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import expm, solve_continuous_lyapunov

from derive.design import design
from derive.params import load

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
    return design(p, model)


def _eq12(d):
    A = np.array([[0.0, 1.0], [-d["a"], 0.0]])
    B = np.array([[0.0], [d["b12"]]])
    return A, B


@settings(max_examples=40, deadline=None)
@given(robots, st.sampled_from(["paper", "derived"]))
def test_continuous_gains_place_the_poles(draw, model):
    d = _design(draw, model)
    A, B = _eq12(d)
    eig = np.sort(np.linalg.eigvals(A - B @ np.array([d.K])).real)
    assert eig == pytest.approx(sorted([draw["mu1"], draw["mu2"]]), rel=1e-4, abs=1e-4)
    K_acker = np.asarray(control.acker(A, B, [draw["mu1"], draw["mu2"]])).ravel()
    assert pytest.approx(K_acker, rel=1e-6) == d.K


@settings(max_examples=40, deadline=None)
@given(robots, st.sampled_from(["paper", "derived"]))
def test_discrete_design_puts_poles_at_exp_mu_ts(draw, model):
    d = _design(draw, model)
    A, B = _eq12(d)
    Ts = draw["Ts"]
    Phi = np.array([[d["Phi_aa"], d["Phi_ab"]], [d["Phi_ba"], d["Phi_bb"]]])
    assert Phi == pytest.approx(expm(A * Ts), rel=1e-9)
    Gamma = np.array([[d["Gamma_a"]], [d["Gamma_b"]]])
    sysd = control.c2d(control.ss(A, B, np.eye(2), np.zeros((2, 1))), Ts, method="zoh")
    assert Gamma.ravel() == pytest.approx(np.asarray(sysd.B).ravel(), rel=1e-6)
    z = np.sort(np.linalg.eigvals(Phi - Gamma @ np.array([d.K_d])).real)
    assert z == pytest.approx(np.sort(np.exp(np.array([draw["mu1"], draw["mu2"]]) * Ts)), abs=1e-6)
    assert d["obs_x2"] == pytest.approx(np.exp(draw["s_o"] * Ts), rel=1e-9)


@settings(max_examples=30, deadline=None)
@given(robots)
def test_lyapunov_p_solves_eq31(draw):
    d = _design(draw, "paper")
    Q = np.eye(2)
    P = np.array(d.P)
    assert pytest.approx(solve_continuous_lyapunov(d.A_m.T, -Q), rel=1e-9) == P
    assert np.all(np.linalg.eigvalsh(P) > 0)


def test_matching_conditions_hold():
    d = design(load(PARAMS[0]), "paper")
    p = d.params
    A = np.array([[0.0, 1.0], [0.0, -p.b / p.M]])
    B = np.array([[0.0], [1.0 / p.M]])
    Kx = np.array([[d["Kx1"], d["Kx2"]]])
    assert A + B @ Kx == pytest.approx(d.A_m)
    assert (B * d["Kr"]) == pytest.approx(d.B_m)


def test_paper_reference_model_has_negative_dc_gain():
    """Eq. 18 as printed steers the cart to -(b/M) r: a finding, kept as published."""
    d = design(load(PARAMS[0]), "paper").to_json()
    assert d["reference_dc_gain"] == pytest.approx(d["Kr"] / load(PARAMS[0]).M)
    assert d["reference_dc_gain"] < 0


@pytest.mark.parametrize("path", PARAMS, ids=lambda p: p.stem)
def test_shipped_designs_linearisation_is_unstable_open_loop(path):
    for model in ("paper", "derived"):
        A, _ = design(load(path), model).linear()
        assert max(np.linalg.eigvals(A).real) > 0
