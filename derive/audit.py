"""Step 3: the published equations against the derived model, term by term.

Both sides are brought to the printed form of each equation, expanded into
monomials of the motion variables (theta_ddot, y_ddot, theta_dot, y_dot, sin, cos,
theta, y, u_c), and the coefficients are compared with sympy. Nothing about where
they differ is written here: the differences come out of the comparison.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp

from derive import published as pub
from derive.backstepping import (
    cart_row,
    eq5_form,
    equilibrium,
    linear_theta_equation,
    small_angle,
    theta_row,
    transform,
)
from derive.lagrange import MechanicalModel, derived_model
from derive.symbols import I_c, h, theta, theta_d, theta_dd, u_c, y, y_d, y_dd, y_m

_S, _C = sp.symbols("S C")
GENERATORS = (theta_dd, y_dd, theta_d, y_d, _S, _C, theta, y, u_c)
_NAMES = {_S: sp.Symbol("sin(theta)"), _C: sp.Symbol("cos(theta)")}


@dataclass
class Entry:
    equation: str
    title: str
    differences: list[dict[str, object]] = field(default_factory=list)

    @property
    def agrees(self) -> bool:
        return not self.differences

    def to_json(self) -> dict[str, object]:
        return {"equation": self.equation, "title": self.title, "agrees": self.agrees,
                "differences": self.differences}


def monomials(expr: sp.Expr) -> dict[str, sp.Expr]:
    """Coefficient of each monomial in the motion variables, keyed by the monomial's text."""
    expr = sp.expand(sp.expand_trig(expr)).subs({sp.sin(theta): _S, sp.cos(theta): _C})
    terms: dict[str, sp.Expr] = {}
    for powers, coeff in sp.Poly(expr, *GENERATORS).terms():
        mono = sp.Mul(*[gen**k for gen, k in zip(GENERATORS, powers, strict=True)])
        terms[str(mono.subs(_NAMES))] = sp.factor(coeff)
    return terms


def _differ(a: sp.Expr, b: sp.Expr) -> bool:
    return sp.simplify(a - b) != 0


def compare(published: dict[str, sp.Expr], derived: dict[str, sp.Expr]) -> list[dict]:
    out = []
    for term in sorted(set(published) | set(derived)):
        p, d = published.get(term, sp.Integer(0)), derived.get(term, sp.Integer(0))
        if _differ(p, d):
            paper_geometry = {I_c: 0, h: 0}
            out.append({"term": term, "published": str(p), "derived": str(d),
                        "persists_with_I_c_h_zero": _differ(p, d.subs(paper_geometry))})
    return out


def _prefixed(prefix: str, terms: dict[str, sp.Expr]) -> dict[str, sp.Expr]:
    return {f"{prefix}{k}": v for k, v in terms.items()}


def _fraction(numerator: sp.Expr, denominator: sp.Expr) -> dict[str, sp.Expr]:
    return {"denominator": sp.expand(denominator), **_prefixed("numerator: ", monomials(numerator))}


def _eq6(model: MechanicalModel) -> sp.Expr:
    J, torque = eq5_form(model)
    c, alpha, gamma, beta, _ = linear_theta_equation(J, torque, equilibrium(model))
    return c * theta + alpha * y + gamma + beta * y_dd


def _eq9_rows(theta_eq: sp.Expr, cart_eq: sp.Expr) -> dict[str, sp.Expr]:
    return {**_prefixed("theta_ddot = ", monomials(theta_eq)),
            **_prefixed("y_ddot = ", monomials(cart_eq))}


def audit(model: MechanicalModel | None = None) -> list[Entry]:
    model = model or derived_model()
    J, torque = theta_row(model)
    J5, torque5 = eq5_form(model)
    eq6_derived = _eq6(model)
    cart = cart_row(model)
    cart_small = small_angle(cart)
    published_y_eq = sp.solve(pub.eq7_residual, y)[0]
    c, alpha, gamma, beta, _ = linear_theta_equation(J5, torque5, equilibrium(model))
    lam, a, b = transform(c, alpha, gamma, beta)
    entries = [
        ("1", "torque about D", monomials(pub.eq1_tau), monomials(torque)),
        ("3", "theta_ddot, full", _fraction(pub.eq1_tau, pub.eq3_denominator),
         _fraction(torque, J)),
        ("5", "theta_ddot, y^2 << L^2 and small angle",
         _fraction(pub.eq5_numerator, pub.eq5_denominator), _fraction(torque5, J5)),
        ("6", "theta_ddot in delta form", monomials(pub.eq6_theta_dd), monomials(eq6_derived)),
        ("7", "equilibrium cart position", {"y": published_y_eq}, {"y": equilibrium(model)}),
        ("8", "cart y_ddot", monomials(pub.eq8_y_dd), monomials(cart)),
        ("9", "the combined system", _eq9_rows(pub.eq6_theta_dd, pub.eq8_y_dd),
         _eq9_rows(eq6_derived, cart_small)),
        ("11", "X1 = theta - lam*v, a, b of Eq. 12",
         {"lambda": pub.eq11_lambda, "a": pub.eq11_a, "b": pub.eq11_b},
         {"lambda": lam, "a": a, "b": b}),
    ]
    return [Entry(eq, title, compare(p, d)) for eq, title, p, d in entries]


def mirrored(model: MechanicalModel) -> MechanicalModel:
    """The same model with y and y_m measured the other way (a sign-convention check)."""
    flip = {y: -y, y_d: -y_d, y_dd: -y_dd, y_m: -y_m, u_c: -u_c}
    T = sp.diag(1, -1)
    mass = T * model.mass.subs(flip, simultaneous=True) * T
    forcing = T * model.forcing.subs(flip, simultaneous=True)
    return MechanicalModel(f"{model.name}-mirrored", mass, forcing)


def audit_json() -> dict[str, object]:
    model = derived_model()
    entries = audit(model)
    mirror = audit(mirrored(model))
    return {
        "equations": [e.to_json() for e in entries],
        "summary": {
            "agree": [e.equation for e in entries if e.agrees],
            "differ": [e.equation for e in entries if not e.agrees],
            "differ_with_mirrored_y_convention": [e.equation for e in mirror if not e.agrees],
        },
    }
