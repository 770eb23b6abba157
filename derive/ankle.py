"""The ankle-assisted design: a flat foot whose ankle servo holds theta, while the cart
moves the centre of mass until the ankle torque is zero again (the static balance of Eq. 7).

Two loops on the derived model with the ankle torque tau (derive/lagrange.py):
- the ankle loop, theta_dd = c*theta + tau/J0 about y_eq, has the form of Eq. 12 with
  X1 = theta and v = tau, so it is designed exactly like the paper's first subsystem
  (pole placement, Ogata's minimum-order observer for theta_dot), with no algebraic loop;
- the balance loop integrates the ankle torque into the cart reference,
  xi_dot = k_b*tau, y_ref = y_eq + xi, with k_b chosen so that the quasi-static ankle
  torque decays as exp(p_b*t). The cart itself is the MRAC of Eq. 17-37.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import sympy as sp

from derive.backstepping import equilibrium, linear_theta_equation, theta_row
from derive.lagrange import MechanicalModel
from derive.symbols import M, g, m, tau, y

mu_a1, mu_a2, s_a, p_b = sp.symbols("mu_a1 mu_a2 s_a p_b", real=True)
half_width = sp.Symbol("w_foot", positive=True)
cop_margin = sp.Symbol("cop_margin", positive=True)


@dataclass(frozen=True)
class AnkleSubsystem:
    """theta_dd = c*theta + alpha*(y - y_eq) + beta*y_dd + b_tau*tau, linear about y_eq."""

    c: sp.Expr
    alpha: sp.Expr
    beta: sp.Expr
    b_tau: sp.Expr
    y_eq: sp.Expr
    J0: sp.Expr


@cache
def ankle_subsystem(model: MechanicalModel) -> AnkleSubsystem:
    at_rest = MechanicalModel(model.name, model.mass, model.forcing.subs(tau, 0))
    y_eq = equilibrium(at_rest)
    J, torque = theta_row(model)
    c, alpha, _, beta, J0 = linear_theta_equation(J, torque.subs(tau, 0), y_eq)
    b_tau = sp.simplify(sp.diff(torque, tau) / J0)
    return AnkleSubsystem(c, alpha, beta, b_tau, y_eq, J0)


def torque_limit() -> sp.Expr:
    """|tau| <= margin (M + m) g w: the centre of pressure stays inside the given fraction
    of the sole (massless leg), so a lighter robot than the nominal one keeps its foot flat."""
    return cop_margin * (M + m) * g * half_width


def balance_gain(s: AnkleSubsystem, k1: sp.Expr) -> sp.Expr:
    """k_b in xi_dot = k_b*tau such that the quasi-static torque obeys tau_dot = p_b*tau.

    With tau = -k1*theta - k2*theta_dot holding theta, at rest
    J0*(c*theta + alpha*(y - y_eq)) + tau = 0, so tau = G*(y - y_eq) with
    G = -J0*alpha*k1/(k1 - J0*c); y follows y_ref = y_eq + xi, so tau_dot = G*k_b*tau.
    """
    theta_s, k_b = sp.symbols("theta_s k_b")
    static = sp.solve(sp.Eq(s.J0 * (s.c * theta_s + s.alpha * (y - s.y_eq)) - k1 * theta_s, 0),
                      theta_s)[0]
    G = sp.diff(-k1 * static, y)
    return sp.simplify(sp.solve(sp.Eq(G * k_b, p_b), k_b)[0])
