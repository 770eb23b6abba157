"""Output sensitivity of the discrete first-subsystem loop, and the bound a right-half-plane
zero puts on it.

The loop is broken at the measured tilt, theta_m = theta + d: S(z) is the transfer from d to
theta_m with the plant of Eq. 12 (exact zero-order hold, output theta = X1 + lam*v) and the
discrete controller (observer and feedback) as generated, saturations left out. For the
ankle loop the same construction applies with X1 = theta, v = tau and lam = 0.

Any stabilising controller of a plant with a real RHP zero z and a real RHP pole p has
||S||_inf >= |z + p| / |z - p| (the maximum modulus principle); the cart-only design on the
derived model has such a zero from theta_dd = c*theta + alpha*(y - y_eq) + beta*y_dd.
"""

from __future__ import annotations

import numpy as np

from derive.groups import HeldLoop

GRID = 4000


def compensator(v: HeldLoop, lam: float) -> tuple[float, float, float, float]:
    """(A, B, C, D) of the loop's compensator, theta_m -> command (v or tau), state eta,
    unsaturated: Eq. 16 with X1 = theta_m - lam*v solved for v = D*theta_m + C*eta, then
    the observer of Eq. 13-15 on that X1 and v."""
    k1, k2, Ke = v.k1_d, v.k2_d, v.K_e_d
    loop = 1.0 - lam * (k1 + k2 * Ke)
    D, C = -(k1 + k2 * Ke) / loop, -k2 / loop
    X1_theta, X1_eta = 1.0 - lam * D, -lam * C          # X1 = X1_theta*theta_m + X1_eta*eta
    A = v.obs_x2 * (1.0 + Ke * X1_eta) + v.obs_x1 * X1_eta + v.obs_v * C
    B = (v.obs_x2 * Ke + v.obs_x1) * X1_theta + v.obs_v * D
    return A, B, C, D


def _loop_matrices(v: HeldLoop, lam: float) -> tuple[np.ndarray, ...]:
    """(A, B, C, D) of d -> theta_m; state [X1, X2, eta]; `v` is a loop's group of the design
    program (the tilt loop, or a loop kind's own, derive/designs/loops/)."""
    Phi = np.array([[v.Phi_aa, v.Phi_ab], [v.Phi_ba, v.Phi_bb]])
    Gam = np.array([v.Gamma_a, v.Gamma_b])
    A_c, B_c, C_c, D_c = compensator(v, lam)
    # theta_m = X1 + lam*u + d with u = C_c*eta + D_c*theta_m, as rows over [X1, X2, eta, d]
    theta_m = np.array([1.0, 0.0, lam * C_c, 1.0]) / (1.0 - lam * D_c)
    u = D_c * theta_m + np.array([0.0, 0.0, C_c, 0.0])
    eta_next = B_c * theta_m + np.array([0.0, 0.0, A_c, 0.0])
    plant_next = np.column_stack([Phi, np.zeros((2, 2))]) + np.outer(Gam, u)
    M = np.vstack([plant_next, eta_next])
    return M[:, :3], M[:, 3:], theta_m[None, :3], theta_m[None, 3:]


def peak(v: HeldLoop, Ts: float, lam: float) -> float:
    """max over the unit circle of |S(e^{j w Ts})|; inf if the loop is not stable."""
    A, B, C, D = _loop_matrices(v, lam)
    if np.abs(np.linalg.eigvals(A)).max() >= 1.0:
        return float("inf")
    z = np.exp(1j * np.linspace(0.0, np.pi, GRID))
    resolvent = z[:, None, None] * np.eye(A.shape[0]) - A
    response = C @ np.linalg.solve(resolvent, np.broadcast_to(B, (GRID, *B.shape))) + D
    return float(np.abs(response[:, 0, 0]).max())


def rhp_bound(c: float, alpha: float, beta: float) -> dict[str, float | None]:
    """Zero and pole of theta/y = (beta s^2 + alpha)/(s^2 - c) and the bound they imply."""
    pole = float(np.sqrt(c)) if c > 0 else None
    zero = float(np.sqrt(-alpha / beta)) if beta != 0 and -alpha / beta > 0 else None
    bound = 1.0 if pole is None or zero is None else abs(zero + pole) / abs(zero - pole)
    return {"rhp_zero": zero, "rhp_pole": pole, "lower_bound": float(bound)}
