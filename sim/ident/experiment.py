"""An identification experiment the stabilising controller can carry out safely
(`balance experiment`, issue 22 section 2, in simulation).

The excitation is a pseudo-random binary sequence added to the controller's commands, as a
board would add it after balance_step: on the cart force u_c, and on the ankle torque tau
where the design has an ankle loop, each from its own maximal-length shift register and
held for a number of samples (its bandwidth). The log records the commands with the
excitation in them (derive/contract.py LOG_COLUMNS), which is what a fit needs.

The plan is made safe in the simulator, on the parameter file's [hardware]: the amplitudes
start at a share of the actuator bounds and halve until the run keeps |theta| below the
stated tilt bound and the cart inside its travel with the stated margin. The plan records
what the check found, so a plan run on the robot carries its own evidence."""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from codegen.outputs import record_of
from derive.contract import OUTPUT_NAMES, PRBS_TAPS, STATUS_BIT
from derive.errors import UserError
from sim.loop.controllers import python_controller
from sim.loop.simulate import Setup, simulate, summary

START_SHARE = 0.25        # of F_max and of the ankle's torque bound
HALVINGS = 8              # at most: 0.25 / 2^8 of the bounds
THETA_BOUND_DEG = 2.5     # |theta| the experiment keeps below (the board arms below 3)
CART_MARGIN_M = 0.01      # from either rail end
FAULT_BITS = STATUS_BIT["INPUT_NONFINITE"] | STATUS_BIT["INPUT_RANGE"] | STATUS_BIT["STATE_RESET"]


@dataclass(frozen=True)
class Signal:
    amplitude: float      # N or N m
    hold: int             # samples each bit is held
    bits: int             # the shift register's length: period 2^bits - 1 bits
    seed: int             # the register's start (non-zero)


@dataclass(frozen=True)
class Plan:
    design: str
    params: str
    Ts: float
    duration: float
    theta0_deg: float
    theta_bound_deg: float
    cart_margin_m: float
    u_c: Signal
    tau: Signal | None
    checked: dict[str, object] | None = None  # what the simulated run of the plan found

    def to_json(self) -> dict[str, object]:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict[str, object]) -> Plan:
        try:
            tau = data.get("tau")
            return cls(**{**data, "u_c": Signal(**data["u_c"]),
                          "tau": Signal(**tau) if tau else None})
        except (TypeError, KeyError) as exc:
            raise UserError(f"not an experiment plan ({exc})") from None


