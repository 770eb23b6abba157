"""Closed-loop simulation: the generated controller at T_s (zero-order hold) on a plant
integrated with fixed-step RK4 at T_s/SUBSTEPS, vectorised over runs.

Loops: `cascade`, as the paper simulated it (the pendulum sees the cart exactly at the
reference the first subsystem produces; the MRAC drives the real cart after it; the
cart never acts back), and `coupled`, the real closed loop (the actual cart drives the
pendulum and the ankle torque, where the design has one, acts on the leg). A run has
fallen by derive/safety.py's one definition, which the firmware's supervisor shares:
|theta| > 30 degrees, the cart outside its travel, or the ankle torque at the simulated
robot's tipping limit ((M+m) g half_width) for longer than TIP_TIME_S;
a fallen coupled run is frozen there (and the loop stops once every run has fallen), a
cascade run goes on (its pendulum does not depend on the cart) so X1 can be read to the
end. The cascade is the paper's
construction of Eq. 12 and exists for the paper and corrected designs only.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np

from codegen.outputs import Generated, record_of
from codegen.programs import IMU_MODULE, committed
from derive.contract import OUTPUT_NAMES, STATUS_BIT
from derive.designs import REGISTRY
from derive.errors import SetupError
from derive.imu import Imu, counts
from derive.params import Params
from derive.program import MODELS
from derive.safety import FALL_THETA_DEG, FALL_THETA_RAD, FALL_WHY, FOOT_ROLL_FALL_RAD, TIP_TIME_S, samples
from sim.loop import hold as compiled_hold
from sim.loop.controllers import CController, python_controller
from sim.loop.hardware import Hardware, Lag, Servo, coulomb, direct, quantise, shortest_lag, substeps
from sim.loop.mujoco_plant import FEET, MujocoPlant, advance
from sim.loop.plant import ROBOT_KEYS, Plant, rk4

FALL_DEG = FALL_THETA_DEG
FALL_THETA = FALL_THETA_RAD
TIP_TOLERANCE = 1e-6  # relative: a torque clamped exactly at the limit counts as at it
SUBSTEPS = 2  # RK4 steps per sample: bench/convergence.py, max theta error <= 2.2e-9 rad (ideal)
LOOPS = ("cascade", "coupled")
DERIVED_PLANTS = MODELS  # derived in derive/, committed in generated/program/
PLANTS = (*DERIVED_PLANTS, "mujoco")   # mujoco: an independent engine (sim/loop/mujoco_plant.py)
CASCADE_DESIGNS = tuple(n for n, s in REGISTRY.items() if s.cascade)  # Eq. 12's construction


@dataclass
class Setup:
    params: Params
    generated: Path
    plant: str = "derived"
    foot: str = "free"  # the mujoco plant's foot: free on a floor, or pinned as derived
    loop: str = "coupled"
    duration: float = 10.0
    theta0_deg: float = 2.0
    controller: str = "python"
    noise_theta_deg: float = 0.0
    noise_y: float = 0.0
    disturbance: float | np.ndarray = 0.0
    runs: int = 1
    robot: dict[str, np.ndarray] = field(default_factory=dict)
    theta0: np.ndarray | None = None
    seed: int = 0
    jitter: float = 0.0          # s, 1 sigma of the sampling instant (the hold stays T_s long)
    pushes: np.ndarray | None = None  # (runs, 3): time s, duration s, force N on the body
    hardware: Hardware | None = None  # None: the parameter file's [hardware] (or its defaults)
    run_seeds: np.ndarray | None = None  # per-run noise streams (default: the run's index)
    external: object | None = None  # a controller outside this process (sim/board/hil.py), one run
    after_fall: float = 0.0  # s a fallen coupled run goes on (HIL faults: what the board did)
    # samples the board's IMU filter ran on sample 0's readings before the run: a HIL board's
    # arming, whose ticks repeat sample 0 (sim/board/hil.py: the host's run of the same C)
    imu_preroll: int = 0

    def __post_init__(self) -> None:
        self.generated = Path(self.generated)  # a string is a path too (the Python API)

    @classmethod
    def fresh(cls, params: str | Path, design: str, **settings: object) -> Setup:
        """A run of the controller generated for `params` and `design`, checked fresh; the
        parameter file is read once."""
        controller = Generated.fresh(params, design)
        return cls(params=controller.params, generated=controller.folder, **settings)


@dataclass
class Result:
    t: np.ndarray
    theta: np.ndarray
    y: np.ndarray
    y_ref: np.ndarray
    u_c: np.ndarray
    v: np.ndarray
    X1: np.ndarray
    status: np.ndarray
    fell: np.ndarray
    t_fall: np.ndarray
    fall_reason: list[str | None]
    gains: np.ndarray | None = None
    tau: np.ndarray | None = None
    several_roots: np.ndarray | None = None  # cascade: (steps, runs), Eq. 12 had several roots
    unsolved_roots: np.ndarray | None = None  # cascade: (steps, runs), no candidate solved Eq. 12
    theta_measured: np.ndarray | None = None  # what the sensors gave the controller
    y_measured: np.ndarray | None = None
    servo_position: np.ndarray | None = None  # a position servo: what its driver commanded from


def _robot(setup: Setup) -> dict[str, np.ndarray]:
    p = setup.params
    base = {k: np.full(setup.runs, getattr(p, k), dtype=float) for k in ROBOT_KEYS}
    if setup.plant == "paper":
        base.update(I_c=np.zeros(setup.runs), h=np.zeros(setup.runs))
    base.update({k: np.asarray(v, dtype=float) for k, v in setup.robot.items()})
    return base


def _controller(setup: Setup):  # noqa: ANN202
    if setup.external is not None:
        return setup.external
    if setup.controller == "python":
        return python_controller(setup.generated, setup.runs)
    if setup.runs != 1:
        raise ValueError("the C controller runs one simulation at a time (--controller python "
                         "vectorises)")
    return HostC(CController(setup.generated))


class HostC:
    """The host build of the generated C as a controller of one run (one-element arrays)."""

    def __init__(self, ctrl: CController) -> None:
        self.ctrl = ctrl

    def state(self) -> bytes:
        return bytes(self.ctrl.state)

    def set_state(self, saved: bytes) -> None:
        ctypes.memmove(ctypes.addressof(self.ctrl.state), saved, len(saved))

    def step(self, *inputs):  # noqa: ANN002, ANN201
        out = self.ctrl.step(*(float(x[0]) for x in inputs))
        return tuple(np.array([x]) for x in out)

    def gains(self) -> np.ndarray:
        s = self.ctrl.state_values()
        return np.array([[s["k_x1"], s["k_x2"], s["k_r"]]])


class RetunedC(HostC):
    """The host build of the C with live parameters changed at given samples, as a board's
    table is swapped at a tick boundary: (sample, name, value) rows."""

    def __init__(self, generated: Path, swaps: list[tuple[int, str, float]]) -> None:
        super().__init__(CController(generated))
        self.swaps, self.k = swaps, 0

    def step(self, *inputs):  # noqa: ANN002, ANN201
        for sample, name, value in self.swaps:
            if sample == self.k and not self.ctrl.set_param(name, value):
                raise ValueError(f"{name} = {value}: outside its bounds")
        self.k += 1
        return super().step(*inputs)


GAIN_NAMES = ("k_x1", "k_x2", "k_r")


def _gains(ctrl, out: np.ndarray) -> None:  # noqa: ANN001
    """The adaptive gains into out (runs, 3)."""
    if hasattr(ctrl, "gains"):
        out[...] = ctrl.gains()
        return
    for j, name in enumerate(GAIN_NAMES):
        out[:, j] = getattr(ctrl, name)


PROBE_STEP = 1e-3           # rad, the secant's step
PROBE_OFFSETS = (0.0, -0.2, 0.2)  # rad, where the secant looks for y_ref's unsaturated branch
ROOT_TOLERANCE = 1e-9  # rad: a candidate whose residual is below this solves Eq. 12


class _Probes:
    """Controller steps from one saved state for several tilts: y_ref and whether it
    saturated, per tilt. A vectorised (Python) controller takes them all in one step of as
    many copies of its runs, element for element the same numbers; any other controller
    (the host C) one after the other, its state restored before each."""

    def __init__(self, ctrl, saved: tuple, rest: tuple[np.ndarray, ...]) -> None:  # noqa: ANN001
        self.ctrl, self.saved, self.rest = ctrl, saved, rest  # the inputs after theta
        self.runs = getattr(ctrl, "n", None) if hasattr(ctrl, "params") else None

    def __call__(self, thetas: list[np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
        if self.runs is None:
            return [self._one(theta) for theta in thetas]
        k, n = len(thetas), self.runs
        wide = type(self.ctrl)(k * n)
        wide.params = dict(self.ctrl.params)
        wide.set_state(tuple(np.tile(np.broadcast_to(x, (n,)), k) for x in self.saved))
        y_ref, saturated = self._named(wide.step(np.concatenate(thetas),
                                                 *(np.tile(x, k) for x in self.rest)))
        return [(y_ref[j * n:(j + 1) * n], saturated[j * n:(j + 1) * n]) for j in range(k)]

    def _one(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.ctrl.set_state(self.saved)
        return self._named(self.ctrl.step(theta, *self.rest))

    @staticmethod
    def _named(out: tuple) -> tuple[np.ndarray, np.ndarray]:
        named = _named(out)
        return named["y_ref"], (named["status"].astype(np.uint32) & STATUS_BIT["Y_REF_SATURATED"]) != 0


def _simultaneous_step(ctrl, X1, beta, y_eq, rest, limits, theta_last):  # noqa: ANN001, ANN202
    """Both controller kinds offer state()/set_state(), so the probes can be undone.

    Eq. 12's Y = X1 + lam*v holds at the same instant the controller acts, as in the
    paper's continuous simulation: solve theta = X1 + beta*(y_ref(theta) - y_eq) for theta.
    y_ref is affine in theta until it saturates at y_min or y_max. The candidates are the
    affine branch's root (from a secant over two probes that did not saturate) and the two
    saturated roots; each is probed. Where more than one solves the equation, the root
    continuous with the last sample is taken (the one nearest theta_last, whichever branch
    it is on); where none solves, the smallest residual, and the sample is flagged. Returns
    theta, the controller's outputs and, per run, whether more than one root solved and
    whether none did. The probes run on a saved copy of the controller state; `rest` are the
    inputs after theta."""
    saved = ctrl.state()
    probe = _Probes(ctrl, saved, rest)
    candidates = [X1 + beta * (bound - y_eq) for bound in limits]
    affine = np.full_like(X1, np.nan)
    secants = probe([x for offset in PROBE_OFFSETS for x in (X1 + offset, X1 + offset + PROBE_STEP)])
    for j, offset in enumerate(PROBE_OFFSETS):
        (p0, sat0), (p1, sat1) = secants[2 * j], secants[2 * j + 1]
        slope = (p1 - p0) / PROBE_STEP
        root = (X1 + beta * (p0 - slope * (X1 + offset) - y_eq)) / (1.0 - beta * slope)
        affine = np.where(np.isnan(affine) & ~sat0 & ~sat1, root, affine)
    candidates.append(np.where(np.isnan(affine), X1, affine))
    residuals = np.vstack([np.abs(c - X1 - beta * (y_ref - y_eq))
                           for c, (y_ref, _) in zip(candidates, probe(candidates), strict=True)])
    solves = residuals <= ROOT_TOLERANCE
    distance = np.abs(np.vstack(candidates) - theta_last)
    solved = solves.any(axis=0)
    pick = np.where(solved, np.argmin(np.where(solves, distance, np.inf), axis=0),
                    np.argmin(residuals, axis=0))
    theta = np.choose(pick, candidates)
    if not solved.all():  # y_ref is not affine there: bracket a root on a grid and bisect it
        theta, found = _bracketed_root(probe, X1, beta, y_eq, theta_last, theta, ~solved)
        solved = solved | found
    ctrl.set_state(saved)
    return theta, ctrl.step(theta, *rest), solves.sum(axis=0) > 1, ~solved


SCAN = np.linspace(-0.5, 0.5, 101)  # rad about X1, where the bracketing search looks
BISECTIONS = 40


def _bracketed_root(probe, X1, beta, y_eq, theta_last, theta, unsolved):  # noqa: ANN001, ANN202
    """For the runs `unsolved`: the root of r(theta) = theta - X1 - beta (y_ref(theta) - y_eq)
    nearest theta_last among the sign changes of r on SCAN, bisected; (theta, found)."""
    def residual(points: np.ndarray) -> np.ndarray:
        (y_ref, _), = probe([points])
        return points - X1 - beta * (y_ref - y_eq)

    grid = [X1 + d for d in SCAN]
    r = np.vstack([res for res in (residual(g) for g in grid)])
    change = np.sign(r[:-1]) * np.sign(r[1:]) <= 0
    middle = np.vstack([0.5 * (a + b) for a, b in zip(grid[:-1], grid[1:], strict=True)])
    nearest = np.argmin(np.where(change, np.abs(middle - theta_last), np.inf), axis=0)
    found = unsolved & change.any(axis=0)
    runs = np.arange(len(X1))
    lo, hi = np.vstack(grid)[nearest, runs], np.vstack(grid)[nearest + 1, runs]
    r_lo = r[nearest, runs]
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        r_mid = residual(mid)
        left = np.sign(r_mid) == np.sign(r_lo)
        lo, r_lo = np.where(left, mid, lo), np.where(left, r_mid, r_lo)
        hi = np.where(left, hi, mid)
    root = 0.5 * (lo + hi)
    found &= np.abs(residual(root)) <= ROOT_TOLERANCE
    return np.where(found, root, theta), found


def check_setup(design: str, plant: str, foot: str, loop: str, noisy: bool) -> None:
    """SetupError, one line, where a run cannot be made as asked: stated once, for the
    Python API (simulate) and for the commands (balance/sim_commands.py)."""
    if loop == "cascade" and design not in CASCADE_DESIGNS:
        raise SetupError(f"--loop cascade is the paper's Eq. 12 construction; --design {design} "
                         "runs --loop coupled")
    if loop == "cascade" and noisy:
        raise SetupError("--loop cascade is the paper's noise-free construction on ideal "
                         "hardware; --noise-theta and --noise-y run in --loop coupled")
    if plant == "mujoco" and loop == "cascade":
        raise SetupError("--plant mujoco runs --loop coupled (the cascade is the paper's construction)")
    if foot not in FEET:
        raise SetupError(f"--foot {foot}: none of {', '.join(FEET)}")
    if foot != "free" and plant != "mujoco":
        raise SetupError(f"--foot {foot}: only the mujoco plant has a foot of its own")


def simulate(setup: Setup) -> Result:
    record = record_of(setup.generated)
    check_setup(record.design, setup.plant, setup.foot, setup.loop,
                setup.noise_theta_deg > 0 or setup.noise_y > 0)
    if setup.loop == "cascade":
        return _cascade(setup, record.loop.gains["lambda"])
    return _coupled(setup, record.loop.gains["lambda"])


def _start(setup: Setup) -> tuple[dict[str, np.ndarray], Plant | MujocoPlant, np.ndarray, np.ndarray]:
    robot = _robot(setup)
    y_eq = robot["m"] * robot["y_m"] / robot["M"]  # Eq. 7 for the simulated robot
    theta0 = (np.full(setup.runs, np.deg2rad(setup.theta0_deg)) if setup.theta0 is None
              else np.asarray(setup.theta0, dtype=float))
    x = np.column_stack([theta0, np.zeros(setup.runs), y_eq, np.zeros(setup.runs)])
    if setup.plant != "mujoco":
        return robot, Plant(setup.plant, robot), y_eq, x
    plant = MujocoPlant(robot, setup.params.half_width, setup.params.Ts, setup.foot == "free")
    plant.start(x)
    return robot, plant, y_eq, x


def _named(out: tuple) -> dict[str, np.ndarray]:
    return {name: np.asarray(v, dtype=float) for name, v in zip(OUTPUT_NAMES, out, strict=True)}


class _Recorder:
    NAMES = ("theta", "y", "theta_measured", "y_measured", *OUTPUT_NAMES)

    def __init__(self, steps: int, n: int) -> None:
        self.data = {k: np.zeros((steps, n)) for k in self.NAMES}
        self.gains = np.zeros((steps, n, 3))
        self.fell = np.zeros(n, dtype=bool)
        self.t_fall = np.full(n, np.nan)
        self.reason: list[str | None] = [None] * n
        self.tipping = np.zeros(n, dtype=int)  # samples in a row at the tipping limit
        self.servo: np.ndarray | None = None  # the servo's readings, where there is a servo

    def sample(self, k: int, x: np.ndarray, out: dict[str, np.ndarray], ctrl,  # noqa: ANN001
               measured: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        """One sample: the robot's state, what the sensors gave (default: the state itself)
        and the controller's outputs."""
        self.data["theta"][k], self.data["y"][k] = x[:, 0], x[:, 2]
        self.data["theta_measured"][k], self.data["y_measured"][k] = (
            measured if measured is not None else (x[:, 0], x[:, 2]))
        for name in OUTPUT_NAMES:
            self.data[name][k] = out[name]
        _gains(ctrl, self.gains[k])

    def servo_reading(self, k: int, reading: np.ndarray) -> None:
        if self.servo is None:
            self.servo = np.zeros_like(self.data["theta"])
        self.servo[k] = reading

    def judge(self, k: int, x: np.ndarray, p: Params, tau: np.ndarray, sole: np.ndarray,
              foot_roll: np.ndarray | None = None) -> None:
        """A fall (derive/safety.py): |theta| past FALL_THETA, the cart off its travel, and
        either the ankle torque at the simulated robot's tipping limit for longer than
        TIP_TIME_S (the conservative rule) or, for a foot free on a floor, its roll."""
        over_theta = np.abs(x[:, 0]) > FALL_THETA
        over_cart = (x[:, 2] < p.y_min) | (x[:, 2] > p.y_max) | ~np.isfinite(x).all(axis=1)
        if foot_roll is None:
            self.tipping = np.where(np.abs(tau) >= sole * (1 - TIP_TOLERANCE), self.tipping + 1, 0)
            over_sole, sole_reason = self.tipping > samples(TIP_TIME_S, p.Ts), "tipping_onset"
        else:
            over_sole, sole_reason = np.abs(foot_roll) > FOOT_ROLL_FALL_RAD, "foot_roll"
        newly = (over_theta | over_cart | over_sole) & ~self.fell
        for i in np.flatnonzero(newly):
            self.reason[i] = ("theta" if over_theta[i] else "cart_travel" if over_cart[i]
                              else sole_reason)
        self.t_fall[newly] = round((k + 1) * p.Ts, 9)  # to the sample, not 0.6900000000000001
        self.fell |= newly

    def result(self, Ts: float, lam: float, hold_fallen: bool = True) -> Result:
        """A fallen run's records hold the values of its last sample from there on (the
        cascade's go on: its pendulum does not depend on the cart)."""
        for i in np.flatnonzero(self.fell if hold_fallen else []):
            last = int(round(self.t_fall[i] / Ts)) - 1
            for values in (*self.data.values(), self.gains,
                           *((self.servo,) if self.servo is not None else ())):
                values[last + 1:, i] = values[last, i]
        r = self.data
        t = np.arange(r["theta"].shape[0]) * Ts
        return Result(t, r["theta"], r["y"], r["y_ref"], r["u_c"], r["v"], r["theta"] - lam * r["v"],
                      r["status"].astype(np.uint32), self.fell, self.t_fall, self.reason,
                      self.gains, r["tau"], theta_measured=r["theta_measured"],
                      y_measured=r["y_measured"], servo_position=self.servo)


