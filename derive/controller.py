"""The discrete controller at T_s as sympy blocks, numbers substituted from a Design.

How each continuous-time piece becomes discrete:
- Eq. 12-16 (state feedback and minimum-order observer): a direct discrete design on
  the exact zero-order hold of Eq. 12, so the closed-loop poles sit at exp(mu*T_s) and
  the observer pole at exp(s_o*T_s) (derive/observer.py). A zero-order hold of the
  continuous compensator would move them noticeably at 100 Hz. The ankle loop of the
  ankle-assist design is the same construction on theta_dd = c*theta + tau/J0.
- Eq. 18 (reference model): exact zero-order hold, r held over the sample.
- Eq. 37 (adaptive laws): forward Euler, the integral of the law over one sample
  with e, X and r held; it keeps the update a function of the current sample only.
  The toolchain's own designs bound it with the Lavretsky-Wise projection (element-wise
  about the Eq. 23 matching gains, exact for a diagonal Gamma_x), an optional dead zone
  on the tracking error and no adaptation while u_c saturates; the paper design keeps
  the plain law as published.
The algebraic loop of Eq. 11/16 is solved in closed form (derive/observer.py).

Bumpless start: `started` is 0 after balance_init and after an input fault. While it is 0,
the observer takes eta from the current theta so that the estimated rate X2_hat is zero
(derive/observer.py, observer_start): the first command is -k1*X1 (the ankle design:
tau = -k1_a*theta), not a kick of -k2*K_e*X1.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from derive.contract import GAINS, INPUT_NAMES
from derive.design import Design
from derive.designs.spec import MRAC_STATE


def state_names(d: Design) -> tuple[str, ...]:
    """The fields of balance_state_t, in order: the loop kind's own (derive/designs/loops/),
    the MRAC's, `started`."""
    return (*d.spec.loop.state_of(d), *MRAC_STATE, "started")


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


def clamp(x: sp.Expr, lo: float | sp.Expr, hi: float | sp.Expr) -> sp.Expr:
    def real(v: float | sp.Expr) -> sp.Expr:
        return v if isinstance(v, sp.Expr) else num(v)

    return sp.Min(sp.Max(x, real(lo)), real(hi))


def num(x: float) -> sp.Float:
    return sp.Float(x, 17)


TUNABLE_NAMES = ("F_max", "Gamma_x11", "Gamma_x22", "Gamma_r")  # the MRAC's; a loop kind adds its own
_SYMBOLS = ("started", *MRAC_STATE, *INPUT_NAMES, "v", "y_ref", "u_c", "u_raw", "ePB",
            "y_ref_raw", "tau", "adapting", "u_c_saturated", *(f"d_{k}" for k in GAINS),
            *TUNABLE_NAMES)


class _Symbols(dict):
    """The controller's real symbols by name, made when first asked for: the common ones
    and those a loop kind declares (`allow`, before its blocks are built)."""

    allowed: set[str] = set(_SYMBOLS)

    def allow(self, names: tuple[str, ...]) -> None:
        self.allowed.update(names)

    def __missing__(self, name: str) -> object:
        if name not in self.allowed:
            raise KeyError(name)
        self[name] = sp.Symbol(name, real=True)
        return self[name]


S = _Symbols()


@dataclass(frozen=True)
class Tunable:
    """A design number the board may change live (balance_params_t, `balance param set`):
    balance_step reads it from the state's parameter table instead of a constant."""

    name: str
    unit: str
    default: float
    lo: float
    hi: float
    what: str


# Bounds, as factors of the designed value: limits only down (raising one needs a new proof),
# adaptation rates from frozen to ten times, gains within a factor of two.
LIMIT_RANGE, RATE_RANGE, GAIN_RANGE = (0.1, 1.0), (0.0, 10.0), (0.5, 2.0)


def tunable(name: str, unit: str, value: float, factors: tuple[float, float], what: str) -> Tunable:
    lo, hi = sorted((value * factors[0], value * factors[1]))
    return Tunable(name, unit, value, lo, hi, what)


def tunables(d: Design) -> tuple[Tunable, ...]:
    """The design's live parameter table, in balance_params_t order."""
    p = d.params
    rows = [tunable("F_max", "N", p.F_max, LIMIT_RANGE, "bound on the cart force u_c (Eq. 20)")]
    if not d.spec.loop.drives_cart:
        rows += [tunable("Gamma_x11", "-", p.Gamma_x[0][0], RATE_RANGE, "Eq. 37 rate of k_x1 on y"),
                 tunable("Gamma_x22", "-", p.Gamma_x[1][1], RATE_RANGE, "Eq. 37 rate of k_x2 on y_dot"),
                 tunable("Gamma_r", "-", p.Gamma_r, RATE_RANGE, "Eq. 37 rate of k_r")]
    rows += d.spec.loop.tunables(d)
    return tuple(rows)


def tunable_names(d: Design) -> tuple[str, ...]:
    return tuple(t.name for t in tunables(d))


def cart_reference(d: Design, raw: sp.Expr) -> tuple[tuple[str, sp.Expr], ...]:
    """y_ref saturated to the travel, and the flag that says it was."""
    p = d.params
    return (("y_ref_raw", raw),
            ("y_ref", clamp(S["y_ref_raw"], p.y_min, p.y_max)),
            ("y_ref_saturated", sp.Or(S["y_ref_raw"] < num(p.y_min), S["y_ref_raw"] > num(p.y_max))))


