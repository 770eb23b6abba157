"""A plain numpy implementation of the discrete controller, written from the Design numbers
alone (Eq. 7, 11, 13-16, 18, 20, 37 and the ankle loop), for back-to-back tests of the
generated code. Returns (u_c, y_ref, v, status, tau) like balance_step; around the blocks it
follows derive/contract.py's fault rules, as the generated code does."""

from __future__ import annotations

import numpy as np

from derive.contract import FAULT, INPUT_NAMES, RESTART_ON_FAULT, input_limits, safe_outputs
from derive.contract import STATUS_BIT as BIT
from derive.design import Design


def _clip(x: float, lo: float, hi: float) -> float:
    return min(max(x, lo), hi)


class ReferenceController:
    def __init__(self, d: Design) -> None:
        self.d, self.p = d, d.params
        self.reset()

    def reset(self) -> None:
        d = self.d
        if d.spec.loop.drives_cart:
            c = d.own_loop.lqg
            self.x_p, self.ring, self.z, self.tilt_prev = np.zeros(c.n), np.zeros(2 * c.delay), 0.0, 0.0
        self.eta = 0.0
        self.started = 0.0  # as derive/contract.py RESTART_ON_FAULT resets it
        self.xi = 0.0
        self.x_m = np.array([d.first.y_eq, 0.0])
        self.k = np.array([d.mrac.K_x[0], d.mrac.K_x[1], d.mrac.K_r])

    def _backstepping(self, theta: float) -> tuple[float, float, float, int]:
        d, p = self.d, self.p
        k1, k2 = d.tilt_loop.K_d
        Ke, lam, alpha, y_eq = d.tilt_loop.K_e_d, d.first.lam, d.first.alpha, d.first.y_eq
        if not self.started:  # X2_hat = 0: v = -k1*X1 with X1 = theta - lam*v
            self.eta = -Ke * theta / (1.0 - lam * k1)
        # v = -k1*X1 - k2*(eta + Ke*X1), X1 = theta - lam*v
        v = (-(k1 + k2 * Ke) * theta - k2 * self.eta) / (1.0 - lam * (k1 + k2 * Ke))
        y_ref_raw = y_eq + v / alpha
        y_ref = _clip(y_ref_raw, p.y_min, p.y_max)
        v_applied = alpha * (y_ref - y_eq)
        X1 = theta - lam * v_applied
        self.eta = self._observer(X1, v_applied, Ke, self.d.tilt_loop)
        return y_ref, v, 0.0, BIT["Y_REF_SATURATED"] if y_ref != y_ref_raw else 0

    def _observer(self, x_a: float, u: float, Ke: float, v: dict) -> float:
        X2_hat = self.eta + Ke * x_a
        return ((v.Phi_bb - Ke * v.Phi_ab) * X2_hat
                + (v.Phi_ba - Ke * v.Phi_aa) * x_a
                + (v.Gamma_b - Ke * v.Gamma_a) * u)

    def _ankle(self, theta: float) -> tuple[float, float, float, int]:
        d, p, a = self.d, self.p, self.d.own_loop
        Ke = a.K_e_d
        if not self.started:
            self.eta = -Ke * theta
        tau_raw = -a.k1_d * theta - a.k2_d * (self.eta + Ke * theta)
        tau = _clip(tau_raw, -a.tau_max, a.tau_max)
        self.eta = self._observer(theta, tau, Ke, a)
        y_ref_raw = d.first.y_eq + self.xi
        y_ref = _clip(y_ref_raw, p.y_min, p.y_max)
        self.xi = _clip(self.xi + p.Ts * a.k_b * tau, p.y_min - d.first.y_eq, p.y_max - d.first.y_eq)
        status = ((BIT["Y_REF_SATURATED"] if y_ref != y_ref_raw else 0)
                  | (BIT["TAU_SATURATED"] if tau != tau_raw else 0))
        return y_ref, d.first.alpha * (y_ref - d.first.y_eq), tau, status

    def _lqg(self, theta: float, y: float, theta_dot: float) -> tuple[float, float, float, int, float]:
        """derive/lqg.py in the estimator's own basis: the current estimate, the regulator on
        [plant, ring, z], the prediction with the command the actuators now get."""
        d, p, c = self.d, self.p, self.d.own_loop.lqg
        a, started = c.blend, self.started > 0.5
        tilt = (theta - a * (self.tilt_prev + p.Ts * theta_dot)) / (1 - a) if a > 0 and started else theta
        m = np.array([tilt, y - d.first.y_eq, theta_dot])
        x = self.x_p if started else c.start @ np.array([theta, y - d.first.y_eq])
        x_c = x + c.L @ (m - c.C_e @ x)
        n_p = c.n - 1
        u_raw = -c.K @ np.concatenate([x_c[:n_p], self.ring, [self.z]])
        tau_max = d.spec.loop.tau_max(d)
        u = np.array([_clip(u_raw[0], -p.F_max, p.F_max), _clip(u_raw[1], -tau_max, tau_max)])
        applied = self.ring[-2:] if c.delay else u
        self.x_p = c.Phi_e @ x_c + c.Gam_e @ applied
        self.ring = np.concatenate([u, self.ring[:-2]])
        self.z += p.Ts * u[1]
        self.tilt_prev, self.started = theta, 1.0
        status = ((BIT["U_C_SATURATED"] if abs(u_raw[0]) > p.F_max else 0)
                  | (BIT["TAU_SATURATED"] if abs(u_raw[1]) > tau_max else 0))
        return float(u[0]), d.first.y_eq, 0.0, status, float(u[1])

    def _state(self) -> tuple:
        if self.d.spec.loop.drives_cart:
            return (self.x_p.copy(), self.ring.copy(), self.z, self.tilt_prev, self.started)
        return (self.eta, self.started, self.xi, self.x_m.copy(), self.k.copy())

    def _restore(self, held: tuple) -> None:
        if self.d.spec.loop.drives_cart:
            self.x_p, self.ring, self.z, self.tilt_prev, self.started = held
        else:
            self.eta, self.started, self.xi, self.x_m, self.k = held

    def _faulted(self, status: int, flags: int = 0) -> tuple[float, float, float, int, float]:
        """derive/contract.py FAULTS: the state restarted or re-initialised, safe outputs."""
        if FAULT[status].state == "initial":
            self.reset()
        else:
            for name, value in RESTART_ON_FAULT.items():
                setattr(self, name, value)
        safe = safe_outputs(self.d.first.y_eq)
        return safe["u_c"], safe["y_ref"], safe["v"], flags | BIT[status], safe["tau"]

    def step(self, theta: float, y: float, y_dot: float, theta_dot: float = 0.0
             ) -> tuple[float, float, float, int, float]:
        inputs = (theta, y, y_dot, theta_dot)
        if not all(np.isfinite(inputs)):
            return self._faulted("INPUT_NONFINITE")
        limits = input_limits(self.p.y_min, self.p.y_max)
        if not all(limits[n][0] <= x <= limits[n][1] for n, x in zip(INPUT_NAMES, inputs, strict=True)):
            return self._faulted("INPUT_RANGE")
        held = self._state()
        out = (self._lqg(theta, y, theta_dot) if self.d.spec.loop.drives_cart
               else self._valid_step(theta, y, y_dot))
        if not all(np.all(np.isfinite(x)) for x in self._state()):
            self._restore(held)
            return self._faulted("STATE_RESET", out[3])
        return out

    def _valid_step(self, theta: float, y: float, y_dot: float) -> tuple[float, float, float, int, float]:
        d, p = self.d, self.p
        y_ref, v, tau, status = (self._ankle if d.spec.loop.kind == "ankle" else self._backstepping)(theta)
        self.started = 1.0
        X = np.array([y, y_dot])
        regressor = np.array([y, y_dot, y_ref])
        u_raw = self.k @ regressor
        u_c = _clip(u_raw, -p.F_max, p.F_max)
        saturated = abs(u_raw) > p.F_max
        e = X - self.x_m
        ePB = e @ np.array(d.mrac.P) @ np.array([0.0, 1.0 / p.M])
        gamma = np.zeros((3, 3))
        gamma[:2, :2], gamma[2, 2] = np.array(p.Gamma_x), p.Gamma_r
        step = -p.Ts * gamma @ regressor * ePB
        self.k = self._adapt(step, saturated, abs(e[0]))
        self.x_m = d.Phi_m @ self.x_m + d.Gamma_m[:, 0] * y_ref
        return u_c, y_ref, v, status | (BIT["U_C_SATURATED"] if saturated else 0), tau

    def _adapt(self, step: np.ndarray, saturated: bool, error: float) -> np.ndarray:
        p = self.p
        if not self.d.robust_adaptation:
            return self.k + step
        if (p.freeze_when_saturated and saturated) or (p.dead_zone > 0 and error < p.dead_zone):
            step = np.zeros(3)
        if not p.projection:
            return self.k + step
        bound, eps = np.array(p.gain_bounds), p.projection_epsilon
        centre = np.array([self.d.mrac.K_x[0], self.d.mrac.K_x[1], self.d.mrac.K_r])
        offset = self.k - centre
        f = ((1 + eps) * offset**2 - bound**2) / (eps * bound**2)
        outward = (f > 0) & (step * offset > 0)
        step = np.where(outward, step * (1 - f), step)
        return np.clip(self.k + step, centre - bound, centre + bound)