class _Draws:
    """Standard normal draws per run and sample (tilt noise, cart noise, jitter), each run
    from its own stream seeded by (seed, run_seeds[i]): a run sees the same noise whatever
    else shares its batch, and runs given the same run seed see the same noise (common
    random numbers, as the margin search uses)."""

    def __init__(self, setup: Setup, steps: int) -> None:
        self.seeds = np.arange(setup.runs) if setup.run_seeds is None else np.asarray(setup.run_seeds)
        self.seed, self.steps = setup.seed, steps
        self.normal = np.stack([np.random.default_rng([setup.seed, int(s)]).standard_normal(
            (steps, 3), dtype=np.float32) for s in self.seeds], axis=1)
        self._imu: np.ndarray | None = None

    def __call__(self, k: int, which: int) -> np.ndarray:
        return self.normal[k, :, which].astype(float)

    def imu(self, k: int) -> np.ndarray:
        """(runs, 3) draws for the accelerometer's Y and Z and the gyro, from streams of their
        own (the tilt, cart and jitter streams stay as they were)."""
        if self._imu is None:
            self._imu = np.stack([np.random.default_rng([self.seed, int(s), 1]).standard_normal(
                (self.steps, 3), dtype=np.float32) for s in self.seeds], axis=1)
        return self._imu[k].astype(float)


