"""The paper's Lyapunov step (Eq. 29-38), checked symbolically: with the error dynamics of
Eq. 29, the adaptive laws of Eq. 37 and P from Eq. 31, V_dot of Eq. 32 reduces to -e^T Q e
(Eq. 38), for the paper's reference model (Eq. 18) and for the toolchain's own. And what the
projection changes: V_dot <= -e^T Q e instead of equality."""

import numpy as np
import pytest
import sympy as sp

from derive import mrac
from derive.controller import _projected
from derive.symbols import M, b

e1, e2, x1, x2, r = sp.symbols("e1 e2 X1c X2c r", real=True)
g11, g12, g22, gr = sp.symbols("Gamma_x11 Gamma_x12 Gamma_x22 Gamma_r", real=True)
dkx1, dkx2, dkr = sp.symbols("dk_x1 dk_x2 dk_r", real=True)
Lam = sp.Symbol("Lambda", real=True)
MODELS = {"paper (Eq. 18)": (mrac.A_m_paper, mrac.B_m_paper),
          "own (unit DC gain)": (mrac.A_m_own, mrac.B_m_own)}


def _pieces(A_m: sp.Matrix):
    P = mrac.lyapunov(A_m)
    kx_dot, kr_dot, _ = mrac.adaptive_laws(P)
    Gamma_x = sp.Matrix([[g11, g12], [g12, g22]])
    e, X, dKx = sp.Matrix([e1, e2]), sp.Matrix([x1, x2]), sp.Matrix([dkx1, dkx2])
    e_dot = A_m * e + mrac.B_cart * Lam * ((dKx.T * X)[0, 0] + dkr * r)  # Eq. 29
    return P, kx_dot, kr_dot, Gamma_x, e, dKx, e_dot


@pytest.mark.parametrize("model", list(MODELS))
def test_v_dot_reduces_to_minus_eQe(model):
    A_m, _ = MODELS[model]
    P, kx_dot, kr_dot, Gamma_x, e, dKx, e_dot = _pieces(A_m)
    assert sp.simplify(P * A_m + A_m.T * P + mrac.Q) == sp.zeros(2, 2)  # Eq. 31
    v_dot = ((e_dot.T * P * e)[0, 0] + (e.T * P * e_dot)[0, 0]               # Eq. 32, with
             + 2 * (dKx.T * Gamma_x.inv() * kx_dot * Lam).trace()             # dK_hat/dt = dK/dt
             + 2 / gr * dkr * kr_dot * Lam)
    assert sp.simplify(v_dot + (e.T * mrac.Q * e)[0, 0]) == 0  # Eq. 38, for any Lambda


def test_v_is_a_lyapunov_function_only_for_positive_lambda():
    """Eq. 37 as printed has no sign(Lambda): the cross terms cancel for any Lambda, but the
    parameter part of V (Eq. 30) is Lambda times a positive form, so V > 0 needs Lambda > 0.
    The paper's Lambda = [1] meets it."""
    Gamma_x = sp.Matrix([[g11, g12], [g12, g22]])
    dKx = sp.Matrix([dkx1, dkx2])
    parameter_part = (dKx.T * Gamma_x.inv() * dKx * Lam).trace() + dkr**2 * Lam / gr
    form = sp.simplify(parameter_part / Lam)
    assert Lam not in form.free_symbols
    gammas = {g11: 10000.0, g12: 0.0, g22: 2000.0, gr: 10.0}  # scenario 1's Gamma_x, Gamma_r
    rng = np.random.default_rng(3)
    for dk in rng.normal(size=(50, 3)):
        at = {**gammas, dkx1: dk[0], dkx2: dk[1], dkr: dk[2]}
        assert float(form.subs(at)) > 0
        assert float(parameter_part.subs({**at, Lam: -1})) < 0
    assert mrac.Lambda == 1


@pytest.mark.parametrize("model", list(MODELS))
def test_p_is_positive_definite_for_hurwitz_reference_models(model):
    A_m, _ = MODELS[model]
    P = mrac.lyapunov(A_m).subs({mrac.q11: 1, mrac.q12: 0, mrac.q22: 1})
    omega_m, zeta_m = mrac.omega_m, mrac.zeta_m
    for friction in (0.5, 2.0, 10.0):
        for w, z in ((1.0, 0.7), (8.0, 1.0), (20.0, 0.3)):
            numeric = np.array(P.subs({b: friction * 2.0, M: 2.0, omega_m: w, zeta_m: z}),
                               dtype=float)
            assert np.linalg.eigvalsh(numeric).min() > 0


def test_projection_only_makes_v_dot_more_negative():
    """With the projection, dK_hat/dt = Proj(K, y) instead of y, so V_dot gains
    2 Lambda sum_i dK_i (Proj_i - y_i)/Gamma_i, which is <= 0 whenever the true gain K* lies
    inside the inner bound (bound/sqrt(1 + eps) about the matching value): V_dot <= -e^T Q e."""
    k, step = sp.symbols("k step", real=True)
    bound, eps = 20.0, 0.1
    proj = sp.lambdify((k, step), _projected(k, step, bound, eps), "numpy")
    rng = np.random.default_rng(5)
    offsets = rng.uniform(-bound, bound, 20000)            # K - centre, inside the outer bound
    steps = rng.normal(0.0, 5.0, offsets.size)
    truth = rng.uniform(-1, 1, offsets.size) * bound / np.sqrt(1 + eps)  # K* - centre
    change = np.array([proj(o, s) for o, s in zip(offsets, steps, strict=True)]) - steps
    assert np.all((offsets - truth) * change <= 1e-12)
    assert np.any(change != 0)  # it did act