def initial_state(d: Design) -> dict[str, float]:
    """At rest on the equilibrium; the adaptive gains start at the matching values of Eq. 23."""
    K_x, K_r = d.mrac.K_x, d.mrac.K_r
    state = {"eta": 0.0, "started": 0.0, "xi": 0.0, "x_m1": d.first.y_eq, "x_m2": 0.0,
             "k_x1": K_x[0], "k_x2": K_x[1], "k_r": K_r, **d.spec.loop.initial(d)}
    return {name: state[name] for name in state_names(d)}


def blocks(d: Design) -> list[Block]:
    """The design's loop (its kind's blocks, derive/designs/loops/), then the MRAC of the cart
    (unless the loop commands the cart itself)."""
    S.allow(d.spec.loop.symbols)
    return [*d.spec.loop.blocks(d), *([] if d.spec.loop.drives_cart else _mrac_blocks(d))]


def observer_start(start: float) -> Block:
    return Block("14 (start)", "bumpless start: before the first valid sample, eta makes X2_hat = 0", (
        ("eta_0", sp.Piecewise((S["eta"], S["started"] > num(0.5)), (num(start) * S["theta"], True))),
        ("started_next", sp.Integer(1)),
    ))


def _mrac_blocks(d: Design) -> list[Block]:
    p = d.params
    r, Ts = S["y_ref"], num(p.Ts)
    Phi_m, Gamma_m = d.Phi_m, d.Gamma_m
    g11, g12, g22 = S["Gamma_x11"], num(p.Gamma_x[0][1]), S["Gamma_x22"]  # g11, g22 live
    (_, P12), (_, P22) = d.mrac.P
    ePB = (num(P12) * (S["y"] - S["x_m1"]) + num(P22) * (S["y_dot"] - S["x_m2"])) / num(p.M)
    increments = {  # Eq. 37 integrated over one sample
        "k_x1": -Ts * (g11 * S["y"] + g12 * S["y_dot"]) * S["ePB"],
        "k_x2": -Ts * (g12 * S["y"] + g22 * S["y_dot"]) * S["ePB"],
        "k_r": -Ts * S["Gamma_r"] * S["ePB"] * r,
    }
    return [
        Block("20", "MRAC control u_c = K_x^T X + K_r r, saturated to +-F_max", (
            ("u_raw", S["k_x1"] * S["y"] + S["k_x2"] * S["y_dot"] + S["k_r"] * r),
            ("u_c", clamp(S["u_raw"], -S["F_max"], S["F_max"])),
            ("u_c_saturated", sp.Abs(S["u_raw"]) > S["F_max"]),
        )),
        Block("37", f"adaptive laws, forward Euler over T_s ({d.adaptation()['law']})", (
            ("ePB", ePB),
            *_adaptation(d, increments),
        )),
        Block("18", "reference model, exact zero-order hold", (
            ("x_m1_next", num(Phi_m[0, 0]) * S["x_m1"] + num(Phi_m[0, 1]) * S["x_m2"]
             + num(Gamma_m[0, 0]) * r),
            ("x_m2_next", num(Phi_m[1, 0]) * S["x_m1"] + num(Phi_m[1, 1]) * S["x_m2"]
             + num(Gamma_m[1, 0]) * r),
        )),
    ]


def _adaptation(d: Design, increments: dict[str, sp.Expr]) -> list[tuple[str, sp.Expr]]:
    if not d.robust_adaptation:
        return [(f"{k}_next", S[k] + increments[k]) for k in GAINS]
    p = d.params
    conditions = []  # adaptation runs while all of them hold
    if p.freeze_when_saturated:
        conditions.append(sp.Not(S["u_c_saturated"]))
    if p.dead_zone > 0.0:
        conditions.append(sp.Abs(S["y"] - S["x_m1"]) >= num(p.dead_zone))
    out: list[tuple[str, sp.Basic]] = [("adapting", sp.And(*conditions))] if conditions else []
    centres = initial_state(d)
    for k, bound in zip(GAINS, p.gain_bounds, strict=True):
        step = sp.Piecewise((increments[k], S["adapting"]), (0, True)) if conditions else increments[k]
        if p.projection:
            centre = centres[k]
            out.append((f"d_{k}", _projected(S[k] - num(centre), step, bound, p.projection_epsilon)))
            out.append((f"{k}_next", clamp(S[k] + S[f"d_{k}"], centre - bound, centre + bound)))
        else:
            out.append((f"{k}_next", S[k] + step))
    return out


def _projected(k: sp.Expr, step: sp.Expr, bound: float, eps: float) -> sp.Expr:
    """Lavretsky-Wise projection of one gain's update onto |k| <= bound, k measured from
    its Eq. 23 matching value.

    f(k) = ((1 + eps) k^2 - bound^2) / (eps bound^2) is 0 at bound/sqrt(1 + eps) and 1 at
    bound; an update pointing outward is scaled by (1 - f) where f > 0. The clamp after
    it catches the overshoot of the discrete step."""
    f = ((1 + eps) * k**2 - bound**2) / (eps * bound**2)
    outward = sp.And(f > 0, step * k > 0)
    return sp.Piecewise((step * (1 - f), outward), (step, True))
