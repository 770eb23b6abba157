"""The discrete controller at T_s as sympy blocks, numbers substituted from a Design.

How each continuous-time piece becomes discrete:
- Eq. 12-16 (state feedback and minimum-order observer): a direct discrete design on
  the exact zero-order hold of Eq. 12, so the closed-loop poles sit at exp(mu*T_s) and
  the observer pole at exp(s_o*T_s) (derive/observer.py). A zero-order hold of the
  continuous compensator would move them noticeably at 100 Hz.
- Eq. 18 (reference model): exact zero-order hold, r held over the sample.
- Eq. 37 (adaptive laws): forward Euler, the integral of the law over one sample
  with e, X and r held; it keeps the update a function of the current sample only.
The algebraic loop of Eq. 11/16 is solved in closed form (derive/observer.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from derive.design import Design

STATE = ("eta", "x_m1", "x_m2", "k_x1", "k_x2", "k_r")
INPUTS = ("theta", "y", "y_dot")
OUTPUTS = ("u_c", "y_ref", "v", "y_ref_saturated", "u_c_saturated")


@dataclass(frozen=True)
class Block:
    """Assignments that implement one equation of the paper; outputs may feed later blocks."""

    equation: str
    title: str
    assignments: tuple[tuple[str, sp.Expr], ...]

    @property
    def inputs(self) -> tuple[str, ...]:
        defined = {name for name, _ in self.assignments}
        used = set().union(*(e.free_symbols for _, e in self.assignments))
        return tuple(sorted(str(s) for s in used if str(s) not in defined))

    @property
    def outputs(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.assignments)


def _clamp(x: sp.Expr, lo: float, hi: float) -> sp.Expr:
    return sp.Min(sp.Max(x, sp.Float(lo)), sp.Float(hi))


def _f(x: float) -> sp.Float:
    return sp.Float(x, 17)


def initial_state(d: Design) -> dict[str, float]:
    """At rest on the equilibrium; the adaptive gains start at the matching values of Eq. 23."""
    return {"eta": 0.0, "x_m1": d["y_eq"], "x_m2": 0.0,
            "k_x1": d["Kx1"], "k_x2": d["Kx2"], "k_r": d["Kr"]}


def blocks(d: Design, freeze_when_saturated: bool = False) -> list[Block]:
    p = d.params
    S = {name: sp.Symbol(name, real=True) for name in
         (*STATE, *INPUTS, "v", "y_ref", "v_applied", "X1", "u_c", "u_raw", "ePB", "y_ref_raw")}
    k1, k2, K_e = d["k1_d"], d["k2_d"], d["K_e_d"]
    feedback = k1 + k2 * K_e
    loop = 1.0 - d["lam"] * feedback
    y_ref_raw = _f(d["y_eq"]) + S["v"] / _f(d["alpha"])
    saturated_u = sp.Piecewise((1, sp.Abs(S["u_raw"]) > _f(p.F_max)), (0, True))
    ePB = (_f(d["P12"]) * (S["y"] - S["x_m1"]) + _f(d["P22"]) * (S["y_dot"] - S["x_m2"])) / _f(p.M)
    g11, g12, g22 = p.Gamma_x[0][0], p.Gamma_x[0][1], p.Gamma_x[1][1]
    rate = (1 - saturated_u) if freeze_when_saturated else 1
    Ts, r = _f(p.Ts), S["y_ref"]
    Phi_m, Gamma_m = d.Phi_m, d.Gamma_m
    return [
        Block("11, 16", "state feedback v = -K x_hat with X1 = theta - lam*v solved for v", (
            ("v", (-_f(feedback) * S["theta"] - _f(k2) * S["eta"]) / _f(loop)),
        )),
        Block("7, 10", "cart reference from v = alpha*(y - y_eq), saturated to the travel", (
            ("y_ref_raw", y_ref_raw),
            ("y_ref", _clamp(S["y_ref_raw"], p.y_min, p.y_max)),
            ("y_ref_saturated", sp.Piecewise((1, sp.Ne(S["y_ref"], S["y_ref_raw"])), (0, True))),
            ("v_applied", _f(d["alpha"]) * (S["y_ref"] - _f(d["y_eq"]))),
        )),
        Block("13-15", "minimum-order observer update (Ogata, no measurement derivative)", (
            ("X1", S["theta"] - _f(d["lam"]) * S["v_applied"]),
            ("eta_next", _f(d["obs_x2"]) * (S["eta"] + _f(K_e) * S["X1"])
             + _f(d["obs_x1"]) * S["X1"] + _f(d["obs_v"]) * S["v_applied"]),
        )),
        Block("20", "MRAC control u_c = K_x^T X + K_r r, saturated to +-F_max", (
            ("u_raw", S["k_x1"] * S["y"] + S["k_x2"] * S["y_dot"] + S["k_r"] * r),
            ("u_c", _clamp(S["u_raw"], -p.F_max, p.F_max)),
            ("u_c_saturated", saturated_u),
        )),
        Block("37", "adaptive laws, forward Euler over T_s", (
            ("ePB", ePB),
            ("k_x1_next", S["k_x1"] - Ts * rate * _f(g11) * S["y"] * S["ePB"]
             - Ts * rate * _f(g12) * S["y_dot"] * S["ePB"]),
            ("k_x2_next", S["k_x2"] - Ts * rate * _f(g12) * S["y"] * S["ePB"]
             - Ts * rate * _f(g22) * S["y_dot"] * S["ePB"]),
            ("k_r_next", S["k_r"] - Ts * rate * _f(p.Gamma_r) * S["ePB"] * r),
        )),
        Block("18", "reference model, exact zero-order hold", (
            ("x_m1_next", _f(Phi_m[0, 0]) * S["x_m1"] + _f(Phi_m[0, 1]) * S["x_m2"]
             + _f(Gamma_m[0, 0]) * r),
            ("x_m2_next", _f(Phi_m[1, 0]) * S["x_m1"] + _f(Phi_m[1, 1]) * S["x_m2"]
             + _f(Gamma_m[1, 0]) * r),
        )),
    ]
