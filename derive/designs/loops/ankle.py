"""The ankle loop (derive/ankle.py): the ankle torque holds theta by the construction of
Eq. 12-16 on theta_dd = c*theta + b_tau*tau, and the cart integrates the torque into its
reference until the ankle carries nothing (Eq. 7's static balance; ankle-assist)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from derive.designs.spec import Loop
from derive.groups import HeldLoop

GROUP = "ankle_loop"
SUFFIX = "_a"  # the ankle loop's names in the program; its group drops the suffix


@dataclass(frozen=True)
class AnkleLoop(HeldLoop):
    """theta_dd = c*theta + alpha*(y - y_eq) + beta*y_dd + b_tau*tau about y_eq
    (derive/ankle.py), J0 the leg's inertia there, tau_max the sole's torque bound (or the
    position servo's stall torque, the smaller), k_b the cart's integral gain on tau;
    omega = sqrt(c)."""

    c: float
    alpha: float
    beta: float
    b_tau: float
    J0: float
    omega: float
    tau_max: float
    k_b: float


@dataclass(frozen=True)
class Ankle(Loop):
    def lines(self, mech: Any, y_eq: Any) -> list[tuple[str, str, Any]]:  # noqa: ANN401
        import sympy as sp

        from derive import ankle, observer
        from derive.lagrange import derived_model
        from derive.program import linearisation, pole_placement
        from derive.symbols import mu1, mu2, s_o

        mech = derived_model(ankle=True)
        s = ankle.ankle_subsystem(mech)
        lines: list[tuple[str, str, Any]] = [(GROUP, name, expr) for name, expr in (
            ("c_a", s.c), ("alpha_a", s.alpha), ("beta_a", s.beta), ("b_tau", s.b_tau),
            ("J0", s.J0), ("omega_a", sp.sqrt(sp.Symbol("c_a"))), ("tau_max", ankle.torque_limit()))]
        subs = {observer.omega: sp.Symbol("omega_a"), observer.b: sp.Symbol("b_tau"),
                mu1: ankle.mu_a1, mu2: ankle.mu_a2, s_o: ankle.s_a,
                observer.a: -sp.Symbol("c_a")}
        pole_placement(lambda n, e: lines.append((GROUP, n, e)), SUFFIX, subs)
        start = observer.observer_start().subs(
            {observer.lam: 0, observer.k1: sp.Symbol("k1_d_a"), observer.K_e: sp.Symbol("K_e_d_a")},
            simultaneous=True)
        lines.append((GROUP, "eta_start_d_a", start))  # no algebraic loop here: lam = 0
        k_b = ankle.balance_gain(ankle.AnkleSubsystem(*(sp.Symbol(n) for n in (
            "c_a", "alpha_a", "beta_a", "b_tau", "y_eq", "J0"))), sp.Symbol("k1_a"))
        lines.append((GROUP, "k_b", k_b))
        return lines + linearisation(mech, s.y_eq, with_tau=True)

    def own(self, p: Any, numbers: dict[str, float] | None,  # noqa: ANN401
            groups: dict[str, dict[str, float]] | None = None) -> AnkleLoop:
        numbers = dict(numbers or {})
        if p.ankle_interface == "position":  # the sole's bound or the servo's
            numbers["tau_max"] = min(numbers["tau_max"], p.servo_stall_torque)
        return AnkleLoop.of(numbers)

    def blocks(self, d: Any) -> list[Any]:  # noqa: ANN401
        import sympy as sp

        from derive.controller import Block, S, cart_reference, clamp, num, observer_start

        p, a, f = d.params, d.own_loop, d.first
        tau_max = S["tau_max"]
        xi_lo, xi_hi = p.y_min - f.y_eq, p.y_max - f.y_eq
        return [
            observer_start(a.eta_start_d),
            Block("12, 16 (ankle)", "ankle torque tau = -K_a [theta, theta_dot_hat], inside the sole", (
                ("tau_raw", -S["k1_a"] * S["theta"]
                 - S["k2_a"] * (S["eta_0"] + num(a.K_e_d) * S["theta"])),
                ("tau", clamp(S["tau_raw"], -tau_max, tau_max)),
                ("tau_saturated", sp.Abs(S["tau_raw"]) > tau_max),
            )),
            Block("13-15 (ankle)", "minimum-order observer of theta_dot (Ogata)", (
                ("eta_next", num(a.obs_x2) * (S["eta_0"] + num(a.K_e_d) * S["theta"])
                 + num(a.obs_x1) * S["theta"] + num(a.obs_v) * S["tau"]),
            )),
            Block("7", "static balance: xi integrates the ankle torque into y_ref = y_eq + xi", (
                *cart_reference(d, num(f.y_eq) + S["xi"]),
                ("v", num(f.alpha) * (S["y_ref"] - num(f.y_eq))),
                ("xi_next", clamp(S["xi"] + num(p.Ts * a.k_b) * S["tau"], xi_lo, xi_hi)),
            )),
        ]

    def tunables(self, d: Any) -> list[Any]:  # noqa: ANN401
        from derive.controller import GAIN_RANGE, LIMIT_RANGE, tunable

        a = d.own_loop
        return [tunable("k1_a", "N m/rad", a.k1_d, GAIN_RANGE, "ankle gain on theta (Eq. 12)"),
                tunable("k2_a", "N m s/rad", a.k2_d, GAIN_RANGE, "ankle gain on theta_dot_hat"),
                tunable("tau_max", "N m", a.tau_max, LIMIT_RANGE,
                        "bound on the ankle torque tau, inside the sole")]

    def gains(self, d: Any) -> tuple[str, dict[str, Any]]:  # noqa: ANN401
        p, a = d.params, d.own_loop
        return "ankle: tau = -K [theta, theta_dot_hat] (N m/rad, N m s/rad)", {
            "lambda": 0.0, "K": a.K, "Ke": a.K_e, "K_d": a.K_d, "Ke_d": a.K_e_d,
            "poles": list(p.ankle_poles), "observer_pole": p.ankle_observer_pole,
            "half_width": p.half_width, "cop_margin": p.cop_margin,
            "balance_pole": p.ankle_balance_pole, "c": a.c, "b_tau": a.b_tau, "J0": a.J0,
            "k_b": a.k_b}

    def tau_max(self, d: Any) -> float:  # noqa: ANN401
        return d.own_loop.tau_max

    def held_loop(self, d: Any) -> tuple[Any, float]:  # noqa: ANN401
        return d.own_loop, 0.0

    def sensitivity(self, d: Any) -> dict[str, Any]:  # noqa: ANN401
        import numpy as np

        from derive import sensitivity

        a = d.own_loop
        return {"loop": "ankle (tau from theta)", "peak": sensitivity.peak(a, d.params.Ts, lam=0.0),
                "rhp_zero": None, "rhp_pole": float(np.sqrt(a.c)), "lower_bound": 1.0}


LOOP = Ankle("ankle", "ankle (tau from theta), the cart integrating tau into y_ref", ("eta", "xi"),
             cascade=False, group=GROUP, suffix=SUFFIX, poles_key="ankle.poles", held_output="tau",
             symbols=("eta", "eta_0", "xi", "tau_raw", "k1_a", "k2_a", "tau_max"))
