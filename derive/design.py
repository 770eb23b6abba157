"""Numbers for one parameter file and one design (derive/designs/): the committed symbolic
program evaluated into typed groups, plus checks."""

from __future__ import annotations

from dataclasses import asdict, dataclass, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

from derive.designs.spec import DesignSpec
from derive.discrete import zoh
from derive.groups import FirstSubsystem, HeldLoop, Linearisation, Mrac, TiltLoop
from derive.params import ParamError, Params
from derive.record import LinearModel, LoopRecord, MracRecord

LEGACY_MODEL = {"paper": "paper", "derived": "corrected"}  # `balance design --model`


@dataclass(frozen=True)
class Design:
    spec: DesignSpec
    params: Params
    first: FirstSubsystem
    tilt_loop: TiltLoop
    mrac: Mrac
    linearisation: Linearisation
    own_loop: Any  # the loop kind's own group (derive/designs/loops/), None without one
    Phi_m: np.ndarray  # Eq. 18 at T_s, exact zero-order hold
    Gamma_m: np.ndarray

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def model(self) -> str:
        return self.spec.model

    @property
    def robust_adaptation(self) -> bool:
        """Projection, dead zone and freezing (the toolchain's own designs)."""
        return self.spec.robust_adaptation

    @property
    def held_loop(self) -> HeldLoop:
        """The loop of Eq. 12's form that holds theta (its kind says which)."""
        return self.spec.loop.held_loop(self)[0]

    @property
    def held_lambda(self) -> float:
        """Eq. 11's lambda of the held loop (0 where theta itself is fed back)."""
        return self.spec.loop.held_loop(self)[1]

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
        return self.spec.loop.sensitivity(self)

    def loop_record(self) -> LoopRecord:
        """The loop that holds theta, as its kind records it."""
        what, gains = self.spec.loop.gains(self)
        return LoopRecord(self.spec.loop.kind, what, gains)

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
                "bounds": {"u_c": p.F_max, "tau": self.spec.loop.tau_max(self)},
                "mrac": self.mrac_record(), "sensitivity": self.sensitivity()}

    def to_json(self) -> dict[str, object]:
        """record_parts() as design.json writes them (`balance design`)."""
        return {k: asdict(v) if is_dataclass(v) else v for k, v in self.record_parts().items()}


def reference_dc_gain(A_m: np.ndarray, B_m: np.ndarray) -> float:
    """Steady-state y_m / r of the reference model (Eq. 18)."""
    return float(-(np.linalg.solve(A_m, B_m))[0, 0])


def program_inputs(p: Params, s: DesignSpec) -> dict[str, float]:
    """The keyword arguments of a design program (derive/program.py INPUT_NAMES)."""
    robot = p.robot() | dict.fromkeys(s.ignored_robot_keys, 0.0)
    return {**robot, "mu1": p.poles[0], "mu2": p.poles[1], "s_o": p.observer_pole, "T_s": p.Ts,
            "q11": p.Q[0][0], "q12": p.Q[0][1], "q22": p.Q[1][1], "omega_m": p.omega_m,
            "zeta_m": p.zeta_m, "mu_a1": p.ankle_poles[0], "mu_a2": p.ankle_poles[1],
            "s_a": p.ankle_observer_pole, "p_b": p.ankle_balance_pole, "w_foot": p.half_width,
            "cop_margin": p.cop_margin, "r_imu": p.imu_mount_height}


def design_of(p: Params, s: DesignSpec, evaluated: dict[str, dict[str, object]]) -> Design:
    """A Design from its evaluated program (codegen/programs.py design()), checked."""
    groups = {group: {k: float(v) for k, v in numbers.items()} for group, numbers in evaluated.items()}
    _check(p, s, groups)
    mrac = Mrac.of(groups["mrac"])
    Phi_m, Gamma_m = zoh(mrac.A_m, mrac.B_m, p.Ts)
    own = s.loop.own(p, groups.get(s.loop.group), groups) if s.loop.group else None
    return Design(s, p, FirstSubsystem.of(groups["first_subsystem"]),
                  TiltLoop.of(groups["tilt_loop"]), mrac,
                  Linearisation.of(groups["linearisation"]), own, Phi_m, Gamma_m)


def _check(p: Params, s: DesignSpec, groups: dict[str, dict[str, float]]) -> None:
    bad = sorted(f"{group}.{k}" for group, numbers in groups.items()
                 for k, v in numbers.items() if not np.isfinite(v))
    if bad:
        own = s.loop.group
        key = (s.loop.poles_key if own and all(b.startswith(f"{own}.") for b in bad)
               else "design.poles")
        raise ParamError(p.path, key, f"the design is not finite ({', '.join(bad)})")
    first = groups["first_subsystem"]
    if abs(first["b"]) < 1e-12:
        raise ParamError(p.path, "robot.y_m", "Eq. 12 loses its input (b = 0): uncontrollable")
    s.loop.check(p, groups)
    if not (p.y_min <= first["y_eq"] <= p.y_max):
        raise ParamError(p.path, "limits.y_max",
                         f"the equilibrium y_eq = {first['y_eq']:.4f} m is outside the travel "
                         f"[{p.y_min}, {p.y_max}]")
