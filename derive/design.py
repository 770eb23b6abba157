"""Numbers for one parameter file and one design (derive/designs/): the committed symbolic
program evaluated into typed groups, plus checks."""

from __future__ import annotations

from dataclasses import asdict, dataclass, is_dataclass
from pathlib import Path

import numpy as np

from derive.designs import DesignSpec
from derive.groups import AnkleLoop, FirstSubsystem, HeldLoop, Linearisation, Mrac, TiltLoop
from derive.params import ParamError, Params
from derive.record import LinearModel, LoopRecord, MracRecord

# A tilt-loop design (paper, corrected) is refused as near singular where the algebraic
# loop X1 = theta - lam*v, v = -K x_hat has |1 - lam*(k1 + k2*K_e)| < LOOP_MARGIN (its
# output then amplifies the tilt by more than 20 times the state feedback alone), or where a
# gain of K (v per rad of X1, per rad/s of X2) exceeds GAIN_BOUND: with alpha ~ 18 1/s^2,
# 1 mrad of X1 then asks for more than 0.5 m of cart, over three times the whole travel.
LOOP_MARGIN = 0.05
GAIN_BOUND = 1.0e4
LEGACY_MODEL = {"paper": "paper", "derived": "corrected"}  # `balance design --model`


@dataclass(frozen=True)
class Design:
    spec: DesignSpec
    params: Params
    first: FirstSubsystem
    tilt_loop: TiltLoop
    mrac: Mrac
    linearisation: Linearisation
    ankle_loop: AnkleLoop | None
    Phi_m: np.ndarray  # Eq. 18 at T_s, exact zero-order hold
    Gamma_m: np.ndarray

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def model(self) -> str:
        return self.spec.model

    @property
    def ankle(self) -> bool:
        return self.spec.ankle

    @property
    def robust_adaptation(self) -> bool:
        """Projection, dead zone and freezing (the toolchain's own designs)."""
        return self.spec.robust_adaptation

    @property
    def held_loop(self) -> HeldLoop:
        """The loop that holds theta: the ankle loop, or the tilt loop through the cart."""
        return self.ankle_loop if self.ankle_loop is not None else self.tilt_loop

    @property
    def A_m(self) -> np.ndarray:
        return self.mrac.A_m

    @property
    def B_m(self) -> np.ndarray:
        return self.mrac.B_m

    def linear(self) -> tuple[np.ndarray, np.ndarray]:
        return self.linearisation.A, self.linearisation.B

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

        if self.ankle_loop is not None:
            return {"loop": "ankle (tau from theta)", "peak": sensitivity.peak(
                        self.ankle_loop, self.params.Ts, lam=0.0),
                    "rhp_zero": None, "rhp_pole": float(np.sqrt(self.ankle_loop.c)),
                    "lower_bound": 1.0}
        f = self.first
        return {"loop": "first subsystem (y_ref from theta)",
                "peak": sensitivity.peak(self.tilt_loop, self.params.Ts, f.lam),
                **sensitivity.rhp_bound(f.c, f.alpha, f.beta)}

    def loop_record(self) -> LoopRecord:
        """The gains of the loop that holds theta: Eq. 12-16 on X1 through the cart, or, for
        ankle-assist, the same construction on theta through the ankle (no X1, lambda = 0)."""
        p = self.params
        if self.ankle_loop is not None:
            a = self.ankle_loop
            return LoopRecord(self.spec.loop.kind, "ankle: tau = -K [theta, theta_dot_hat] "
                              "(N m/rad, N m s/rad)", {
                                  "lambda": 0.0, "K": a.K, "Ke": a.K_e, "K_d": a.K_d,
                                  "Ke_d": a.K_e_d, "poles": list(p.ankle_poles),
                                  "observer_pole": p.ankle_observer_pole,
                                  "half_width": p.half_width, "cop_margin": p.cop_margin,
                                  "balance_pole": p.ankle_balance_pole, "c": a.c,
                                  "b_tau": a.b_tau, "J0": a.J0, "k_b": a.k_b})
        f, t = self.first, self.tilt_loop
        return LoopRecord(self.spec.loop.kind, "first subsystem: v = -K [X1, X2_hat] (Eq. 16)", {
            "delta": f.delta, "a": f.a, "b": f.b, "lambda": f.lam, "K": t.K, "Ke": t.K_e,
            "K_d": t.K_d, "Ke_d": t.K_e_d, "loop_denominator": t.loop_c,
            "loop_denominator_d": t.loop_d, "poles": list(p.poles),
            "observer_pole": p.observer_pole})

    def linear_model(self) -> LinearModel:
        """Both input columns; tau's is zero without an ankle loop."""
        A, B = self.linear()
        B_tau = self.linearisation.B_tau
        return LinearModel.of(self.first.y_eq, self.first.alpha, A,
                              np.column_stack([B[:, 0], np.zeros(4) if B_tau is None else B_tau]))

    def mrac_record(self) -> MracRecord:
        m = self.mrac
        return MracRecord(tuple(m.K_x), m.K_r, tuple(tuple(row) for row in m.P),
                          tuple(tuple(float(v) for v in row) for row in m.A_m),
                          tuple(float(v) for v in m.B_m.ravel()),
                          reference_dc_gain(m.A_m, m.B_m), self.adaptation())

    def record_parts(self) -> dict[str, object]:
        """The parts of its ControllerRecord (derive/record.py) that the design alone makes."""
        p = self.params
        return {"design": self.name, "model": self.model, "params": Path(p.path).name,
                "Ts": p.Ts, "linear": self.linear_model(), "loop": self.loop_record(),
                "bounds": {"u_c": p.F_max,
                           "tau": self.ankle_loop.tau_max if self.ankle_loop is not None else 0.0},
                "mrac": self.mrac_record(), "sensitivity": self.sensitivity()}

    def to_json(self) -> dict[str, object]:
        """record_parts() as design.json writes them (`balance design`)."""
        return {k: asdict(v) if is_dataclass(v) else v for k, v in self.record_parts().items()}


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