class ImuSignals:
    """What the MPU-6000 senses at each sample before its noise and counts (derive/imu.py):
    the specific force at the mount point along Y and Z and the body's rate, each through the
    DLPF (the hold's IMU columns: the lagged tilt and rate, the lagged tangential acceleration
    their difference quotient), turned by the mount's misalignment (theta_bias), plus the
    biases and the gyro's drift.

    The DLPF is taken as one first-order lag (derive/imu.py dlpf_lag) applied to theta and
    theta_dot; sin, cos and the square of the lagged values stand for the lagged sin, cos
    and square (a few ms of lag on a signal that changes over tenths of a second)."""

    def __init__(self, imu: Imu, g: np.ndarray, Ts: float) -> None:
        self.imu, self.g, self.Ts = imu, g, Ts
        self.readings = committed(IMU_MODULE).specific_force

    def __call__(self, z: np.ndarray, hw: dict[str, np.ndarray], k: int | np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """accel_y, accel_z (m/s^2) and gyro_x (rad/s) at sample k."""
        imu = self.imu
        rate = z[:, Z_IMU_RATE]
        accel = (z[:, 1] - rate) / hw["theta_lag"]
        f_y, f_z = self.readings(z[:, Z_IMU], rate, accel, imu.mount_height, imu.lateral_offset,
                                 self.g)
        c, s = np.cos(hw["theta_bias"]), np.sin(hw["theta_bias"])
        return (c * f_y + s * f_z + imu.accel_bias, c * f_z - s * f_y,
                rate + imu.gyro_bias + imu.gyro_bias_drift * k * self.Ts)


class ImuReadings:
    """The MPU-6000 as the board reads it (ImuSignals plus white noise, rounded to counts and
    saturated), then the board's generated complementary filter (python/balance_imu.py)."""

    def __init__(self, imu: Imu, generated: Path, g: np.ndarray, Ts: float) -> None:
        self.signals = ImuSignals(imu, g, Ts)
        self.filter = Generated(generated).imu_module()
        self.state = self.filter.init(len(g))

    def counts(self, z: np.ndarray, hw: dict[str, np.ndarray], noise: np.ndarray, k: int
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """accel_y, accel_z, gyro_x in counts (int16) at sample k."""
        imu = self.signals.imu
        f_y, f_z, gyro = self.signals(z, hw, k)
        return (counts(f_y + imu.accel_sigma * noise[:, 0], imu.accel_lsb),
                counts(f_z + imu.accel_sigma * noise[:, 1], imu.accel_lsb),
                counts(gyro + imu.gyro_sigma * noise[:, 2], imu.gyro_lsb))

    def __call__(self, z: np.ndarray, hw: dict[str, np.ndarray], noise: np.ndarray, k: int,
                 preroll: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """(theta, theta_dot) as the board's filter gives them, after `preroll` steps on the
        same readings."""
        readings = self.counts(z, hw, noise, k)
        for _ in range(preroll):
            self.filter.step(self.state, *readings)
        theta, theta_dot = self.filter.step(self.state, *readings)
        return theta.astype(float), theta_dot.astype(float)


def _hold(setup: Setup, draws: _Draws, k: int) -> np.ndarray:
    """The sample period, with the sampling instant jittered (the hold stays about T_s)."""
    n, Ts = setup.runs, setup.params.Ts
    if setup.jitter <= 0:
        return np.full(n, Ts)
    return Ts + np.clip(setup.jitter * draws(k, 2), -0.5 * Ts, 0.5 * Ts)


def _cascade(setup: Setup, lam: float) -> Result:
    """The paper's cascade, on ideal hardware. theta(0) is the initial tilt exactly: the first
    sample sets X1(0) = theta0 - lam*v(0), so the feed-through of Eq. 12 does not add to it."""
    p, n = setup.params, setup.runs
    steps = int(round(setup.duration / p.Ts))
    robot, plant, y_eq, x = _start(setup)
    draws = _Draws(setup, steps)
    ctrl = _controller(setup)
    beta = plant.feedthrough(x)
    rec = _Recorder(steps, n)
    sole = (robot["M"] + robot["m"]) * robot["g"] * p.half_width
    y_ref_prev = x[:, 2].copy()
    several = np.zeros((steps, n), dtype=bool)  # samples where Eq. 12 had more than one root
    unsolved = np.zeros((steps, n), dtype=bool)  # ... and where no candidate solved it
    for k in range(steps):
        rest = (x[:, 2], x[:, 3], x[:, 1])  # y, y_dot, theta_dot: exact, as the paper's
        if k == 0:
            out = ctrl.step(x[:, 0], *rest)
        else:
            X1_plant = x[:, 0] - beta * (y_ref_prev - y_eq)
            theta_now, out, several[k], unsolved[k] = _simultaneous_step(
                ctrl, X1_plant, beta, y_eq, rest, (p.y_min, p.y_max), rec.data["theta"][k - 1])
            x[:, 0] = theta_now
        out = _named(out)
        rec.sample(k, x, out, ctrl)
        u_c, y_ref, tau = out["u_c"], out["y_ref"], out["tau"]
        force = u_c + setup.disturbance
        torque = tau + _push_force(setup, k * p.Ts) * robot["L"]
        dt = (_hold(setup, draws, k) / SUBSTEPS)[:, None]
        y_ref_prev = y_ref
        for _ in range(SUBSTEPS):
            x = rk4(lambda s: plant.cascade(s, force, y_ref, torque), x, dt)  # noqa: B023
        rec.judge(k, x, p, tau, sole)
    result = rec.result(p.Ts, lam, hold_fallen=False)
    result.several_roots, result.unsolved_roots = several, unsolved
    return result


def lags_of(hw: dict[str, np.ndarray]) -> tuple[Lag, Lag, Lag]:
    """The cart's, the ankle's and the IMU filter's lags."""
    return (Lag(hw["cart_lag"]), Lag(hw["ankle_lag"], hw["ankle_rate_max"]), Lag(hw["theta_lag"]))


def hardware_rates(z: np.ndarray, plant: Plant, hw: dict[str, np.ndarray],
                   commands: tuple[np.ndarray, np.ndarray], push: np.ndarray | float,
                   disturbance: float | np.ndarray, lags: tuple[Lag, Lag, Lag],
                   servo: Servo | None = None) -> np.ndarray:
    """d/dt of [theta, theta_dot, y, y_dot, applied force, applied torque, the IMU's lagged
    tilt and rate].
    With a position servo the ankle command is its position, and the torque it aims at
    follows the robot's motion (sim/loop/hardware.py Servo)."""
    u_cmd, ankle_cmd = commands
    cart, ankle, imu = lags
    force = z[:, 4] - coulomb(z[:, 3], hw["cart_coulomb"]) + disturbance
    target = ankle_cmd if servo is None else servo.torque(ankle_cmd, z[:, 0], z[:, 1])
    out = np.empty_like(z)
    plant.coupled(z[:, :4], force, z[:, 5] + push, out=out)
    out[:, 4] = cart.rate(u_cmd, z[:, 4])
    out[:, 5] = ankle.rate(target, z[:, 5])
    out[:, Z_IMU] = imu.rate(z[:, 0], z[:, Z_IMU])
    out[:, Z_IMU_RATE] = imu.rate(z[:, 1], z[:, Z_IMU_RATE])
    return out


def _coupled(setup: Setup, lam: float) -> Result:
    """The real closed loop through the hardware models (sim/loop/hardware.py): the sensor sees
    the IMU-filtered, biased, noisy tilt and the encoder's counts; the commands reach the
    plant delay_steps samples later through the actuators' lags and slew limit."""
    p, n = setup.params, setup.runs
    steps = int(round(setup.duration / p.Ts))
    robot, plant, _, x = _start(setup)
    hardware = setup.hardware or Hardware.of(p)
    hw, servo = hardware.per_run(n), hardware.servo
    draws = _Draws(setup, steps)
    ctrl = _controller(setup)
    bus = ctrl if servo is not None and hasattr(ctrl, "servo_position") else None
    rec = _Recorder(steps, n)
    sole = (robot["M"] + robot["m"]) * robot["g"] * p.half_width
    sigma_theta = np.hypot(hw["theta_noise"], np.deg2rad(setup.noise_theta_deg))
    differenced = (hw["encoder_resolution"] > 0) | (setup.noise_y > 0)
    delay = hw["delay_steps"].astype(int)
    step = hold_stepper(plant, hw, servo) if isinstance(plant, Plant) else None
    commands = np.zeros((steps, 2, n))
    z = hold_state(x, np.zeros((n, 2)))
    imu = ImuReadings(hardware.imu, setup.generated, robot["g"], p.Ts) if hardware.imu else None
    burst = (imu is not None and getattr(ctrl, "filters_imu", False)  # the flight image filters
             and not np.any(sigma_theta > 0))  # (no noise to add after its filter)
    y_prev = quantise(x[:, 2], hw["encoder_resolution"])
    alive = np.ones(n, dtype=bool)
    runs = np.arange(n)
    for k in range(steps):
        y_m = quantise(z[:, 2] + setup.noise_y * draws(k, 1), hw["encoder_resolution"])
        y_dot_m = np.where(differenced, (y_m - y_prev) / p.Ts, z[:, 3])
        y_prev = y_m
        if bus is not None:
            bus.servo_reading(z[:, 0])
        if imu is None:
            theta_m = measured_tilt(z, hw) + sigma_theta * draws(k, 0)
            theta_dot_m = measured_rate(z, hw) + hw["gyro_noise"] * draws.imu(k)[:, 2]
        elif burst:
            out = _named(ctrl.step_imu(imu.counts(z, hw, draws.imu(k), k), y_m, y_dot_m))
            theta_m, theta_dot_m = ctrl.measured()
        else:
            theta_m, theta_dot_m = imu(z, hw, draws.imu(k), k, setup.imu_preroll if k == 0 else 0)
            theta_m = theta_m + sigma_theta * draws(k, 0)
        if not burst:
            out = _named(ctrl.step(theta_m, y_m, y_dot_m, theta_dot_m))
        rec.sample(k, z, out, ctrl, (theta_m, y_m))
        if servo is not None:
            rec.servo_reading(k, servo.reading(z[:, 0]))
        commands[k] = out["u_c"], _ankle_command(servo, bus, z[:, 0], out["tau"])
        since = k - delay
        u_cmd, tau_cmd = np.where(since >= 0, commands[np.maximum(since, 0), :, runs].T, 0.0)
        hold = _hold(setup, draws, k)
        push = _push_force(setup, k * p.Ts)
        if isinstance(plant, MujocoPlant):
            _actuators_at_sample(z, (u_cmd, tau_cmd), hw, hold, servo)
            z_new, peak_tau = advance(plant, z, (u_cmd, tau_cmd), hw, push, setup.disturbance, alive,
                                     hold, servo)
        else:
            z_new, peak_tau = step(z, (u_cmd, tau_cmd), hold, push * robot["L"], setup.disturbance)
        z = np.where(alive[:, None], z_new, z)
        free_foot = isinstance(plant, MujocoPlant) and plant.free_foot
        rec.judge(k, z, p, np.where(alive, peak_tau, 0.0), sole,
                  plant.foot_roll() if free_foot else None)
        alive &= ~rec.fell | ((k + 1) * p.Ts < rec.t_fall + setup.after_fall - 1e-9)
        if not alive.any():
            break
    return rec.result(p.Ts, lam, hold_fallen=setup.after_fall <= 0)


Z_IMU, Z_IMU_RATE = 6, 7  # z's IMU columns: the lagged tilt and the lagged rate


def hold_state(x: np.ndarray, applied: np.ndarray) -> np.ndarray:
    """z from the plant's state (runs, 4) and the applied force and torque (runs, 2), its
    IMU lags at rest on the state."""
    return np.column_stack([x, applied, x[:, 0], x[:, 1]])


def measured_rate(z: np.ndarray, hw: dict[str, np.ndarray]) -> np.ndarray:
    """The white-noise model's rate before its noise: the lagged rate (the raw one where the
    filter has no lag), without bias."""
    return np.where(hw["theta_lag"] > 0, z[:, Z_IMU_RATE], z[:, 1])


def measured_tilt(z: np.ndarray, hw: dict[str, np.ndarray]) -> np.ndarray:
    """The IMU's tilt before its noise: the filtered tilt (the raw one where the filter has no
    lag), plus the bias."""
    return np.where(hw["theta_lag"] > 0, z[:, 6], z[:, 0]) + hw["theta_bias"]


def _ankle_command(servo: Servo | None, bus: object, theta: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """What the ankle is commanded: tau; with a position servo its position, from the
    simulator's driver, or from a controller that drives the servo over its own bus (the
    flight image, sim/board/hil_uart.py: servo_reading gives it the servo's position before the
    step, servo_position is what it then commanded)."""
    if servo is None:
        return tau
    if bus is None:
        return servo.command(theta, tau)
    return np.full_like(theta, bus.servo_position())


def _actuators_at_sample(z: np.ndarray, commands: tuple[np.ndarray, np.ndarray],
                         hw: dict[str, np.ndarray], hold: np.ndarray, servo: Servo | None) -> None:
    """Where an actuator has no lag its command is applied at the sample (in place)."""
    u_cmd, tau_cmd = commands
    z[:, 4] = direct(u_cmd, z[:, 4], hw["cart_lag"], hold)
    if servo is None:
        z[:, 5] = direct(tau_cmd, z[:, 5], hw["ankle_lag"], hold, hw["ankle_rate_max"])


def hold_step(z: np.ndarray, plant: Plant, hw: dict[str, np.ndarray], lags: tuple[Lag, Lag, Lag],
              commands: tuple[np.ndarray, np.ndarray], hold: np.ndarray,
              push: np.ndarray | float = 0.0, disturbance: float | np.ndarray = 0.0,
              servo: Servo | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One controller sample of the derived plant through its hardware, from the state z
    (theta, theta_dot, y, y_dot, applied force, applied torque, the IMU's lagged tilt and
    rate) with the
    commands that reach the actuators at this sample: the new z (z itself is changed at the
    sample where an actuator has no lag) and the peak |applied torque| over the hold. The
    simulator and the identification's replay (sim/ident/identify.py) both step the robot here."""
    _actuators_at_sample(z, commands, hw, hold, servo)
    f = partial(hardware_rates, plant=plant, hw=hw, commands=commands, push=push,
                disturbance=disturbance, lags=lags, servo=servo)
    return _substeps(f, z, hold, substeps(SUBSTEPS, shortest_lag(hw), hold))


HoldStep = Callable[..., tuple[np.ndarray, np.ndarray]]


def hold_stepper(plant: Plant, hw: dict[str, np.ndarray], servo: Servo | None = None) -> HoldStep:
    """step(z, commands, hold, push=0, disturbance=0): hold_step with the plant, the hardware
    and the servo bound, for the runs of `hw`: compiled (sim/loop/hold.py) where a host C
    compiler is found, else (or with BALANCE_HOLD=numpy) hold_step itself."""
    lib = compiled_hold.library()
    if lib is None:
        lags = lags_of(hw)

        def numpy_step(z: np.ndarray, commands: tuple[np.ndarray, np.ndarray], held: np.ndarray,
                       push: np.ndarray | float = 0.0, disturbance: np.ndarray | float = 0.0
                       ) -> tuple[np.ndarray, np.ndarray]:
            return hold_step(z, plant, hw, lags, commands, held, push, disturbance, servo)

        return numpy_step
    n = len(next(iter(hw.values())))
    return compiled_hold.CompiledHold(lib, plant.name, plant.robot, hw, servo, n, SUBSTEPS)


def _substeps(f, z: np.ndarray, hold: np.ndarray, counts: np.ndarray  # noqa: ANN001
              ) -> tuple[np.ndarray, np.ndarray]:
    """counts[i] steps of RK4 over run i's hold; also the peak |applied torque| they pass
    through."""
    dt = (hold / counts)[:, None]
    z_new, peak_tau = z, np.abs(z[:, 5])
    for s in range(int(counts.max())):
        active = s < counts
        z_new = np.where(active[:, None], rk4(f, z_new, dt), z_new)
        peak_tau = np.where(active, np.maximum(peak_tau, np.abs(z_new[:, 5])), peak_tau)
    return z_new, peak_tau


def _push_force(setup: Setup, t: float) -> np.ndarray | float:
    """N: the horizontal push on the body at hip height (the derived plant takes it as the
    torque F*L about the ankle; MuJoCo applies the force at the hip)."""
    if setup.pushes is None:
        return 0.0
    start, length, force = setup.pushes.T
    return np.where((t >= start) & (t < start + length), force, 0.0)


STEADY_WINDOW_S = 1.0  # the steady tilt is the mean of theta over the run's last second


def steady_state(t: np.ndarray, theta: np.ndarray, theta0: float) -> tuple[float, float]:
    """(theta_steady, band): the mean tilt over the last STEADY_WINDOW_S, and the settling
    band around it: 2 % of the initial tilt, or three times the steady-state rms deviation
    where sensor noise keeps theta moving more than that."""
    last = t >= t[-1] - STEADY_WINDOW_S + 1e-9
    steady = float(np.mean(theta[last]))
    rms = float(np.sqrt(np.mean((theta[last] - steady) ** 2)))
    return steady, max(0.02 * abs(theta0), 3.0 * rms)


def settling_time(t: np.ndarray, theta: np.ndarray, band: float, steady: float = 0.0) -> float | None:
    """Last time |theta - steady| is outside the band, or None if it is outside at the end."""
    outside = np.abs(theta - steady) > band
    if outside[-1]:
        return None
    idx = np.flatnonzero(outside)
    return 0.0 if idx.size == 0 else float(t[idx[-1] + 1])


EFFORT_FROM = 0.5  # the steady state for actuator effort: the run's second half (as the noise study)
ACTUATORS = {"u_c": "N", "tau": "N m"}
SIGN_BAND = {"u_c": 0.01, "tau": 0.01}  # N, N m: the hysteresis of the counted sign changes


def effort(result: Result, run: int = 0) -> dict[str, object] | None:
    """Each actuator's command over the steady state (the run's second half): rms, mean,
    peak |.|, sign changes per second and the rms of its rate of change. None for a run
    that fell (its records stop at the fall)."""
    if result.fell[run]:
        return None
    Ts = float(result.t[1] - result.t[0])
    start = int(len(result.t) * EFFORT_FROM)
    window = (len(result.t) - start) * Ts
    out: dict[str, object] = {"window_s": [float(result.t[start]), float(result.t[-1] + Ts)]}
    for name, unit in ACTUATORS.items():
        x = getattr(result, name)[start:, run]
        sign = np.sign(x)
        out[name] = {"unit": unit, "rms": float(np.sqrt(np.mean(x**2))), "mean": float(np.mean(x)),
                     "peak": float(np.max(np.abs(x))),
                     "sign_changes_per_s": float(np.sum(sign[1:] * sign[:-1] < 0) / window),
                     "sign_changes_beyond_band_per_s": sign_changes(x, SIGN_BAND[name]) / window,
                     "sign_band": SIGN_BAND[name],
                     "rate_rms": float(np.sqrt(np.mean((np.diff(x) / Ts) ** 2)))}
    return out


def sign_changes(x: np.ndarray, band: float) -> int:
    """Sign changes counted with hysteresis: the sign flips only once x is beyond -band or
    +band; the wandering inside the band does not count."""
    side = np.where(x > band, 1, np.where(x < -band, -1, 0))
    held = side[side != 0]
    return int(np.sum(held[1:] != held[:-1]))


def verdict(s: dict[str, object], duration: float, theta0_deg: float) -> str:
    """One line: stands or falls, when and why, with units (a summary's)."""
    if s["fell"]:
        return (f"FALLS at {s['t_fall']:g} s of {duration:g} s from {theta0_deg:g} degrees: "
                f"{FALL_WHY[s['fall_reason']]}")
    settled = ("" if s["settling_time"] is None else
               f", settled in {s['settling_time']:.3g} s to {np.rad2deg(s['theta_steady']):.3g} degrees")
    return (f"STANDS for {duration:g} s from {theta0_deg:g} degrees{settled}; |theta| at most "
            f"{np.rad2deg(s['max_abs_theta']):.3g} degrees, |u_c| {s['max_abs_u']:.3g} N, "
            f"|tau| {s['max_abs_tau']:.3g} N m")


def summary(result: Result, run: int = 0, theta0_deg: float = 2.0) -> dict[str, object]:
    theta = result.theta[:, run]
    steady, band = steady_state(result.t, theta, np.deg2rad(theta0_deg or 2.0))
    end = len(result.t)
    if result.fell[run] and not np.isnan(result.t_fall[run]):
        end = max(1, int(round(result.t_fall[run] / (result.t[1] - result.t[0]))))
    sl = slice(0, end)
    t_fall = None if np.isnan(result.t_fall[run]) else float(result.t_fall[run])
    return {
        "fell": bool(result.fell[run]), "t_fall": t_fall, "fall_reason": result.fall_reason[run],
        "settling_time": None if result.fell[run] else settling_time(result.t, theta, band, steady),
        "settling_band_rad": None if result.fell[run] else float(band),
        "theta_steady": None if result.fell[run] else steady,
        "max_abs_theta": float(np.max(np.abs(theta[sl]))), "theta_final": float(theta[sl][-1]),
        "X1_final": float(result.X1[sl, run][-1]),
        "y_range": [float(result.y[sl, run].min()), float(result.y[sl, run].max())],
        "max_abs_u": float(np.max(np.abs(result.u_c[sl, run]))),
        "max_abs_gain": float(np.max(np.abs(result.gains[sl, run]))),
        "max_abs_tau": float(np.max(np.abs(result.tau[sl, run]))),
        "final_gains": [float(g) for g in result.gains[sl, run][-1]],
        "effort": effort(result, run),
        **_roots(result, run),
    }


def _roots(result: Result, run: int) -> dict[str, object]:
    """The cascade's samples where Eq. 12 had more than one root (the continuous one taken),
    and those where no candidate solved it (the smallest residual taken)."""
    if result.several_roots is None:
        return {}

    def samples(flags: np.ndarray) -> dict[str, object]:
        at = result.t[np.flatnonzero(flags[:, run])]
        return {"samples": int(at.size), "first_t": [round(float(t), 9) for t in at[:5]]}

    return {"several_roots": samples(result.several_roots),
            "unsolved_roots": samples(result.unsolved_roots)}


def series(result: Result, run: int = 0) -> dict[str, list[float]]:
    return {name: getattr(result, name)[:, run].tolist() if name != "t" else result.t.tolist()
            for name in ("t", "theta", "X1", "y", "y_ref", "u_c", "v", "tau")}
