"""The typed groups of a design's numbers, one per group of the design program
(derive/program.py): each field is named as the program returns it."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np


class _Group:
    """A group of the design program, its fields named as the program returns them."""

    @classmethod
    def of(cls, numbers: dict[str, float]):  # noqa: ANN206
        return cls(**{f.name: numbers[f.name] for f in fields(cls)})


@dataclass(frozen=True)
class FirstSubsystem(_Group):
    """Eq. 6 about y_eq (Eq. 7), v = alpha*(y - y_eq) (Eq. 10) and Eq. 11-12's
    X1_dd = -a*X1 + b*v with X1 = theta - lam*v; omega = sqrt(-a)."""

    y_eq: float
    delta: float
    alpha: float
    beta: float
    c: float
    lam: float
    a: float
    b: float
    omega: float


@dataclass(frozen=True)
class HeldLoop(_Group):
    """A loop of Eq. 12's form held by pole placement and Ogata's minimum-order observer:
    continuous gains (Eq. 16, 14), the zero-order hold, the direct discrete gains and the
    observer's update coefficients (derive/observer.py)."""

    k1: float
    k2: float
    K_e: float
    Phi_aa: float
    Phi_ab: float
    Phi_ba: float
    Phi_bb: float
    Gamma_a: float
    Gamma_b: float
    k1_d: float
    k2_d: float
    K_e_d: float
    obs_x2: float
    obs_x1: float
    obs_v: float
    eta_start_d: float  # eta = eta_start_d * theta at the first valid sample (X2_hat = 0)

    @property
    def K(self) -> list[float]:
        return [self.k1, self.k2]

    @property
    def K_d(self) -> list[float]:
        return [self.k1_d, self.k2_d]


@dataclass(frozen=True)
class TiltLoop(HeldLoop):
    """Eq. 12-16 on X1 through the cart; loop_c, loop_d: 1 - lam*(k1 + k2*K_e), continuous
    and discrete (the algebraic loop's denominator)."""

    loop_c: float
    loop_d: float


@dataclass(frozen=True)
class Mrac:
    """Eq. 18's reference model (A_m, B_m), Eq. 23's matching gains and Eq. 31's P."""

    K_x: tuple[float, float]
    K_r: float
    P: tuple[tuple[float, float], tuple[float, float]]
    A_m: np.ndarray
    B_m: np.ndarray

    @classmethod
    def of(cls, n: dict[str, float]) -> Mrac:
        return cls((n["Kx1"], n["Kx2"]), n["Kr"], ((n["P11"], n["P12"]), (n["P12"], n["P22"])),
                   np.array([[0.0, 1.0], [n["Am10"], n["Am11"]]]), np.array([[0.0], [n["Bm1"]]]))


@dataclass(frozen=True)
class Linearisation:
    """x_dot = A x + B u_c (+ B_tau tau) of the full model about its equilibrium,
    x = [theta, theta_dot, y - y_eq, y_dot]."""

    A: np.ndarray
    B: np.ndarray              # (4, 1)
    B_tau: np.ndarray | None   # (4,), with an ankle loop

    @classmethod
    def of(cls, n: dict[str, float]) -> Linearisation:
        A = np.array([[n[f"A{i}{j}"] for j in range(4)] for i in range(4)])
        B = np.array([[n[f"B{i}"]] for i in range(4)])
        B_tau = np.array([n[f"Bt{i}"] for i in range(4)]) if "Bt0" in n else None
        return cls(A, B, B_tau)