def program_inputs(p: Params, s: DesignSpec) -> dict[str, float]:
    """The keyword arguments of a design program (derive/program.py INPUT_NAMES)."""
    robot = p.robot() | dict.fromkeys(s.ignored_robot_keys, 0.0)
    return {**robot, "mu1": p.poles[0], "mu2": p.poles[1], "s_o": p.observer_pole, "T_s": p.Ts,
            "q11": p.Q[0][0], "q12": p.Q[0][1], "q22": p.Q[1][1], "omega_m": p.omega_m,
            "zeta_m": p.zeta_m, "mu_a1": p.ankle_poles[0], "mu_a2": p.ankle_poles[1],
            "s_a": p.ankle_observer_pole, "p_b": p.ankle_balance_pole, "w_foot": p.half_width,
            "cop_margin": p.cop_margin}


def design_of(p: Params, s: DesignSpec, evaluated: dict[str, dict[str, object]]) -> Design:
    """A Design from its evaluated program (codegen/programs.py design()), checked."""
    groups = {group: {k: float(v) for k, v in numbers.items()} for group, numbers in evaluated.items()}
    _check(p, s, groups)
    mrac = Mrac.of(groups["mrac"])
    Phi_m, Gamma_m = zoh(mrac.A_m, mrac.B_m, p.Ts)
    ankle = groups.get("ankle_loop")
    if ankle is not None and p.ankle_interface == "position":  # the sole's bound or the servo's
        ankle["tau_max"] = min(ankle["tau_max"], p.servo_stall_torque)
    return Design(s, p, FirstSubsystem.of(groups["first_subsystem"]),
                  TiltLoop.of(groups["tilt_loop"]), mrac,
                  Linearisation.of(groups["linearisation"]),
                  AnkleLoop.of(ankle) if ankle is not None else None, Phi_m, Gamma_m)


def _check(p: Params, s: DesignSpec, groups: dict[str, dict[str, float]]) -> None:
    bad = sorted(f"{group}.{k}" for group, numbers in groups.items()
                 for k, v in numbers.items() if not np.isfinite(v))
    if bad:
        key = ("ankle.poles" if all(b.startswith("ankle_loop.") for b in bad)
               else "design.poles")
        raise ParamError(p.path, key, f"the design is not finite ({', '.join(bad)})")
    first = groups["first_subsystem"]
    if abs(first["b"]) < 1e-12:
        raise ParamError(p.path, "robot.y_m", "Eq. 12 loses its input (b = 0): uncontrollable")
    if s.loop.kind == "cart-tilt":
        _check_tilt_loop(p, first, groups["tilt_loop"])
    if not (p.y_min <= first["y_eq"] <= p.y_max):
        raise ParamError(p.path, "limits.y_max",
                         f"the equilibrium y_eq = {first['y_eq']:.4f} m is outside the travel "
                         f"[{p.y_min}, {p.y_max}]")


def _check_tilt_loop(p: Params, first: dict[str, float], loop: dict[str, float]) -> None:
    """LOOP_MARGIN and GAIN_BOUND, on the continuous and the discrete design."""
    for key in ("loop_c", "loop_d"):
        if abs(loop[key]) < LOOP_MARGIN:
            raise ParamError(p.path, "design.poles",
                             f"near singular: the algebraic loop X1 = theta - lam*v, v = -K x_hat "
                             f"has |1 - lam*(k1 + k2*K_e)| = {abs(loop[key]):.3g}, below "
                             f"{LOOP_MARGIN} (derive/design.py LOOP_MARGIN)")
    gains = {k: loop[k] for k in ("k1", "k2", "k1_d", "k2_d")}
    big = {k: v for k, v in gains.items() if not abs(v) <= GAIN_BOUND}
    if big:
        shown = ", ".join(f"{k} = {v:.4g}" for k, v in big.items())
        raise ParamError(p.path, "design.poles",
                         f"near singular: {shown} beyond {GAIN_BOUND:g} (derive/design.py "
                         f"GAIN_BOUND; Eq. 11's b = {first['b']:.3g}: the cart barely moves the leg)")


