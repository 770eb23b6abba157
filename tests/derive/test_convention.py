"""The derived linearisation against an independent derivation in the paper's convention:
theta positive toward the cart's side, y the cart's distance from B, y_m the body's distance
on the other side (Eq. 1). The independent derivation is the independent robot's of
sim/ident/sources.py: sympy.physics.mechanics (frames, points, Kane's method, gravity and the
cart force as applied forces), not derive/lagrange.py."""

import json

import numpy as np
import pytest
import sympy as sp

from codegen.programs import design
from derive.params import load
from sim.ident.sources import kane_equations

from ..conftest import PARAMS, REPO


def _kane_linearisation(robot: dict[str, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A, B (u_c) and B_tau at the equilibrium, x = [theta, theta_dot, y, y_dot], of the
    independent robot's mechanics (sim/ident/sources.py kane_equations: Kane's method, not
    derive/lagrange.py's Euler-Lagrange)."""
    mass, forcing, symbols = kane_equations()
    theta, y, theta_dot, y_dot, u_c, tau, *keys = symbols
    values = {s: robot[str(s)] for s in keys}
    acc = mass.subs(values).LUsolve(forcing.subs(values))
    f = sp.Matrix([theta_dot, acc[0], y_dot, acc[1]])
    at_eq = {theta: 0, theta_dot: 0, y_dot: 0, y: robot["m"] * robot["y_m"] / robot["M"], u_c: 0,
             tau: 0}
    jac = lambda v: np.array(f.jacobian(v).subs(at_eq).evalf(), dtype=float)  # noqa: E731
    return jac([theta, theta_dot, y, y_dot]), jac([u_c]), jac([tau])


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
