"""Numbers for one parameter file and one design: the cached symbolic program evaluated,
plus checks.

- `paper`: every number follows the paper's own definitions (Eq. 6, 11, 12 with
  B = [0; b], 18 as printed, 23, 31, the plain Eq. 37 law); I_c and h are ignored.
- `corrected`: the same method on the Euler-Lagrange model linearised about its
  equilibrium, with a unit-DC-gain reference model and the robust adaptive law.
- `ankle-assist`: the derived model with the ankle torque (derive/ankle.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType

import numpy as np

from derive.params import ParamError, Params
from derive.program import DESIGNS, evaluator

SHARED_GROUPS = ("first_subsystem", "tilt_loop", "mrac", "linearisation")  # d[name] looks here

# A tilt-loop design (paper, corrected) is refused as near singular where the algebraic
# loop X1 = theta - lam*v, v = -K x_hat has |1 - lam*(k1 + k2*K_e)| < LOOP_MARGIN (its
# output then amplifies the tilt by more than 20 times the state feedback alone), or where a
# gain of K (v per rad of X1, per rad/s of X2) exceeds GAIN_BOUND: with alpha ~ 18 1/s^2,
# 1 mrad of X1 then asks for more than 0.5 m of cart, over three times the whole travel.
LOOP_MARGIN = 0.05
GAIN_BOUND = 1.0e4
MODEL_OF = {"paper": "paper", "corrected": "derived", "ankle-assist": "derived"}
LEGACY_MODEL = {"paper": "paper", "derived": "corrected"}  # `balance design --model`


@dataclass(frozen=True)
class Design:
    name: str
    params: Params
    groups: dict[str, dict[str, float]]  # the design program's named groups
    A_m: np.ndarray
    B_m: np.ndarray
    Phi_m: np.ndarray
    Gamma_m: np.ndarray

    def __getitem__(self, name: str) -> float:
        """A number of the first subsystem, the tilt loop, the MRAC or the linearisation."""
        for group in SHARED_GROUPS:
            if name in self.groups.get(group, {}):
                return self.groups[group][name]
        raise KeyError(name)

    @property
    def ankle_loop(self) -> dict[str, float]:
        """The ankle loop of ankle-assist: the tilt loop's names, on theta_dd = c*theta + b_tau*tau."""
        return self.groups["ankle_loop"]

    @property
    def model(self) -> str:
        return MODEL_OF[self.name]

    @property
    def ankle(self) -> bool:
        return self.name == "ankle-assist"

    @property
    def robust_adaptation(self) -> bool:
        """Projection, dead zone and freezing apply to this toolchain's own designs only."""
        return self.name != "paper"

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

    def adaptation(self) -> dict[str, object]:
        p = self.params
        if not self.robust_adaptation:
            return {"law": "Eq. 37 as published"}
        return {"law": "Eq. 37 with projection" if p.projection else "Eq. 37",
                "projection": p.projection, "gain_bounds_about_matching": list(p.gain_bounds),
                "projection_epsilon": p.projection_epsilon, "dead_zone": p.dead_zone,
                "freeze_when_saturated": p.freeze_when_saturated}

    def sensitivity(self) -> dict[str, object]:
        """Peak of the output sensitivity of the loop that holds theta (derive/sensitivity.py)."""
        from derive import sensitivity

        if self.ankle:
            return {"loop": "ankle (tau from theta)", "peak": sensitivity.peak(
                        self.ankle_loop, self.params.Ts, lam=0.0),
                    "rhp_zero": None, "rhp_pole": float(np.sqrt(self.ankle_loop["c"])),
                    "lower_bound": 1.0}
        return {"loop": "first subsystem (y_ref from theta)",
                "peak": sensitivity.peak(self.groups["tilt_loop"], self.params.Ts, self["lam"]),
                **sensitivity.rhp_bound(self["c"], self["alpha"], self["beta"])}

    def ankle_json(self) -> dict[str, object]:
        p, a = self.params, self.ankle_loop
        return {"half_width": p.half_width, "cop_margin": p.cop_margin, "tau_max": a["tau_max"],
                "balance_pole": p.ankle_balance_pole, "c": a["c"], "b_tau": a["b_tau"],
                "J0": a["J0"], "k_b": a["k_b"], "B_tau": [self[f"Bt{i}"] for i in range(4)]}

    def tilt_loop_json(self) -> dict[str, object]:
        """The gains of the loop that holds theta: Eq. 12-16 on X1 through the cart, or, for
        ankle-assist, the same construction on theta through the ankle (no X1, lambda = 0)."""
        if self.ankle:
            return {"gains_loop": "ankle: tau = -K [theta, theta_dot_hat] (N m/rad, N m s/rad)",
                    "lambda": 0.0, "K": [self.ankle_loop["k1"], self.ankle_loop["k2"]],
                    "Ke": self.ankle_loop["K_e"],
                    "K_d": [self.ankle_loop["k1_d"], self.ankle_loop["k2_d"]],
                    "Ke_d": self.ankle_loop["K_e_d"],
                    "poles": list(self.params.ankle_poles),
                    "observer_pole": self.params.ankle_observer_pole}
        return {"gains_loop": "first subsystem: v = -K [X1, X2_hat] (Eq. 16)",
                "delta": self["delta"], "a": self["a"], "b": self["b12"], "lambda": self["lam"],
                "K": self.K, "Ke": self["K_e"], "K_d": self.K_d, "Ke_d": self["K_e_d"],
                "loop_denominator": self["loop_c"], "loop_denominator_d": self["loop_d"],
                "poles": list(self.params.poles), "observer_pole": self.params.observer_pole}

    def to_json(self) -> dict[str, object]:
        A, B = self.linear()
        p = self.params
        out = {
            "params": p.path, "design": self.name, "model": self.model,
            "y_eq": self["y_eq"], "alpha": self["alpha"], **self.tilt_loop_json(),
            "Kx": [self["Kx1"], self["Kx2"]], "Kr": self["Kr"], "P": self.P,
            "A_m": self.A_m.tolist(), "B_m": self.B_m.ravel().tolist(),
            "reference_dc_gain": reference_dc_gain(self.A_m, self.B_m),
            "Ts": p.Ts,
            "linear": {"state": ["theta", "theta_dot", "y", "y_dot"], "input": ["u_c"],
                       "A": A.tolist(), "B": B.tolist(),
                       "eigenvalues": _eig_list(A)},
            "adaptation": self.adaptation(),
            "sensitivity": self.sensitivity(),
        }
        if self.ankle:
            out["ankle"] = self.ankle_json()
        return out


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


