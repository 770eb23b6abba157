"""Numbers for one parameter file: the cached symbolic program evaluated, plus checks.

For `model="paper"` every number follows the paper's own definitions (Eq. 6, 11, 12
with B = [0; b], 18, 23, 31) and I_c, h are ignored; `model="derived"` uses the
Euler-Lagrange model linearised about its equilibrium.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from derive.params import ParamError, Params
from derive.program import evaluator

LOOP_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Design:
    model: str
    params: Params
    values: dict[str, float]
    A_m: np.ndarray
    B_m: np.ndarray
    Phi_m: np.ndarray
    Gamma_m: np.ndarray

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    @property
    def K(self) -> list[float]:
        return [self["k1"], self["k2"]]

    @property
    def K_d(self) -> list[float]:
        return [self["k1_d"], self["k2_d"]]

    @property
    def P(self) -> list[list[float]]:
        return [[self["P11"], self["P12"]], [self["P12"], self["P22"]]]

    def linear(self) -> tuple[np.ndarray, np.ndarray]:
        A = np.array([[self[f"A{i}{j}"] for j in range(4)] for i in range(4)])
        B = np.array([[self[f"B{i}"]] for i in range(4)])
        return A, B

    def to_json(self) -> dict[str, object]:
        A, B = self.linear()
        p = self.params
        return {
            "params": p.path, "model": self.model,
            "delta": self["delta"], "a": self["a"], "b": self["b12"], "y_eq": self["y_eq"],
            "lambda": self["lam"], "alpha": self["alpha"],
            "K": self.K, "Ke": self["K_e"], "K_d": self.K_d, "Ke_d": self["K_e_d"],
            "loop_denominator": self["loop_c"], "loop_denominator_d": self["loop_d"],
            "Kx": [self["Kx1"], self["Kx2"]], "Kr": self["Kr"], "P": self.P,
            "A_m": self.A_m.tolist(), "B_m": self.B_m.ravel().tolist(),
            "reference_dc_gain": reference_dc_gain(self.A_m, self.B_m),
            "poles": list(p.poles), "observer_pole": p.observer_pole, "Ts": p.Ts,
            "linear": {"state": ["theta", "theta_dot", "y", "y_dot"], "input": ["u_c"],
                       "A": A.tolist(), "B": B.tolist(),
                       "eigenvalues": _eig_list(A)},
        }


def _eig_list(A: np.ndarray) -> list[list[float]]:
    return [[float(e.real), float(e.imag)] for e in sorted(np.linalg.eigvals(A), key=np.real)]


def reference_dc_gain(A_m: np.ndarray, B_m: np.ndarray) -> float:
    """Steady-state y_m / r of the reference model (Eq. 18)."""
    return float(-(np.linalg.solve(A_m, B_m))[0, 0])


def zoh(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation through the augmented matrix exponential."""
    from scipy.linalg import expm

    n, k = B.shape
    aug = np.zeros((n + k, n + k))
    aug[:n, :n], aug[:n, n:] = A, B
    E = expm(aug * Ts)
    return E[:n, :n], E[:n, n:]


def paper_reference_model(p: Params) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 18 as printed: A_m = [[0, 1], [-1, -b/M]], B_m = [0; -b/M]."""
    return (np.array([[0.0, 1.0], [-1.0, -p.b / p.M]]), np.array([[0.0], [-p.b / p.M]]))


def design(p: Params, model: str = "paper") -> Design:
    robot = p.robot()
    if model == "paper":
        robot.update(I_c=0.0, h=0.0)
    values = evaluator(model)(
        robot["L"], robot["m"], robot["M"], robot["y_m"], robot["b"], robot["g"],
        robot["I_c"], robot["h"], p.poles[0], p.poles[1], p.observer_pole, p.Ts,
        p.Q[0][0], p.Q[0][1], p.Q[1][1],
    )
    values = {k: float(v) for k, v in values.items()}
    _check(p, values)
    A_m, B_m = paper_reference_model(p)
    Phi_m, Gamma_m = zoh(A_m, B_m, p.Ts)
    return Design(model, p, values, A_m, B_m, Phi_m, Gamma_m)


def _check(p: Params, values: dict[str, float]) -> None:
    if not all(np.isfinite(v) for v in values.values()):
        bad = sorted(k for k, v in values.items() if not np.isfinite(v))
        raise ParamError(p.path, "design.poles", f"the design is not finite ({', '.join(bad)})")
    if abs(values["b12"]) < 1e-12:
        raise ParamError(p.path, "robot.y_m", "Eq. 12 loses its input (b = 0): uncontrollable")
    for name in ("loop_c", "loop_d"):
        if abs(values[name]) < LOOP_TOLERANCE:
            raise ParamError(p.path, "design.poles",
                             f"the algebraic loop X1 = theta - lam*v, v = -K x_hat is singular "
                             f"(1 - lam*(k1 + k2*K_e) = {values[name]:.3g})")
    if not (p.y_min <= values["y_eq"] <= p.y_max):
        raise ParamError(p.path, "limits.y_max",
                         f"the equilibrium y_eq = {values['y_eq']:.4f} m is outside the travel "
                         f"[{p.y_min}, {p.y_max}]")


def design_json(p: Params, model: str) -> dict[str, object]:
    return design(p, model).to_json()

