"""Steps 4 and 5: the simplifications of Eq. 5/6, the equilibrium of Eq. 7 and the
backstepping transformation of Eq. 10-12, applied to either model.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import sympy as sp

from derive.lagrange import MechanicalModel
from derive.symbols import theta, theta_d, theta_dd, y, y_d, y_dd

v, v_dd, X1 = sp.symbols("v v_ddot X_1", real=True)
_eps = sp.Symbol("epsilon", positive=True)


def theta_row(model: MechanicalModel) -> tuple[sp.Expr, sp.Expr]:
    """The theta equation as J*theta_dd = tau, tau keeping y_dd (the form of Eq. 1-3)."""
    J = model.mass[0, 0]
    torque = sp.expand(model.forcing[0] - model.mass[0, 1] * y_dd)
    return J, torque


def cart_row(model: MechanicalModel) -> sp.Expr:
    """The cart equation solved for y_dd, theta_dd kept on the right (the form of Eq. 8)."""
    return sp.expand((model.forcing[1] - model.mass[1, 0] * theta_dd) / model.mass[1, 1])


def small_angle(expr: sp.Expr) -> sp.Expr:
    """Eq. 5: sin(theta) -> theta, cos(theta) -> 1, and first order in theta, theta_dot, y_dot."""
    expr = sp.expand(expr.subs({sp.sin(theta): theta, sp.cos(theta): 1}))
    scaled = expr.subs({theta: _eps * theta, theta_d: _eps * theta_d, y_d: _eps * y_d},
                       simultaneous=True)
    first_order = sp.expand(scaled).series(_eps, 0, 2).removeO()
    return sp.expand(first_order.subs(_eps, 1))


def eq5_form(model: MechanicalModel) -> tuple[sp.Expr, sp.Expr]:
    """Eq. 5 for a model: y^2 << L^2 dropped from the inertia, then the small angle."""
    J, torque = theta_row(model)
    J_simplified = sp.expand(J).subs(y**2, 0)
    return J_simplified, small_angle(torque)


def equilibrium(model: MechanicalModel) -> sp.Expr:
    """Eq. 7: the cart position at which theta = 0 is at rest (theta_dot = y_dot = 0)."""
    _, torque = theta_row(model)
    at_rest = torque.subs({theta: 0, theta_d: 0, y_d: 0, y_dd: 0})
    solutions = sp.solve(sp.Eq(at_rest, 0), y)
    if len(solutions) != 1:
        raise ValueError(f"{model.name}: expected one equilibrium, got {solutions}")
    return sp.simplify(solutions[0])


@dataclass(frozen=True)
class FirstSubsystem:
    """theta_dd = c*theta + alpha*(y - y_eq) + beta*y_dd (Eq. 6) and its Eq. 10-12 transform."""

    c: sp.Expr
    alpha: sp.Expr
    beta: sp.Expr
    y_eq: sp.Expr
    lam: sp.Expr  # X1 = theta - lam*v (Eq. 11; the paper's lam is L/g)
    a: sp.Expr
    b: sp.Expr
    delta: sp.Expr


def linear_theta_equation(J: sp.Expr, torque: sp.Expr, y_eq: sp.Expr) -> tuple[sp.Expr, ...]:
    """Coefficients of Eq. 6: c*theta + alpha*y + gamma + beta*y_dd, linear about y_eq."""
    J0 = J.subs(y, y_eq)
    lin = small_angle(torque)
    c, beta = lin.coeff(theta), lin.coeff(y_dd)
    rest = sp.expand(lin - c * theta - beta * y_dd)
    alpha = sp.diff(rest, y).subs(y, y_eq)
    gamma = sp.expand(rest.subs(y, 0))
    return (sp.simplify(c / J0), sp.simplify(alpha / J0), sp.simplify(gamma / J0),
            sp.simplify(beta / J0), J0)


def transform(c: sp.Expr, alpha: sp.Expr, gamma: sp.Expr, beta: sp.Expr) -> tuple[sp.Expr, ...]:
    """Eq. 10-12: v = alpha*y + gamma; X1 = theta - lam*v with lam removing v_dd from X1_dd."""
    lam = sp.Symbol("lambda")
    theta_dd_of_v = c * theta + v + beta / alpha * v_dd  # y = (v - gamma)/alpha, y_dd = v_dd/alpha
    X1_dd = sp.expand(theta_dd_of_v - lam * v_dd)
    lam_value = sp.solve(sp.Eq(X1_dd.coeff(v_dd), 0), lam)[0]
    X1_dd = sp.expand(X1_dd.subs(lam, lam_value).subs(theta, X1 + lam_value * v))
    a_value, b_value = -X1_dd.coeff(X1), X1_dd.coeff(v)
    residual = sp.simplify(X1_dd - (-a_value * X1 + b_value * v))
    if residual != 0:
        raise ValueError(f"Eq. 12 form not reached: residual {residual}")
    return sp.simplify(lam_value), sp.simplify(a_value), sp.simplify(b_value)


@cache
def first_subsystem(model: MechanicalModel, paper_simplification: bool) -> FirstSubsystem:
    """The first subsystem for a model: via Eq. 5 (paper) or the linearisation at y_eq."""
    y_eq = equilibrium(model)
    J, torque = eq5_form(model) if paper_simplification else theta_row(model)
    c, alpha, gamma, beta, delta = linear_theta_equation(J, torque, y_eq)
    lam, a, b = transform(c, alpha, gamma, beta)
    return FirstSubsystem(c, alpha, beta, y_eq, lam, a, b, sp.simplify(delta))
