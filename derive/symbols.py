"""The symbols shared by every derivation step (names follow the paper)."""

from __future__ import annotations

import sympy as sp

t = sp.Symbol("t")  # the same symbol as sympy.physics.mechanics.dynamicsymbols._t
L, m, M, y_m, b, g = sp.symbols("L m M y_m b g", positive=True)
I_c, h = sp.symbols("I_c h", nonnegative=True)
u_c = sp.Symbol("u_c", real=True)
tau = sp.Symbol("tau", real=True)

theta_f = sp.Function("theta", real=True)(t)
y_f = sp.Function("y", real=True)(t)

# Plain symbols standing for the generalised coordinates and their derivatives.
theta, theta_d, theta_dd = sp.symbols("theta theta_dot theta_ddot", real=True)
y, y_d, y_dd = sp.symbols("y y_dot y_ddot", real=True)

ROBOT = {"L": L, "m": m, "M": M, "y_m": y_m, "b": b, "g": g, "I_c": I_c, "h": h}

# Design symbols: closed-loop poles, observer pole, sample time.
mu1, mu2, s_o, Ts = sp.symbols("mu1 mu2 s_o T_s", real=True)
DESIGN = {"mu1": mu1, "mu2": mu2, "observer_pole": s_o, "Ts": Ts}


def to_plain(expr: sp.Expr) -> sp.Expr:
    """Replace theta(t), y(t) and their time derivatives by plain symbols."""
    return expr.subs({
        theta_f.diff(t, 2): theta_dd, y_f.diff(t, 2): y_dd,
        theta_f.diff(t): theta_d, y_f.diff(t): y_d,
    }).subs({theta_f: theta, y_f: y})
