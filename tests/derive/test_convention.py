"""The derived linearisation against an independent derivation in the paper's convention:
theta positive toward the cart's side, y the cart's distance from B, y_m the body's distance
on the other side (Eq. 1). Built with sympy.physics.mechanics (frames, points, Kane's
method, gravity and the cart force as applied forces), not from derive/lagrange.py."""

import json

import numpy as np
import pytest
import sympy as sp
from sympy.physics import mechanics as me

from codegen.programs import design
from derive.params import load

from ..conftest import PARAMS, REPO

ROBOT = ("L", "m", "M", "y_m", "b", "g", "I_c", "h")


def _kane_linearisation(robot: dict[str, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A, B (u_c) and B_tau at the equilibrium, x = [theta, theta_dot, y, y_dot]."""
    q1, q2, u1, u2 = me.dynamicsymbols("q1 q2 u1 u2")
    F, T = sp.symbols("F T")
    L, m, M, y_m, b, g, I_c, h = (robot[k] for k in ROBOT)
    N = me.ReferenceFrame("N")  # N.x toward the cart's side, N.y up
    leg = N.orientnew("leg", "Axis", (-q1, N.z))  # leg.y along the leg, leaning to +x for q1 > 0
    D = me.Point("D")
    D.set_vel(N, 0)
    B = D.locatenew("B", L * leg.y)
    B.v2pt_theory(D, N, leg)
    C = B.locatenew("C", -y_m * leg.x)
    C.v2pt_theory(D, N, leg)
    A = B.locatenew("A", h * leg.y + q2 * leg.x)
    A.set_vel(leg, u2 * leg.x)
    A.v1pt_theory(D, N, leg)
    A_leg = B.locatenew("A_leg", h * leg.y + q2 * leg.x)  # the rail point under the cart
    A_leg.v2pt_theory(D, N, leg)
    body = me.RigidBody("body", C, leg, m, (me.inertia(leg, 0, 0, I_c), C))
    cart = me.Particle("cart", A, M)
    drive = F - b * u2
    loads = [(C, -m * g * N.y), (A, -M * g * N.y), (A, drive * leg.x), (A_leg, -drive * leg.x),
             (leg, -T * N.z)]  # the ankle torque T acts along +theta
    kane = me.KanesMethod(N, q_ind=[q1, q2], u_ind=[u1, u2], kd_eqs=[q1.diff() - u1, q2.diff() - u2])
    kane.kanes_equations([body, cart], loads)
    acc = kane.mass_matrix.LUsolve(kane.forcing)
    x = [q1, u1, q2, u2]
    f = sp.Matrix([u1, acc[0], u2, acc[1]])
    at_eq = {q1: 0, u1: 0, u2: 0, q2: m * y_m / M, F: 0, T: 0}
    jac = lambda v: np.array(f.jacobian(v).subs(at_eq).evalf(), dtype=float)  # noqa: E731
    return jac(x), jac([F]), jac([T])


def _robots() -> list[dict[str, float]]:
    rng = np.random.default_rng(7)
    shipped = [load(p).robot() for p in PARAMS]
    random = {"L": rng.uniform(0.3, 0.6), "m": rng.uniform(2, 6), "M": rng.uniform(1, 3),
              "y_m": rng.uniform(0.02, 0.06), "b": rng.uniform(1, 8), "g": 9.81,
              "I_c": rng.uniform(0.0, 0.05), "h": rng.uniform(0.0, 0.05)}
    return [*shipped, random]


@pytest.mark.parametrize("robot", _robots(), ids=[*(p.stem for p in PARAMS), "random"])
def test_linearisation_matches_an_independent_derivation(robot):
    A_ind, B_ind, Bt_ind = _kane_linearisation(robot)
    p = load(PARAMS[0]).replace(**robot)
    d = design(p, "ankle-assist")
    A, B = d.linear()
    Bt = d.linearisation.B_tau.reshape(4, 1)
    np.testing.assert_allclose(A, A_ind, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(B, B_ind, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(Bt, Bt_ind, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("path", PARAMS, ids=lambda p: p.stem)
def test_committed_linearisation_is_in_the_papers_convention(path):
    """Tilting toward the cart and moving the cart outward both tip the robot further toward
    the cart (Eq. 1's +M g L sin(theta) and +M g y cos(theta)); pushing the cart outward
    tips it back (the reaction of M y_ddot on the rail)."""
    A_ind, B_ind, Bt_ind = _kane_linearisation(load(path).robot())
    for design_name in ("corrected", "ankle-assist"):
        linear = json.loads((REPO / "generated" / design_name / path.stem / "design.json")
                            .read_text())["linear"]
        np.testing.assert_allclose(linear["A"], A_ind, rtol=1e-10, atol=1e-12)
        B = np.array(linear["B"])  # columns u_c, tau; tau's zero without an ankle loop
        np.testing.assert_allclose(B[:, :1], B_ind, rtol=1e-10, atol=1e-12)
        tau = Bt_ind.ravel() if design_name == "ankle-assist" else np.zeros(4)
        np.testing.assert_allclose(B[:, 1], tau, rtol=1e-10, atol=1e-12)
    assert A_ind[1, 0] > 0 and A_ind[1, 2] > 0 and B_ind[1, 0] < 0
