"""Step 1: the Euler-Lagrange model of Fig. 2, from kinetic and potential energy.

Frame (the paper's convention, Eq. 1): D, the stance foot, at the origin, x horizontal
toward the cart's side, z up. The leg BD makes the angle theta with the vertical,
positive when it leans toward the cart's side (+x). z2 runs along the leg, y2 is
perpendicular to it through B and points to the cart's side. The cart M sits at
A = B + h*z2 + y*y2 (y is the cart's distance from B, on a rail at height h above B),
the body point mass m at C = B - y_m*y2 (y_m is the body's distance from B, on the
other side). u_c pushes the cart along +y2; viscous friction -b*y_dot acts on it. The
ankle-assisted variant adds the ankle servo's torque tau on the leg about D (positive
along +theta); the flat sole bounds it through the centre of pressure.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import sympy as sp

from derive.symbols import (
    I_c,
    L,
    M,
    b,
    g,
    h,
    m,
    t,
    tau,
    theta,
    theta_d,
    theta_dd,
    theta_f,
    to_plain,
    u_c,
    y,
    y_d,
    y_dd,
    y_f,
    y_m,
)


@dataclass(frozen=True)
class MechanicalModel:
    """mass @ [theta_ddot, y_ddot] = forcing, both in plain symbols."""

    name: str
    mass: sp.Matrix
    forcing: sp.Matrix
    kinetic: sp.Expr | None = None
    potential: sp.Expr | None = None

    def __post_init__(self) -> None:  # immutable, so a model can key the derivation's caches
        object.__setattr__(self, "mass", sp.ImmutableMatrix(self.mass))
        object.__setattr__(self, "forcing", sp.ImmutableMatrix(self.forcing))

    def accelerations(self) -> sp.Matrix:
        return sp.simplify(self.mass.LUsolve(self.forcing))

    def equations(self) -> sp.Matrix:
        """Residual form: mass @ qdd - forcing = 0."""
        return self.mass * sp.Matrix([theta_dd, y_dd]) - self.forcing


def axes() -> tuple[sp.Matrix, sp.Matrix]:
    """z2 along the leg and y2 across it toward the cart's side, in the frame (x, z) at D."""
    return (sp.Matrix([sp.sin(theta_f), sp.cos(theta_f)]),
            sp.Matrix([sp.cos(theta_f), -sp.sin(theta_f)]))


def positions() -> tuple[sp.Matrix, sp.Matrix]:
    e_z2, e_y2 = axes()
    r_B = L * e_z2
    r_C = r_B - y_m * e_y2
    r_A = r_B + h * e_z2 + y_f * e_y2
    return r_C, r_A


def pythagoras(expr: sp.Expr, angle: sp.Expr) -> sp.Expr:
    """expr expanded with every even power of sin(angle) written in cos(angle): the one
    identity the energies and the equations of motion need (sin^2 + cos^2 = 1)."""
    def even_sine(e: sp.Basic) -> bool:
        return e.is_Pow and e.base == sp.sin(angle) and e.exp.is_even

    expanded = sp.expand(expr)
    return sp.expand(expanded.replace(even_sine, lambda e: (1 - sp.cos(angle)**2)**(e.exp // 2)))


@cache
def energies() -> tuple[sp.Expr, sp.Expr]:
    r_C, r_A = positions()
    v_C, v_A = r_C.diff(t), r_A.diff(t)
    kinetic = (m * v_C.dot(v_C) + M * v_A.dot(v_A) + I_c * theta_f.diff(t) ** 2) / 2
    potential = m * g * r_C[1] + M * g * r_A[1]
    return pythagoras(kinetic, theta_f), sp.expand(potential)


@cache
def derived_model(ankle: bool = False) -> MechanicalModel:
    """Euler-Lagrange: d/dt(dT/dq_dot) - dT/dq + dV/dq = Q_q (Q_theta = tau with the ankle)."""
    kinetic, potential = energies()
    lagrangian = kinetic - potential
    generalised_forces = {theta_f: tau if ankle else sp.Integer(0), y_f: u_c - b * y_f.diff(t)}
    rows = []
    for q, force in generalised_forces.items():
        lhs = lagrangian.diff(q.diff(t)).diff(t) - lagrangian.diff(q)
        rows.append(pythagoras(to_plain(lhs - force), theta))
    qdd = [theta_dd, y_dd]
    mass = sp.Matrix(2, 2, lambda i, j: sp.factor_terms(rows[i].coeff(qdd[j])))
    forcing = sp.Matrix([sp.factor_terms(sp.expand(-(rows[i] - mass[i, 0] * theta_dd
                                                       - mass[i, 1] * y_dd)))
                         for i in range(2)])
    name = "derived-ankle" if ankle else "derived"
    return MechanicalModel(name, mass, forcing, to_plain(kinetic), to_plain(potential))


@cache
def linearised(model: MechanicalModel, y_eq: sp.Expr, det: sp.Symbol
               ) -> tuple[sp.Expr, sp.Matrix, sp.Matrix, sp.Matrix]:
    """det M, A, B (u_c) and B_tau of x_dot = f(x) about the equilibrium theta = 0,
    y = y_eq, at rest, each entry over the symbol `det` that stands for det M there.

    With M(q) q_dd = F, d(M^-1 F) = M^-1 dF - M^-1 dM M^-1 F, and F = 0 at the equilibrium,
    so only M and the derivatives of F are evaluated there: no trigonometry is left, and
    M^-1 = adj(M) / det M puts every entry over the same denominator."""
    x = [theta, theta_d, y, y_d]
    at_eq = {theta: 0, theta_d: 0, y_d: 0, u_c: 0, tau: 0, y: y_eq}
    residual = model.forcing.subs(at_eq).applyfunc(sp.cancel)
    if residual != sp.zeros(2, 1):
        raise ValueError(f"{model.name}: y_eq is not an equilibrium (F = {list(residual)})")
    mass = model.mass.subs(at_eq)
    jac = model.forcing.jacobian(sp.Matrix([*x, u_c, tau])).subs(at_eq)
    acc = (mass.adjugate() * jac).applyfunc(lambda e: sp.factor(sp.cancel(e)) / det)
    A = sp.zeros(4, 4)
    A[0, 1] = A[2, 3] = 1
    for i, row in ((1, 0), (3, 1)):
        A[i, :] = acc[row, :4]
    B = sp.Matrix([0, acc[0, 4], 0, acc[1, 4]])
    B_tau = sp.Matrix([0, acc[0, 5], 0, acc[1, 5]])
    return sp.factor(sp.cancel(mass.det())), A, B, B_tau


def state_space(model: MechanicalModel) -> tuple[sp.Matrix, sp.Matrix]:
    """x = [theta, theta_dot, y, y_dot]; returns (x, f(x, u_c))."""
    acc = model.accelerations()
    x = sp.Matrix([theta, theta_d, y, y_d])
    return x, sp.Matrix([theta_d, acc[0], y_d, acc[1]])
