"""`balance derive`: the equations of a model, readable (text or LaTeX)."""

from __future__ import annotations

import sympy as sp

from derive.backstepping import eq5_form, equilibrium, first_subsystem
from derive.lagrange import MechanicalModel, derived_model
from derive.published import published_model
from derive.symbols import theta_dd, y_dd


def model_named(name: str) -> MechanicalModel:
    return published_model() if name == "paper" else derived_model()


def sections(name: str) -> list[tuple[str, sp.Basic]]:
    model = model_named(name)
    fs = first_subsystem(model, paper_simplification=(name == "paper"))
    J5, torque5 = eq5_form(model)
    qdd = sp.Matrix([theta_dd, y_dd])
    out: list[tuple[str, sp.Basic]] = []
    if model.kinetic is not None:
        out += [("kinetic energy T", model.kinetic), ("potential energy V", model.potential)]
    out += [
        ("mass matrix M(q) (M(q) q_ddot = f)", model.mass),
        ("forcing f(q, q_dot, u_c)", model.forcing),
        ("equations of motion (= 0)", sp.Eq(model.mass * qdd - model.forcing, sp.zeros(2, 1))),
        ("Eq. 5 form: theta_ddot", sp.Eq(theta_dd, torque5 / J5)),
        ("Eq. 7 equilibrium y_eq", equilibrium(model)),
        ("delta", fs.delta),
        ("Eq. 10 v = alpha*(y - y_eq), alpha", fs.alpha),
        ("Eq. 11 X1 = theta - lambda*v, lambda", fs.lam),
        ("Eq. 11 a", fs.a),
        ("Eq. 11 b", fs.b),
    ]
    return out


def render(name: str, latex: bool) -> str:
    lines = [f"# model: {name}"]
    for title, expr in sections(name):
        body = sp.latex(expr) if latex else sp.pretty(expr, use_unicode=False)
        lines += [f"## {title}", body, ""]
    return "\n".join(lines)
