"""Plants for the simulator, vectorised over runs: x has shape (n, 4) = theta, theta_dot, y, y_dot.

`paper` is the published Eq. 9; `derived` the full nonlinear Euler-Lagrange model
(I_c, h and every coupling term). Both are derived in derive/ and committed in
generated/program/ (codegen/programs.py); they take
the cart force u and the ankle torque tau (zero for the designs without an ankle loop).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from codegen.programs import plant
from derive.params import ROBOT_KEYS


def accelerations(M11, M12, M21, M22, f1, f2):  # noqa: ANN001, ANN201 (arrays or CasADi)
    """(theta_dd, y_dd) from M(q) q_dd = f, by Cramer's rule."""
    det = M11 * M22 - M12 * M21
    return (M22 * f1 - M12 * f2) / det, (M11 * f2 - M21 * f1) / det


@dataclass
class Plant:
    name: str
    robot: dict[str, np.ndarray | float]

    def __post_init__(self) -> None:
        self._dynamics, self._energy = plant(self.name)(**{k: self.robot[k] for k in ROBOT_KEYS})

    def terms(self, x: np.ndarray, u: np.ndarray, tau: np.ndarray | float = 0.0
              ) -> tuple[np.ndarray, ...]:
        """M11, M12, M21, M22, f1, f2 (a term of the robot alone may be a number)."""
        return self._dynamics(x[:, 0], x[:, 1], x[:, 2], x[:, 3], u, tau)

    def coupled(self, x: np.ndarray, u: np.ndarray, tau: np.ndarray | float = 0.0,
                out: np.ndarray | None = None) -> np.ndarray:
        """The real closed loop: M(q) q_dd = f(q, q_dot, u, tau) for both coordinates; `out`
        (n, 4 or more) receives d/dt of the four states in its first columns."""
        out = np.empty((x.shape[0], 4)) if out is None else out
        out[:, 0] = x[:, 1]
        out[:, 1], out[:, 3] = accelerations(*self.terms(x, u, tau))
        out[:, 2] = x[:, 3]
        return out

    def cascade(self, x: np.ndarray, u: np.ndarray, y_ref: np.ndarray,
                tau: np.ndarray | float = 0.0) -> np.ndarray:
        """The paper's cascade: the pendulum sees the cart exactly at y_ref (held, so y_dd = 0
        between samples; at a sample the tilt takes Eq. 12's feed-through of the new y_ref,
        sim/loop/simulate.py _simultaneous_step); the real cart is driven by u_c and feels the
        pendulum, but never acts back on it."""
        ideal = np.column_stack([x[:, 0], x[:, 1], y_ref, np.zeros_like(y_ref)])
        M11, M12, M21, M22, f1, f2 = self.terms(ideal, u, tau)
        theta_dd = f1 / M11
        *_, f2_real = self.terms(x, u, tau)
        y_dd = (f2_real - M21 * theta_dd) / M22
        return np.column_stack([x[:, 1], theta_dd, x[:, 3], y_dd])

    def feedthrough(self, x: np.ndarray) -> np.ndarray:
        """beta = -M12/M11 at theta = 0: Eq. 10's L/g*v_dd term, so lam*v = beta*(y - y_eq).

        Eq. 12 keeps X1 = theta - lam*v continuous while v is held, so in the paper's
        cascade the tilt carries the feed-through beta*(y_ref - y_eq) of the reference.
        """
        at_rest = np.column_stack([np.zeros(len(x)), np.zeros(len(x)), x[:, 2], np.zeros(len(x))])
        M11, M12, *_ = self.terms(at_rest, np.zeros(len(x)))
        return np.broadcast_to(-M12 / M11, (len(x),))

    def energy(self, x: np.ndarray) -> np.ndarray:
        T, V = self._energy(x[:, 0], x[:, 1], x[:, 2], x[:, 3])
        return np.broadcast_to(T + V, (len(x),))


def rk4(f, x: np.ndarray, dt: float | np.ndarray) -> np.ndarray:  # noqa: ANN001
    half = 0.5 * dt
    k1 = f(x)
    k2 = f(x + half * k1)
    k3 = f(x + half * k2)
    k4 = f(x + dt * k3)
    return x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