def program_inputs(p: Params, name: str) -> dict[str, float]:
    """The keyword arguments of a design program (derive/program.py INPUT_NAMES)."""
    robot = p.robot()
    if name == "paper":
        robot.update(I_c=0.0, h=0.0)
    return {**robot, "mu1": p.poles[0], "mu2": p.poles[1], "s_o": p.observer_pole, "T_s": p.Ts,
            "q11": p.Q[0][0], "q12": p.Q[0][1], "q22": p.Q[1][1], "omega_m": p.omega_m,
            "zeta_m": p.zeta_m, "mu_a1": p.ankle_poles[0], "mu_a2": p.ankle_poles[1],
            "s_a": p.ankle_observer_pole, "p_b": p.ankle_balance_pole, "w_foot": p.half_width,
            "cop_margin": p.cop_margin}


def design(p: Params, name: str = "paper", programs: dict[str, ModuleType] | None = None) -> Design:
    """The numbers of one design: the committed program (generated/program/) evaluated, or
    `programs` fresh from derive/program.py (what `balance generate` renders with)."""
    if name not in DESIGNS:
        raise ValueError(f"unknown design {name!r}; expected one of {DESIGNS}")
    groups = {group: {k: float(v) for k, v in numbers.items()}
              for group, numbers in evaluator(name, programs)(**program_inputs(p, name)).items()}
    _check(p, name, groups)
    values = {k: v for group, numbers in groups.items() if group != "ankle_loop"
              for k, v in numbers.items()}
    A_m = np.array([[0.0, 1.0], [values["Am10"], values["Am11"]]])  # Eq. 18 (or its own form)
    B_m = np.array([[0.0], [values["Bm1"]]])
    Phi_m, Gamma_m = zoh(A_m, B_m, p.Ts)
    return Design(name, p, groups, A_m, B_m, Phi_m, Gamma_m)


def _check(p: Params, name: str, groups: dict[str, dict[str, float]]) -> None:
    bad = sorted(f"{group}.{k}" for group, numbers in groups.items()
                 for k, v in numbers.items() if not np.isfinite(v))
    if bad:
        key = ("ankle.poles" if all(b.startswith("ankle_loop.") for b in bad)
               else "design.poles")
        raise ParamError(p.path, key, f"the design is not finite ({', '.join(bad)})")
    values = {k: v for group in SHARED_GROUPS for k, v in groups.get(group, {}).items()}
    if abs(values["b12"]) < 1e-12:
        raise ParamError(p.path, "robot.y_m", "Eq. 12 loses its input (b = 0): uncontrollable")
    if name != "ankle-assist":
        _check_tilt_loop(p, values)
    if not (p.y_min <= values["y_eq"] <= p.y_max):
        raise ParamError(p.path, "limits.y_max",
                         f"the equilibrium y_eq = {values['y_eq']:.4f} m is outside the travel "
                         f"[{p.y_min}, {p.y_max}]")


def _check_tilt_loop(p: Params, values: dict[str, float]) -> None:
    """LOOP_MARGIN and GAIN_BOUND, on the continuous and the discrete design."""
    for loop in ("loop_c", "loop_d"):
        if abs(values[loop]) < LOOP_MARGIN:
            raise ParamError(p.path, "design.poles",
                             f"near singular: the algebraic loop X1 = theta - lam*v, v = -K x_hat "
                             f"has |1 - lam*(k1 + k2*K_e)| = {abs(values[loop]):.3g}, below "
                             f"{LOOP_MARGIN} (derive/design.py LOOP_MARGIN)")
    gains = {k: values[k] for k in ("k1", "k2", "k1_d", "k2_d") if k in values}
    big = {k: v for k, v in gains.items() if not abs(v) <= GAIN_BOUND}
    if big:
        shown = ", ".join(f"{k} = {v:.4g}" for k, v in big.items())
        raise ParamError(p.path, "design.poles",
                         f"near singular: {shown} beyond {GAIN_BOUND:g} (derive/design.py "
                         f"GAIN_BOUND; Eq. 11's b = {values['b12']:.3g}: the cart barely moves the leg)")


def design_json(p: Params, name: str) -> dict[str, object]:
    return design(p, name).to_json()

