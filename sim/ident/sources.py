"""Identification logs the fit's code did not make (issue 36 section 1).

`balance identify` replays a log through the simulator's own hold step (sim/loop/simulate.py),
so a log of that simulator is fitted by the equations that made it. A robot's log never is.
Each source here makes the log of the experiment plan on a robot the fit's model does not
describe exactly:

- "simulator": the fit's own simulator (the first coverage record's logs), for comparison;
- "mujoco-pinned", "mujoco-free": MuJoCo's rigid-body dynamics (sim/loop/mujoco_plant.py),
  the foot pinned as the derivation assumes, or free on a floor (it rocks on its sole);
- "inertia": the derived plant with a body inertia I_c the fit holds at the file's 0;
- "cart-drive", "ankle-dead-band", "hidden-robot": the independent robot below.
With a position-servo file (the wCK preset) the independent robot has a servo of its own
(PositionServo); it is not a source of the registry, whose logs are scenario 1's.

The independent robot is a plant of its own: sympy.physics.mechanics' Kane's method on the
geometry of Fig. 2 (not derive/lagrange.py's Euler-Lagrange), integrated here by its own
fixed-step RK4, with actuators the fit does not model (a second-order cart drive, a dead band
on the ankle's torque), an accelerometer whose specific force comes from the body's own
kinematics through a DLPF that filters the readings themselves, and the MPU-6000's noise and
counts. The board's generated tilt filter and controller close the loop, as on the robot:
those are the board's parts, not the model's."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import cache

import numpy as np

from codegen.outputs import Generated
from derive.errors import UserError
from derive.imu import Imu, counts
from derive.safety import FALL_THETA_RAD
from sim.ident.experiment import ExcitedController, Plan, plan_ticks, run, tau_bound
from sim.ident.identify import UNKNOWNS
from sim.ident.log import NAMES, SERVO, log_of
from sim.loop.hardware import CART_STICTION_SPEED, Hardware, quantise
from sim.loop.plant import ROBOT_KEYS
from sim.loop.simulate import Setup

SUBSTEPS = 10  # RK4 steps per sample of the independent robot


@cache
def kane_equations() -> tuple[object, object, tuple[object, ...]]:
    """The independent plant's mass matrix and forcing (sympy) and their symbols
    (theta, y, theta_dot, y_dot, u_c, tau, m, M, y_m, b, L, g, I_c, h): Kane's method on
    the leg as a frame B turned by -theta about N.z, B at L along it, the body at C = B - y_m
    B.x with its inertia I_c, the cart at A = B + h B.y + y B.x. The cart's drive force and
    viscous friction act between the cart and the rail point under it, the ankle's torque
    between the foot (N) and the leg. tests/derive/test_convention.py linearises it."""
    import sympy as sp
    from sympy.physics import mechanics as me

    theta, y = me.dynamicsymbols("theta y")
    w, v = me.dynamicsymbols("w v")
    u_c, tau, m, M, y_m, b, L, g, I_c, h = sp.symbols("u_c tau m M y_m b L g I_c h")
    N = me.ReferenceFrame("N")
    B = N.orientnew("B", "Axis", [-theta, N.z])
    B.set_ang_vel(N, -w * N.z)
    D = me.Point("D")
    D.set_vel(N, 0)
    hip = D.locatenew("B", L * B.y)
    hip.v2pt_theory(D, N, B)
    body = hip.locatenew("C", -y_m * B.x)
    body.v2pt_theory(D, N, B)
    rail = hip.locatenew("R", h * B.y + y * B.x)
    rail.v2pt_theory(D, N, B)
    cart = hip.locatenew("A", h * B.y + y * B.x)
    cart.set_vel(N, rail.vel(N) + v * B.x)
    leg = me.RigidBody("leg", body, B, m, (me.inertia(B, 0, 0, I_c), body))
    carriage = me.Particle("cart", cart, M)
    drive = (u_c - b * v) * B.x
    loads = [(body, -m * g * N.y), (cart, -M * g * N.y), (cart, drive), (rail, -drive),
             (B, -tau * N.z)]
    kane = me.KanesMethod(N, q_ind=[theta, y], u_ind=[w, v],
                          kd_eqs=[theta.diff() - w, y.diff() - v])
    kane.kanes_equations([leg, carriage], loads)
    plain = dict(zip((theta, y, w, v), sp.symbols("q_theta q_y q_w q_v"), strict=True))
    args = (*plain.values(), u_c, tau, m, M, y_m, b, L, g, I_c, h)
    return kane.mass_matrix.subs(plain), kane.forcing.subs(plain), args


@cache
def kane_model() -> Callable[..., tuple[np.ndarray, np.ndarray]]:
    """kane_equations' (mass, forcing) as numpy functions of its symbols (once: the robot
    calls them at every RK4 stage)."""
    import sympy as sp

    mass, forcing, args = kane_equations()
    f_mass = sp.lambdify(args, mass, "numpy")
    f_forcing = sp.lambdify(args, forcing, "numpy")

    def both(*values: float) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(f_mass(*values), dtype=float), np.asarray(f_forcing(*values), dtype=float).ravel()

    return both


@dataclass(frozen=True)
class PositionServo:
    """The independent robot's position servo and its driver, written here afresh: the servo
    reports its position in whole counts, its reply to a command arriving for the next tick
    (so the driver commands from the position one sample old, as the board's does); the
    driver offsets that by tau / driver_k, within the stall torque, in whole counts; the servo
    pushes stiffness (q_cmd - theta) - damping theta_dot, within a stall torque that falls
    linearly to zero at the no-load speed, through the ankle's lag."""

    stiffness: float
    damping: float
    resolution: float
    stall_torque: float
    no_load_speed: float
    driver_k: float

    def reading(self, theta: float) -> float:
        return round(theta / self.resolution) * self.resolution

    def command(self, reading: float, tau: float) -> float:
        wanted = min(max(tau, -self.stall_torque), self.stall_torque)
        return round((reading + wanted / self.driver_k) / self.resolution) * self.resolution

    def torque(self, q_cmd: float, theta: float, theta_dot: float) -> float:
        limit = self.stall_torque * min(max(1.0 - abs(theta_dot) / self.no_load_speed, 0.0), 1.0)
        return min(max(self.stiffness * (q_cmd - theta) - self.damping * theta_dot, -limit), limit)


@dataclass(frozen=True)
class Robot:
    """The independent robot: its mechanics (the file's robot keys), its actuators and its
    MPU-6000. cart_drive: (Hz, damping) of a second-order drive from command to force, or
    None for a first-order lag of cart_lag; ankle_dead_band: N m of commanded torque that
    moves nothing; cart_coulomb: N, a friction cart_coulomb tanh(y_dot / stiction_speed)
    (the fit's shape by default);
    theta_bias: rad, the IMU mount's misalignment."""

    m: float
    M: float
    y_m: float
    b: float
    L: float
    g: float
    I_c: float
    h: float
    delay_steps: int
    cart_lag: float
    ankle_lag: float
    cart_coulomb: float
    theta_bias: float
    imu: Imu
    cart_drive: tuple[float, float] | None = None
    ankle_dead_band: float = 0.0
    stiction_speed: float = CART_STICTION_SPEED
    servo: PositionServo | None = None  # the ankle's command is then the servo's position

    def accelerations(self, x: np.ndarray, force: float, torque: float) -> np.ndarray:
        mass, forcing = kane_model()(x[0], x[2], x[1], x[3], force, torque, self.m, self.M,
                                     self.y_m, self.b, self.L, self.g, self.I_c, self.h)
        (a, b), (c, d) = mass
        det = a * d - b * c
        return np.array([d * forcing[0] - b * forcing[1], a * forcing[1] - c * forcing[0]]) / det

    def sensed(self, theta: float, theta_dot: float, theta_dd: float) -> np.ndarray:
        """Specific force at the mount point (r up the leg, d across it toward the cart) along
        the IMU's Y (away from the cart) and Z (up the leg), and the body's rate: from
        p = r z2 + d y2, p_dd = theta_dd (r y2 - d z2) - theta_dot^2 (r z2 + d y2), f = p_dd + g."""
        r, d, g = self.imu.mount_height, self.imu.lateral_offset, self.g
        return np.array([g * np.sin(theta) - r * theta_dd + d * theta_dot ** 2,
                         g * np.cos(theta) - d * theta_dd - r * theta_dot ** 2, theta_dot])

    def rates(self, s: np.ndarray, u_cmd: float, tau_cmd: float) -> np.ndarray:
        """s: theta, theta_dot, y, y_dot, the drive's force and its rate, the ankle's torque,
        and the DLPF's outputs (f_y, f_z, gyro)."""
        friction = self.cart_coulomb * np.tanh(s[3] / self.stiction_speed)
        theta_dd, y_dd = self.accelerations(s[:4], s[4] - friction, s[6])
        if self.cart_drive is not None:
            wn, zeta = 2 * np.pi * self.cart_drive[0], self.cart_drive[1]
            force_rates = (s[5], wn * wn * (u_cmd - s[4]) - 2 * zeta * wn * s[5])
        else:
            force_rates = (_lagged(u_cmd, s[4], self.cart_lag), 0.0)
        target = self.ankle(tau_cmd) if self.servo is None else self.servo.torque(tau_cmd, s[0], s[1])
        torque_rate = _lagged(target, s[6], self.ankle_lag)
        dlpf = (self.sensed(s[0], s[1], theta_dd) - s[7:10]) / self.imu.lag
        return np.r_[s[1], theta_dd, s[3], y_dd, force_rates, torque_rate, dlpf]

    def ankle(self, tau_cmd: float) -> float:
        """The torque the ankle's servo goes to: the command less its dead band."""
        return float(np.sign(tau_cmd) * max(abs(tau_cmd) - self.ankle_dead_band, 0.0))

    def hold(self, s: np.ndarray, u_cmd: float, tau_cmd: float) -> np.ndarray:
        """An actuator without a lag takes its command at the sample."""
        s = s.copy()
        if self.cart_drive is None and self.cart_lag <= 0:
            s[4] = u_cmd
        if self.ankle_lag <= 0:
            s[6] = self.ankle(tau_cmd)
        return s

    def at_rest(self, theta0: float) -> np.ndarray:
        """At rest at tilt theta0 with the cart at Eq. 7's y, the actuators idle."""
        s = np.zeros(10)
        s[0], s[2] = theta0, self.m * self.y_m / self.M
        s[7:10] = self.sensed(theta0, 0.0, self.accelerations(s[:4], 0.0, 0.0)[0])
        return s


def _lagged(command: float, applied: float, lag: float) -> float:
    return (command - applied) / lag if lag > 0 else 0.0


def _rk4(robot: Robot, s: np.ndarray, u_cmd: float, tau_cmd: float, dt: float) -> np.ndarray:
    s = robot.hold(s, u_cmd, tau_cmd)
    for _ in range(SUBSTEPS):
        k1 = robot.rates(s, u_cmd, tau_cmd)
        k2 = robot.rates(s + dt / 2 * k1, u_cmd, tau_cmd)
        k3 = robot.rates(s + dt / 2 * k2, u_cmd, tau_cmd)
        k4 = robot.rates(s + dt * k3, u_cmd, tau_cmd)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s


def _readings(robot: Robot, s: np.ndarray, k: int, Ts: float, noise: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The MPU-6000's counts at sample k: the DLPF's outputs turned by the mount's
    misalignment, with the biases, the gyro's drift and the noise."""
    imu = robot.imu
    c, si = np.cos(robot.theta_bias), np.sin(robot.theta_bias)
    f_y, f_z, gyro = s[7:10]
    values = (c * f_y + si * f_z + imu.accel_bias + imu.accel_sigma * noise[0],
              c * f_z - si * f_y + imu.accel_sigma * noise[1],
              gyro + imu.gyro_bias + imu.gyro_bias_drift * k * Ts + imu.gyro_sigma * noise[2])
    return tuple(counts(np.array([v]), lsb) for v, lsb in
                 zip(values, (imu.accel_lsb, imu.accel_lsb, imu.gyro_lsb), strict=True))


def closed_loop(setup: Setup, plan: Plan, robot: Robot, seed: int) -> dict[str, np.ndarray]:
    """The plan's log on the independent robot: the board's filter and the generated
    controller with the plan's excitation, the commands `delay_steps` samples late; the log
    ends at a fall (|theta| past FALL_THETA, or the cart off its rail)."""
    p, Ts = setup.params, setup.params.Ts
    steps = int(round(plan.duration / Ts))
    generated = Generated(setup.generated)
    ctrl = ExcitedController(setup.generated, plan, p.F_max, tau_bound(setup), (p.y_min, p.y_max))
    imu_filter = generated.imu_module()
    state = imu_filter.init(1)
    rng = np.random.default_rng([seed, 36])
    s = robot.at_rest(np.deg2rad(plan.theta0_deg))
    y_prev = _encoder(s[2], p)
    sent = np.zeros((steps, 2))
    servo = robot.servo
    log = {name: np.zeros(steps) for name in (*NAMES, *((SERVO,) if servo else ()))}
    reading = servo.reading(s[0]) if servo else 0.0
    idle = (0.0, reading)  # before its first command a servo holds where it stands
    for k in range(steps):
        theta_m, theta_dot_m = imu_filter.step(state, *_readings(robot, s, k, Ts, rng.standard_normal(3)))
        y_m = _encoder(s[2], p)
        out = dict(zip(ctrl.names, ctrl.step(np.asarray(theta_m, dtype=float), np.array([y_m]),
                                             np.array([(y_m - y_prev) / Ts]),
                                             np.asarray(theta_dot_m, dtype=float)), strict=True))
        y_prev = y_m
        sent[k] = float(np.ravel(out["u_c"])[0]), float(np.ravel(out["tau"])[0])
        log["t"][k], log["theta"][k], log["y"][k] = k * Ts, float(np.ravel(theta_m)[0]), y_m
        log["u_c"][k], log["tau"][k] = sent[k]
        if servo:
            log[SERVO][k] = reading
            sent[k, 1] = servo.command(reading, sent[k, 1])
            reading = servo.reading(s[0])  # its reply: where it stands as this command goes
        acting = sent[k - robot.delay_steps] if k >= robot.delay_steps else idle
        s = _rk4(robot, s, *acting, Ts / SUBSTEPS)
        if abs(s[0]) >= FALL_THETA_RAD or not p.y_min < s[2] < p.y_max or not np.isfinite(s).all():
            return {name: column[:k + 1] for name, column in log.items()}
    return log


def _encoder(y: float, p: object) -> float:
    return float(quantise(np.asarray(y), np.asarray(p.encoder_resolution)))


def robot_of(setup: Setup, truth: dict[str, float], **actuators: object) -> Robot:
    """The independent robot with `truth`'s values (the file's where it has none)."""
    p, hw = setup.params, Hardware.of(setup.params)
    if hw.imu is None:
        raise UserError(f"{p.path}: the independent robot reads an MPU-6000 ([imu] model = "
                        "\"mpu6000\"), not the white-noise tilt")
    value = {k: float(truth.get(k, getattr(p, k))) for k in ("m", "M", "y_m", "b", "L", "g", "I_c", "h")}
    value |= {k: float(truth.get(k, getattr(hw, k)))
              for k in ("cart_lag", "ankle_lag", "cart_coulomb", "theta_bias")}
    servo = None
    if hw.servo is not None:  # the file's position servo, the truth's stiffness and damping
        servo = PositionServo(*(float(truth.get(k, getattr(p, k))) for k in ("servo_stiffness",
                                                                               "servo_damping")),
                              p.servo_resolution, p.servo_stall_torque, p.servo_no_load_speed,
                              p.servo_stiffness)
    return Robot(**value, delay_steps=int(truth.get("delay_steps", p.delay_steps)), imu=hw.imu,
                 servo=servo, **actuators)


def on_robot(setup: Setup, truth: dict[str, float], seed: int) -> Setup:
    """`setup` with the robot and hardware of `truth`, and noise stream `seed`."""
    robot = {k: v for k, v in truth.items() if UNKNOWNS.get(k) and UNKNOWNS[k].table == "robot"}
    hardware = {k: v for k, v in truth.items() if k not in robot}
    return replace(setup, robot=robot, hardware=Hardware.of(setup.params).with_values(**hardware),
                   seed=seed)


@dataclass(frozen=True)
class Source:
    """A kind of robot a log comes from: `make(setup, plan, truth, seed)` gives the plan's log
    and whether the run failed (a fall, or the excitation stopped); `judged` are the keys
    whose truth it defines (a first-order cart lag has none on a second-order drive, whose
    slow start a first-order model takes for one more sample of delay)."""

    name: str
    what: str
    make: Callable[[Setup, Plan, dict[str, float], int], tuple[dict[str, np.ndarray], bool]]
    judged: tuple[str, ...]
    truth: dict[str, float] = field(default_factory=dict)  # values the source sets (I_c)
    plan: Callable[[Plan], Plan] | None = None              # its own excitation
    delay_judged: bool = True  # False: the robot's lag is no first-order one after a delay

    def log(self, setup: Setup, plan: Plan, truth: dict[str, float], seed: int
            ) -> tuple[dict[str, np.ndarray], bool, dict[str, float]]:
        """The log, whether the run failed, and the truth it came from."""
        truth = truth | self.truth
        log, failed = self.make(setup, self.plan(plan) if self.plan else plan, truth, seed)
        return log, failed, truth


def _simulated(**changes: object) -> Callable[..., tuple[dict[str, np.ndarray], bool]]:
    def make(setup: Setup, plan: Plan, truth: dict[str, float], seed: int
             ) -> tuple[dict[str, np.ndarray], bool]:
        robot = on_robot(setup, {k: v for k, v in truth.items() if k not in ROBOT_EXTRA}, seed)
        robot = replace(robot, robot=robot.robot | {k: v for k, v in truth.items() if k in ROBOT_EXTRA},
                        **changes)
        result = run(robot, plan)
        return log_of(result), bool(result.fell[0] or result.excitation_stopped_at is not None)
    return make


def _independent(**actuators: object) -> Callable[..., tuple[dict[str, np.ndarray], bool]]:
    def make(setup: Setup, plan: Plan, truth: dict[str, float], seed: int
             ) -> tuple[dict[str, np.ndarray], bool]:
        log = closed_loop(setup, plan, robot_of(setup, truth, **actuators), seed)
        return log, len(log["t"]) < plan_ticks(plan)
    return make


ROBOT_EXTRA = tuple(k for k in ROBOT_KEYS if k in ("I_c", "h"))  # robot keys the fit holds
ALL = ("m", "M", "y_m", "b", "cart_coulomb", "theta_bias", "cart_lag", "ankle_lag")
INERTIA = 0.01           # kg m^2: the body inertia of the "inertia" source
CART_DRIVE = (11.0, 0.7)  # Hz, damping: "cart-drive", the group delay 2 zeta / omega_n of
                          # the file's 20 ms lag
SHARP = 2e-4             # m/s: "sharp-friction"'s stiction speed, 25 times the fit's
DEAD_BAND = 0.03         # N m of the ankle's command that moves nothing ("ankle-dead-band")

SOURCES = {s.name: s for s in (
    Source("simulator", "the fit's own simulator (the first coverage record's logs)",
           _simulated(), ALL),
    Source("mujoco-pinned", "MuJoCo's rigid bodies, the foot pinned as derived",
           _simulated(plant="mujoco", foot="pinned"), ALL),
    Source("mujoco-free", "MuJoCo's rigid bodies, the foot free on a floor (it rocks on its sole)",
           _simulated(plant="mujoco", foot="free"), ALL),
    Source("inertia", f"the derived plant with a body inertia I_c = {INERTIA} kg m^2 (the fit "
           "holds the file's 0)", _simulated(), ALL, {"I_c": INERTIA}),
    Source("cart-drive", "the independent robot (Kane's method) with a second-order cart drive "
           f"({CART_DRIVE[0]:g} Hz, damping {CART_DRIVE[1]:g}): no cart_lag to find",
           _independent(cart_drive=CART_DRIVE), tuple(k for k in ALL if k != "cart_lag"),
           delay_judged=False),
    Source("ankle-dead-band", f"the independent robot with a {DEAD_BAND} N m dead band on the "
           "ankle's command", _independent(ankle_dead_band=DEAD_BAND), ALL),
    Source("sharp-friction", f"the independent robot with a Coulomb friction that turns within "
           f"{SHARP * 1e3:g} mm/s (the fit's within {CART_STICTION_SPEED * 1e3:g})",
           _independent(stiction_speed=SHARP), ALL),
    Source("hidden-robot", "issue 36's hidden robot: the independent robot without actuator lags "
           "or Coulomb friction, one sample of delay, and a +-1 N PRBS on the cart alone",
           _independent(), ("m", "M", "y_m", "b", "cart_coulomb", "theta_bias"),
           {"cart_lag": 0.0, "ankle_lag": 0.0, "cart_coulomb": 0.0, "delay_steps": 1},
           lambda plan: replace(plan, u_c=replace(plan.u_c, amplitude=1.0), tau=None)),
)}
