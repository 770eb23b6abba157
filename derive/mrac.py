"""Step 7: the MRAC of the cart (Eq. 17-37), symbolic."""

from __future__ import annotations

from functools import cache

import sympy as sp

from derive.symbols import M, b

q11, q12, q22 = sp.symbols("q11 q12 q22", real=True)
Q = sp.Matrix([[q11, q12], [q12, q22]])

A_cart = sp.Matrix([[0, 1], [0, -b / M]])  # Eq. 17
B_cart = sp.Matrix([0, 1 / M])
Lambda = sp.Integer(1)

# Eq. 18 as printed: A_m = [[0, 1], [-1, -b/M]], B_m = [0, -b/M]
A_m_paper = sp.ImmutableMatrix([[0, 1], [-1, -b / M]])
B_m_paper = sp.ImmutableMatrix([0, -b / M])

# The toolchain's own designs: the same kind of model with unit DC gain, so the cart
# follows y_ref (Eq. 18 as printed sends it to -b/M times its reference).
omega_m, zeta_m = sp.symbols("omega_m zeta_m", positive=True)
A_m_own = sp.ImmutableMatrix([[0, 1], [-omega_m**2, -2 * zeta_m * omega_m]])
B_m_own = sp.ImmutableMatrix([0, omega_m**2])


@cache
def matching_gains(A_m: sp.Matrix, B_m: sp.Matrix) -> tuple[sp.Matrix, sp.Expr]:
    """Eq. 23: A + B Lambda K_x^T = A_m and B Lambda K_r = B_m, solved for K_x, K_r."""
    kx = sp.symbols("k_x1 k_x2")
    kr = sp.Symbol("k_r")
    K_x = sp.Matrix(kx)
    conditions = list(A_cart + B_cart * Lambda * K_x.T - A_m) + list(B_cart * Lambda * kr - B_m)
    solution = sp.solve(conditions, [*kx, kr], dict=True)
    if len(solution) != 1:
        raise ValueError("Eq. 23 has no unique solution: the reference model cannot be matched")
    s = solution[0]
    return sp.Matrix([s[kx[0]], s[kx[1]]]), s[kr]


@cache
def lyapunov(A_m: sp.Matrix) -> sp.Matrix:
    """Eq. 31: P A_m + A_m^T P = -Q for a symmetric P."""
    p11, p12, p22 = sp.symbols("p11 p12 p22")
    P = sp.Matrix([[p11, p12], [p12, p22]])
    residual = P * A_m + A_m.T * P + Q
    solution = sp.solve([residual[0, 0], residual[0, 1], residual[1, 1]], [p11, p12, p22])
    return P.subs(solution).applyfunc(sp.simplify)


def adaptive_laws(P: sp.Matrix) -> tuple[sp.Matrix, sp.Expr, tuple[sp.Symbol, ...]]:
    """Eq. 37: K_x_hat' = -Gamma_x X e^T P B, K_r_hat' = -Gamma_r e^T P B r."""
    e1, e2, x1, x2, r = sp.symbols("e1 e2 X1c X2c r", real=True)
    g11, g12, g22, gr = sp.symbols("Gamma_x11 Gamma_x12 Gamma_x22 Gamma_r", real=True)
    Gamma_x = sp.Matrix([[g11, g12], [g12, g22]])
    e, X = sp.Matrix([e1, e2]), sp.Matrix([x1, x2])
    ePB = (e.T * P * B_cart)[0, 0]
    return -Gamma_x * X * ePB, -gr * ePB * r, (e1, e2, x1, x2, r)
