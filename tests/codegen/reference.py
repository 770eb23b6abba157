"""A plain numpy implementation of the discrete controller, written from the Design numbers
alone (Eq. 7, 11, 13-16, 18, 20, 37), for back-to-back tests of the generated code."""

from __future__ import annotations

import numpy as np

from derive.design import Design


class ReferenceController:
    def __init__(self, d: Design) -> None:
        self.d, self.p = d, d.params
        self.reset()

    def reset(self) -> None:
        d = self.d
        self.eta = 0.0
        self.x_m = np.array([d["y_eq"], 0.0])
        self.k_x = np.array([d["Kx1"], d["Kx2"]])
        self.k_r = d["Kr"]

    def step(self, theta: float, y: float, y_dot: float) -> tuple[float, float, float, int]:
        d, p = self.d, self.p
        K = np.array(d.K_d)
        Ke, lam, alpha, y_eq = d["K_e_d"], d["lam"], d["alpha"], d["y_eq"]
        # v = -k1*X1 - k2*(eta + Ke*X1), X1 = theta - lam*v
        v = -(K[0] + K[1] * Ke) * theta - K[1] * self.eta
        v /= 1.0 - lam * (K[0] + K[1] * Ke)
        y_ref_raw = y_eq + v / alpha
        y_ref = min(max(y_ref_raw, p.y_min), p.y_max)
        v_applied = alpha * (y_ref - y_eq)
        X1 = theta - lam * v_applied
        X2_hat = self.eta + Ke * X1
        Phi = np.array([[d["Phi_aa"], d["Phi_ab"]], [d["Phi_ba"], d["Phi_bb"]]])
        Gam = np.array([d["Gamma_a"], d["Gamma_b"]])
        eta_next = ((Phi[1, 1] - Ke * Phi[0, 1]) * X2_hat + (Phi[1, 0] - Ke * Phi[0, 0]) * X1
                    + (Gam[1] - Ke * Gam[0]) * v_applied)
        X = np.array([y, y_dot])
        r = y_ref
        u_raw = self.k_x @ X + self.k_r * r
        u_c = min(max(u_raw, -p.F_max), p.F_max)
        e = X - self.x_m
        B = np.array([0.0, 1.0 / p.M])
        ePB = e @ np.array(d.P) @ B
        self.k_x = self.k_x - p.Ts * np.array(p.Gamma_x) @ X * ePB
        self.k_r = self.k_r - p.Ts * p.Gamma_r * ePB * r
        self.x_m = d.Phi_m @ self.x_m + d.Gamma_m[:, 0] * r
        self.eta = eta_next
        status = (4 if y_ref != y_ref_raw else 0) | (8 if abs(u_raw) > p.F_max else 0)
        return u_c, y_ref, v, status
