"""Step 2: the paper's equations transcribed exactly as printed (Eq. 1, 3, 5-11).

Nothing here is derived; every line is the paper's. The derived model lives in
derive/lagrange.py and derive/audit.py compares the two.
"""

from __future__ import annotations

from functools import cache

import sympy as sp

from derive.lagrange import MechanicalModel
from derive.symbols import L, M, b, g, m, theta, u_c, y, y_d, y_dd, y_m

delta = M * L**2 + m * (L**2 + y_m**2)  # the paper's delta, defined after Eq. 5

# Eq. 1: tau = M*y_dd*L - m*g*(y_m*cos(theta) - L*sin(theta)) + M*g*(y*cos(theta) + L*sin(theta))
eq1_tau = (M * y_dd * L - m * g * (y_m * sp.cos(theta) - L * sp.sin(theta))
           + M * g * (y * sp.cos(theta) + L * sp.sin(theta)))

# Eq. 3: theta_dd = Eq. 1 / [M(L^2 + y^2) + m(L^2 + y_m^2)]
eq3_denominator = M * (L**2 + y**2) + m * (L**2 + y_m**2)
eq3_theta_dd = eq1_tau / eq3_denominator

# Eq. 5: y^2 << L^2 and the small-angle approximation
eq5_numerator = M * y_dd * L - m * g * (y_m - L * theta) + M * g * (y + L * theta)
eq5_denominator = M * L**2 + m * (L**2 + y_m**2)

# Eq. 6
eq6_theta_dd = (g * L / delta * (M + m) * theta - m * g * y_m / delta + M * g / delta * y
                + M * L / delta * y_dd)

# Eq. 7: the equilibrium, M*g/delta*y - m*g/delta*y_m = 0
eq7_residual = M * g / delta * y - m * g / delta * y_m

# Eq. 8: the cart, y_dd = u_c/M - b/M*y_dot
eq8_y_dd = u_c / M - b / M * y_d

# Eq. 10: the virtual control v and the first subsystem
v_sym, v_dd_sym = sp.symbols("v v_ddot", real=True)
eq10_v = M * g / delta * y - m * g * y_m / delta
eq10_theta_dd = g * L / delta * (M + m) * theta + v_sym + L / g * v_dd_sym

# Eq. 11: X1 = theta - L/g*v, and the constants a, b of Eq. 12
eq11_lambda = L / g
eq11_a = -g * L / delta * (M + m)
eq11_b = 1 + L**2 / delta * (M + m)

# Eq. 13: B_b as printed (Eq. 12 writes [0; b] for the same input matrix)
eq13_B_b = sp.Integer(1)


@cache
def published_model() -> MechanicalModel:
    """Eq. 3 with Eq. 8, written in mass-matrix form (Eq. 3 keeps y_dd on its right side)."""
    mass = sp.Matrix([[eq3_denominator, -M * L], [0, M]])
    forcing = sp.Matrix([eq1_tau.subs(y_dd, 0), u_c - b * y_d])
    return MechanicalModel("paper", mass, forcing)




@cache
def eq9_model() -> MechanicalModel:
    """Eq. 9 (Eq. 6 with Eq. 8) in mass-matrix form: the paper's plant for the simulator."""
    coupling = sp.expand(eq6_theta_dd).coeff(y_dd)
    mass = sp.Matrix([[1, -coupling], [0, 1]])
    forcing = sp.Matrix([sp.expand(eq6_theta_dd - coupling * y_dd), eq8_y_dd])
    return MechanicalModel("paper-eq9", mass, forcing)