def prbs(signal: Signal, steps: int) -> np.ndarray:
    """+-amplitude, one register bit per `hold` samples."""
    n, k = signal.bits, PRBS_TAPS[signal.bits]
    state = signal.seed & ((1 << n) - 1) or 1
    bits = np.empty(-(-steps // signal.hold), dtype=float)
    for i in range(len(bits)):
        new = ((state >> (n - 1)) ^ (state >> (k - 1))) & 1
        state = ((state << 1) | new) & ((1 << n) - 1)
        bits[i] = 1.0 if new else -1.0
    return signal.amplitude * np.repeat(bits, signal.hold)[:steps]


class ExcitedController:
    """A controller with the plan's excitation added to its commands, as the flight image's
    experiment.c adds it (the board's experiment frame, frame_fields): from sample 0 for the
    plan's ticks, none on a tick whose status is a fault (the sequence goes on), clipped to
    the bounds, and stopped for good once the measured tilt or the cart leaves the plan's
    bounds. `board` does the sum and the clipping in float32, as the board does (with the C
    controller, the same commands to the bit)."""

    def __init__(self, generated: Path, plan: Plan, F_max: float, tau_max: float,
                 y_range: tuple[float, float], inner=None, board: bool = False) -> None:  # noqa: ANN001
        self.inner = inner if inner is not None else python_controller(generated, 1)
        self.names = list(OUTPUT_NAMES)
        self.ticks = plan_ticks(plan)
        self.du = prbs(plan.u_c, self.ticks)
        self.dtau = prbs(plan.tau, self.ticks) if plan.tau else np.zeros(self.ticks)
        self.F_max, self.tau_max, self.k = F_max, tau_max, 0
        self.theta_bound = np.deg2rad(plan.theta_bound_deg)
        self.y_low, self.y_high = y_range[0] + plan.cart_margin_m, y_range[1] - plan.cart_margin_m
        self.number = np.float32 if board else float
        self.stopped_at: int | None = None

    def step(self, theta, y, *rest):  # noqa: ANN001, ANN002, ANN201
        out = list(self.inner.step(theta, y, *rest))
        k = self.k
        self.k += 1
        if k >= self.ticks or self.stopped_at is not None:
            return tuple(out)
        if not (abs(float(theta[0])) <= self.theta_bound and self.y_low <= float(y[0]) <= self.y_high):
            self.stopped_at = k
            return tuple(out)
        status = int(np.asarray(out[self.names.index("status")]).ravel()[0])
        if status & FAULT_BITS:
            return tuple(out)
        n = self.number
        for name, bound, d in (("u_c", self.F_max, self.du), ("tau", self.tau_max, self.dtau)):
            i = self.names.index(name)
            value = n(n(float(np.asarray(out[i]).ravel()[0])) + n(d[k]))
            out[i] = np.array([float(min(max(value, -n(bound)), n(bound)))])
        return tuple(out)

    def gains(self) -> np.ndarray:
        if hasattr(self.inner, "gains"):
            return self.inner.gains()
        return np.column_stack([np.atleast_1d(getattr(self.inner, g)) for g in ("k_x1", "k_x2", "k_r")])


def plan_ticks(plan: Plan) -> int:
    return int(round(plan.duration / plan.Ts))


def frame_fields(plan: Plan, y_range: tuple[float, float]) -> dict[str, float | int]:
    """The link's experiment frame (derive/contract.py) for `plan` on rails `y_range`."""
    tau = plan.tau or Signal(0.0, hold=1, bits=min(PRBS_TAPS), seed=1)
    fields: dict[str, float | int] = {}
    for name, signal in (("u_c", plan.u_c), ("tau", tau)):
        fields |= {f"{name}_amplitude": signal.amplitude, f"{name}_hold": signal.hold,
                   f"{name}_bits": signal.bits, f"{name}_seed": signal.seed}
    return fields | {"ticks": plan_ticks(plan), "theta_bound": float(np.deg2rad(plan.theta_bound_deg)),
                     "y_low": y_range[0] + plan.cart_margin_m, "y_high": y_range[1] - plan.cart_margin_m}


def tau_bound(setup: Setup) -> float:
    return float(record_of(setup.generated).bounds["tau"])


def run(setup: Setup, plan: Plan):  # noqa: ANN201 (sim.loop.simulate.Result)
    """The plan on the simulated robot of `setup` (its [hardware] and --robot overrides)."""
    setup = replace(setup, duration=plan.duration, theta0_deg=plan.theta0_deg)
    p = setup.params
    ctrl = ExcitedController(setup.generated, plan, p.F_max, tau_bound(setup), (p.y_min, p.y_max))
    result = simulate(replace(setup, runs=1, external=ctrl))
    result.excitation_stopped_at = ctrl.stopped_at
    return result


def check(setup: Setup, plan: Plan) -> dict[str, object]:
    """Whether the plan's simulated run stays inside its bounds, and by how much."""
    return judged(setup, plan, run(setup, plan))


def judged(setup: Setup, plan: Plan, result) -> dict[str, object]:  # noqa: ANN001 (run's Result)
    """check() of a run of the plan already made."""
    p = setup.params
    theta_max = float(np.degrees(np.abs(result.theta[:, 0]).max()))
    y = result.y[:, 0]
    room = float(min(y.min() - p.y_min, p.y_max - y.max()))
    s = summary(result, 0, setup.theta0_deg)
    stopped = result.excitation_stopped_at
    safe = (not s["fell"]) and stopped is None and theta_max < plan.theta_bound_deg \
        and room >= plan.cart_margin_m
    return {"safe": bool(safe), "fell": s["fell"], "max_abs_theta_deg": theta_max,
            "excitation_stopped_s": None if stopped is None else round(stopped * p.Ts, 9),
            "cart_room_m": room, "u_c_rms": float(np.sqrt(np.mean(result.u_c[:, 0] ** 2))),
            "tau_rms": float(np.sqrt(np.mean(result.tau[:, 0] ** 2)))}


def unsafe_reason(plan: Plan, found: dict[str, object]) -> str:
    """Why judged() calls a run unsafe, in words."""
    if found["fell"]:
        return "the robot falls"
    if found["excitation_stopped_s"] is not None:
        return (f"the excitation stopped at {found['excitation_stopped_s']:g} s: the measured tilt "
                "or the cart left the plan's bounds")
    if found["max_abs_theta_deg"] >= plan.theta_bound_deg:
        return f"|theta| reaches {found['max_abs_theta_deg']:.3g} degrees (bound {plan.theta_bound_deg:g})"
    return f"the cart comes within {found['cart_room_m']:.3g} m of a rail end (margin {plan.cart_margin_m:g})"


def design(setup: Setup, design_name: str, duration: float, seed: int = 1,
           theta_bound_deg: float = THETA_BOUND_DEG, cart_margin_m: float = CART_MARGIN_M) -> Plan:
    """The largest amplitudes (START_SHARE of the bounds, halved as needed) whose simulated
    run stays inside the bounds; UserError if none does."""
    p = setup.params
    tau_max = tau_bound(setup)
    for halving in range(HALVINGS + 1):
        share = START_SHARE / 2 ** halving
        plan = Plan(design_name, Path(p.path).name, p.Ts, duration, setup.theta0_deg,
                    theta_bound_deg, cart_margin_m,
                    Signal(share * p.F_max, hold=5, bits=10, seed=seed),
                    Signal(share * tau_max, hold=3, bits=9, seed=seed + 7) if tau_max > 0 else None)
        found = check(setup, plan)
        if found["safe"]:
            return replace(plan, checked=found | {"share_of_bounds": share})
    raise UserError(f"no excitation down to {START_SHARE / 2 ** HALVINGS:.3g} of the actuator bounds "
                    f"keeps |theta| below {theta_bound_deg} degrees and the cart {cart_margin_m} m "
                    f"from its rail ends: the controller does not hold the robot well enough to "
                    f"identify it ({found})")
