"""The paper's loop: the first subsystem (Eq. 11-16) holds theta through the cart, the
MRAC of the cart follows its reference (paper, corrected)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from derive.designs.spec import Loop

# Refused as near singular where the algebraic loop X1 = theta - lam*v, v = -K x_hat has
# |1 - lam*(k1 + k2*K_e)| < LOOP_MARGIN (its output then amplifies the tilt by more than 20
# times the state feedback alone), or where a gain of K (v per rad of X1, per rad/s of X2)
# exceeds GAIN_BOUND: with alpha ~ 18 1/s^2, 1 mrad of X1 then asks for more than 0.5 m of
# cart, over three times the whole travel.
LOOP_MARGIN = 0.05
GAIN_BOUND = 1.0e4


@dataclass(frozen=True)
class CartTilt(Loop):
    def lines(self, mech: Any, y_eq: Any) -> list[tuple[str, str, Any]]:  # noqa: ANN401
        from derive.program import linearisation

        return linearisation(mech, y_eq, with_tau=False)

    def check(self, p: Any, groups: dict[str, dict[str, float]]) -> None:  # noqa: ANN401
        """LOOP_MARGIN and GAIN_BOUND, on the continuous and the discrete design."""
        from derive.params import ParamError

        first, loop = groups["first_subsystem"], groups["tilt_loop"]
        for key in ("loop_c", "loop_d"):
            if abs(loop[key]) < LOOP_MARGIN:
                raise ParamError(p.path, "design.poles",
                                 f"near singular: the algebraic loop X1 = theta - lam*v, v = -K "
                                 f"x_hat has |1 - lam*(k1 + k2*K_e)| = {abs(loop[key]):.3g}, below "
                                 f"{LOOP_MARGIN} (derive/designs/loops/cart_tilt.py LOOP_MARGIN)")
        gains = {k: loop[k] for k in ("k1", "k2", "k1_d", "k2_d")}
        big = {k: v for k, v in gains.items() if not abs(v) <= GAIN_BOUND}
        if big:
            shown = ", ".join(f"{k} = {v:.4g}" for k, v in big.items())
            raise ParamError(p.path, "design.poles",
                             f"near singular: {shown} beyond {GAIN_BOUND:g} (derive/designs/loops/"
                             f"cart_tilt.py GAIN_BOUND; Eq. 11's b = {first['b']:.3g}: the cart "
                             f"barely moves the leg)")

    def blocks(self, d: Any) -> list[Any]:  # noqa: ANN401
        import sympy as sp

        from derive.controller import Block, S, cart_reference, num, observer_start

        f, t = d.first, d.tilt_loop
        k1, k2, K_e = S["k1"], S["k2"], t.K_e_d  # k1, k2 live (tunables)
        feedback = k1 + k2 * num(K_e)
        loop = 1 - num(f.lam) * feedback
        return [
            observer_start(t.eta_start_d),
            Block("11, 16", "state feedback v = -K x_hat with X1 = theta - lam*v solved for v", (
                ("v", (-feedback * S["theta"] - k2 * S["eta_0"]) / loop),
                ("tau", sp.Integer(0)),
                ("tau_saturated", sp.false),
            )),
            Block("7, 10", "cart reference from v = alpha*(y - y_eq), saturated to the travel", (
                *cart_reference(d, num(f.y_eq) + S["v"] / num(f.alpha)),
                ("v_applied", num(f.alpha) * (S["y_ref"] - num(f.y_eq))),
            )),
            Block("13-15", "minimum-order observer update (Ogata, no measurement derivative)", (
                ("X1", S["theta"] - num(f.lam) * S["v_applied"]),
                ("eta_next", num(t.obs_x2) * (S["eta_0"] + num(K_e) * S["X1"])
                 + num(t.obs_x1) * S["X1"] + num(t.obs_v) * S["v_applied"]),
            )),
        ]

    def tunables(self, d: Any) -> list[Any]:  # noqa: ANN401
        from derive.controller import GAIN_RANGE, tunable

        t = d.tilt_loop
        return [tunable("k1", "-", t.k1_d, GAIN_RANGE, "tilt-loop gain on X1 (Eq. 16)"),
                tunable("k2", "s", t.k2_d, GAIN_RANGE, "tilt-loop gain on X2_hat (Eq. 16)")]

    def gains(self, d: Any) -> tuple[str, dict[str, Any]]:  # noqa: ANN401
        p, f, t = d.params, d.first, d.tilt_loop
        return "first subsystem: v = -K [X1, X2_hat] (Eq. 16)", {
            "delta": f.delta, "a": f.a, "b": f.b, "lambda": f.lam, "K": t.K, "Ke": t.K_e,
            "K_d": t.K_d, "Ke_d": t.K_e_d, "loop_denominator": t.loop_c,
            "loop_denominator_d": t.loop_d, "poles": list(p.poles),
            "observer_pole": p.observer_pole}

    def held_loop(self, d: Any) -> tuple[Any, float]:  # noqa: ANN401
        return d.tilt_loop, d.first.lam

    def sensitivity(self, d: Any) -> dict[str, Any]:  # noqa: ANN401
        from derive import sensitivity

        f = d.first
        return {"loop": "first subsystem (y_ref from theta)",
                "peak": sensitivity.peak(d.tilt_loop, d.params.Ts, f.lam),
                **sensitivity.rhp_bound(f.c, f.alpha, f.beta)}


LOOP = CartTilt("cart-tilt", "first subsystem (y_ref from theta): Eq. 11-16 through the cart",
                ("eta",), cascade=True, symbols=("eta", "eta_0", "X1", "v_applied", "k1", "k2"))
