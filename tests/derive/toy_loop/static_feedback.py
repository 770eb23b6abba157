"""A toy loop kind: static state feedback v = -K [theta, y - y_eq] on the measured tilt and
cart position, no observer; K = [k1_d, alpha] from the parameter file's poles (Eq. 16's
discrete k1) and its robot (Eq. 10's alpha). The MRAC of the cart follows y_ref."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from derive.designs.spec import Loop


@dataclass(frozen=True)
class StaticFeedback(Loop):
    def lines(self, mech: Any, y_eq: Any) -> list[tuple[str, str, Any]]:  # noqa: ANN401
        from derive.program import linearisation

        return linearisation(mech, y_eq, with_tau=False)

    def blocks(self, d: Any) -> list[Any]:  # noqa: ANN401
        import sympy as sp

        from derive.controller import Block, S, cart_reference, num

        f = d.first
        return [
            Block("toy", "static feedback v = -K [theta, y - y_eq]", (
                ("v_raw", -S["k_theta"] * S["theta"] - S["k_y"] * (S["y"] - num(f.y_eq))),
                ("tau", sp.Integer(0)),
                ("tau_saturated", sp.false),
                ("started_next", sp.Integer(1)),
            )),
            Block("7, 10", "cart reference from v = alpha*(y - y_eq), saturated to the travel", (
                *cart_reference(d, num(f.y_eq) + S["v_raw"] / num(f.alpha)),
                ("v", num(f.alpha) * (S["y_ref"] - num(f.y_eq))),
            )),
        ]

    def tunables(self, d: Any) -> list[Any]:  # noqa: ANN401
        from derive.controller import GAIN_RANGE, tunable

        k_theta, k_y = self._gains(d)
        return [tunable("k_theta", "-", k_theta, GAIN_RANGE, "static gain on theta"),
                tunable("k_y", "1/s^2", k_y, GAIN_RANGE, "static gain on y - y_eq")]

    def gains(self, d: Any) -> tuple[str, dict[str, Any]]:  # noqa: ANN401
        return "static: v = -K [theta, y - y_eq]", {"lambda": 0.0, "K": list(self._gains(d))}

    def sensitivity(self, d: Any) -> dict[str, Any]:  # noqa: ANN401
        return {"loop": "static (v from theta and y)", "peak": None, "rhp_zero": None,
                "rhp_pole": None, "lower_bound": 1.0}

    @staticmethod
    def _gains(d: Any) -> tuple[float, float]:  # noqa: ANN401
        return d.tilt_loop.k1_d, d.first.alpha


LOOP = StaticFeedback("static-feedback", "static feedback on the measured theta and y", (),
                      cascade=False, symbols=("v_raw", "k_theta", "k_y"))
