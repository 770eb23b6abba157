"""Step 6: pole placement, the minimum-order observer (Ogata) and the algebraic loop.

Everything is symbolic in the first subsystem's a, b and lam (Eq. 11-12), the poles
mu1, mu2, the observer pole s_o and the sample time T_s. Partition of Eq. 13:
x_a = X1 (computed from the measured theta), x_b = X2 (estimated).
"""

from __future__ import annotations

from functools import cache

import sympy as sp

from derive.symbols import Ts, mu1, mu2, s_o

a, b, lam = sp.symbols("a b lambda", real=True)
omega = sp.Symbol("omega", positive=True)  # sqrt(-a): the unstable pole of Eq. 12
theta, eta = sp.symbols("theta eta", real=True)

A12 = sp.Matrix([[0, 1], [-a, 0]])  # Eq. 12
B12 = sp.Matrix([0, b])             # Eq. 12 (Eq. 13 prints B_b = 1; Eq. 12 has b)


@cache
def continuous_gains() -> tuple[sp.Matrix, sp.Expr]:
    """K places eig(A - B K) at mu1, mu2; K_e places the observer error pole at s_o (Eq. 14)."""
    k1, k2, s = sp.symbols("k1 k2 s")
    closed = sp.expand((s * sp.eye(2) - (A12 - B12 * sp.Matrix([[k1, k2]]))).det())
    wanted = sp.expand((s - mu1) * (s - mu2))
    sol = sp.solve([sp.Eq(closed.coeff(s, i), wanted.coeff(s, i)) for i in (0, 1)], [k1, k2])
    A_bb, A_ab = A12[1, 1], A12[0, 1]
    K_e = sp.solve(sp.Eq(A_bb - sp.Symbol("K_e") * A_ab, s_o), sp.Symbol("K_e"))[0]
    return sp.Matrix([[sol[k1], sol[k2]]]), K_e


@cache
def discretisation() -> tuple[sp.Matrix, sp.Matrix]:
    """Zero-order hold of Eq. 12 at T_s: Phi = exp(A T_s), Gamma = A^-1 (Phi - I) B."""
    A_w = A12.subs(a, -omega**2)
    Phi = (A_w * Ts).exp().applyfunc(lambda e: sp.simplify(e.rewrite(sp.cosh)))
    Gamma = sp.simplify(A_w.inv() * (Phi - sp.eye(2)) * B12)
    return sp.ImmutableMatrix(Phi), sp.ImmutableMatrix(Gamma)


@cache
def discrete_gains(Phi: sp.Matrix, Gamma: sp.Matrix) -> tuple[sp.Matrix, sp.Expr]:
    """Direct discrete design: eig(Phi - Gamma K_d) = exp(mu_i T_s), observer pole exp(s_o T_s)."""
    z1, z2, z_o = sp.exp(mu1 * Ts), sp.exp(mu2 * Ts), sp.exp(s_o * Ts)
    controllability = Gamma.row_join(Phi * Gamma)
    char_poly = Phi**2 - (z1 + z2) * Phi + z1 * z2 * sp.eye(2)
    K_d = sp.Matrix([[0, 1]]) * controllability.inv() * char_poly  # Ackermann
    K_e_d = (Phi[1, 1] - z_o) / Phi[0, 1]                             # Phi_bb - K_e Phi_ab = z_o
    return K_d, K_e_d


k1, k2, K_e = sp.symbols("k1 k2 K_e", real=True)


@cache
def algebraic_loop() -> tuple[sp.Expr, sp.Expr]:
    """Eq. 16 with X1 = theta - lam*v and X2_hat = eta + K_e*X1, solved for v.

    Symbolic in the gains k1, k2, K_e (continuous or discrete alike). Returns
    (v, denominator); the loop is singular where the denominator is zero.
    """
    v = sp.Symbol("v")
    X1 = theta - lam * v
    solution = sp.solve(sp.Eq(v, -k1 * X1 - k2 * (eta + K_e * X1)), v)
    if len(solution) != 1:
        raise ValueError("the algebraic loop has no unique solution")
    denominator = sp.expand(1 - lam * (k1 + k2 * K_e))
    return sp.factor(solution[0]), denominator


@cache
def observer_start() -> sp.Expr:
    """c0 in eta = c0*theta at the first valid sample, so that X2_hat = eta + K_e*X1 is zero.

    Eq. 16 with X2_hat = 0 gives v = -k1*X1, and X1 = theta - lam*v then gives
    X1 = theta/(1 - lam*k1): the bumpless start eta = -K_e*theta/(1 - lam*k1)."""
    v, X1 = sp.symbols("v X_1")
    solution = sp.solve([sp.Eq(v, -k1 * X1), sp.Eq(X1, theta - lam * v)], [v, X1], dict=True)
    if len(solution) != 1:
        raise ValueError("the observer start has no unique solution")
    return sp.factor(sp.diff(-K_e * solution[0][X1], theta))


def observer_update(Phi: sp.Matrix, Gamma: sp.Matrix, K_e: sp.Expr) -> sp.Expr:
    """Ogata's discrete minimum-order observer in the form with no measurement derivative:

    eta = X2_hat - K_e*X1, eta+ = (Phi_bb - K_e Phi_ab) X2_hat + (Phi_ba - K_e Phi_aa) X1
                                  + (Gamma_b - K_e Gamma_a) v.
    """
    X1, X2_hat, v = sp.symbols("X_1 X2_hat v", real=True)
    return ((Phi[1, 1] - K_e * Phi[0, 1]) * X2_hat + (Phi[1, 0] - K_e * Phi[0, 0]) * X1
            + (Gamma[1] - K_e * Gamma[0]) * v)
