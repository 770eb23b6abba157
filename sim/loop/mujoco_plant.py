"""An independent physics engine for the simulator: MuJoCo, with an MJCF model written
from the parameter file (sim/loop/mjcf/uxa90.xml.jinja), not from the derivation.

Two feet:
- pinned: the foot is welded to the floor, as the derived plant assumes. MuJoCo's own
  rigid-body dynamics and RK4 then check derive/lagrange.py's equations of motion;
- free: the foot is a box standing on a floor plane with friction (planar: it can slide,
  lift and roll about its edge), and the ankle torque reacts on it. A fall is then the
  foot rolled beyond derive/safety.py's FOOT_ROLL_FALL_DEG, or the tilt or cart criterion;
  the foot may rock onto its edge and come back. The simulator's own rule, the torque at
  the tipping limit, stays as the conservative one (its fall reason is "tipping_onset").

The hardware (sim/loop/hardware.py) is the simulator's own: the same delay, lags, slew limit,
Coulomb friction and sensor models act on MuJoCo's robot. The lags are integrated exactly
over each MuJoCo step with the command held; MuJoCo integrates the mechanics. Over a step
the mechanics take in each actuator lag's mean, the friction at the cart's mid-step speed
(on from its last step's acceleration), and the IMU's lag follows the tilt as a ramp: what
the derived plant's hold integrates continuously. Holding each step's starting values
instead (as before) lagged both actuators by another half step (0.5 ms): identify then
found lags 2 % long, a Coulomb friction 0.7 % low, a body inertia of 0.09 kg m^2 and a
coloured tilt residual in a log of the pinned foot, all of them this engine's, not the
robot's (tests/sim/loop/test_mujoco_plant.py holds the closed loop to the derived plant's).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

from derive.errors import ToolchainMissing
from sim.loop.hardware import Servo, coulomb

FEET = ("free", "pinned")
STEPS_PER_SAMPLE = 10          # MuJoCo steps per controller sample (1 ms at T_s = 10 ms)
SOLE_THICKNESS_M = 0.01        # the sole box under the ankle D (D stays at the origin)
SOLE_HALF_DEPTH_M = 0.06       # along the sagittal axis, which this planar model never loads
FOOT_MASS_KG = 0.05            # the derived plant's foot is massless and fixed
FLOOR_FRICTION = 1.0           # rubber sole on a hard floor
POINT_INERTIA = 1e-10          # kg m^2: MuJoCo needs a positive inertia for a point mass
TEMPLATE = Path(__file__).with_name("mjcf") / "uxa90.xml.jinja"


def _mujoco():  # noqa: ANN202
    try:
        import mujoco
    except ImportError as exc:
        raise ToolchainMissing("--plant mujoco needs the mujoco package: pip install mujoco "
                             "(make setup installs it)") from exc
    return mujoco


def mjcf(robot: dict[str, float], half_width: float, free_foot: bool, timestep: float,
         name: str = "robot") -> str:
    """The MJCF text for one robot (the [robot] keys and the sole's half-width)."""
    import jinja2

    env = jinja2.Environment(undefined=jinja2.StrictUndefined, keep_trailing_newline=True,
                             trim_blocks=True, lstrip_blocks=True)
    template = env.from_string(TEMPLATE.read_text())
    return template.render(
        banner="Written by sim/loop/mujoco_plant.py from the parameter file; do not edit.",
        name=name, timestep=repr(timestep), free_foot=free_foot, g=robot["g"], L=robot["L"],
        m=robot["m"], M=robot["M"], y_m=robot["y_m"], b=robot["b"], h=robot["h"],
        body_inertia=robot["I_c"] + POINT_INERTIA, point_inertia=POINT_INERTIA,
        half_width=half_width, half_depth=SOLE_HALF_DEPTH_M, sole_thickness=SOLE_THICKNESS_M,
        foot_mass=FOOT_MASS_KG, floor_friction=FLOOR_FRICTION)


@cache
def _model(text: str):  # noqa: ANN202
    return _mujoco().MjModel.from_xml_string(text)


def _address(model, name: str) -> tuple[int, int]:  # noqa: ANN001
    """(qpos, qvel) addresses of one joint."""
    joint = model.joint(name).id
    return int(model.jnt_qposadr[joint]), int(model.jnt_dofadr[joint])


@dataclass
class _Run:
    """One robot's MuJoCo model and data, with the (qpos, qvel) addresses of its joints."""

    model: object
    data: object
    ankle: tuple[int, int]
    rail: tuple[int, int]
    roll: tuple[int, int] | None  # the foot's roll, None when pinned
    leg: int          # body id of the leg (the push acts at its hip site)
    hip: int          # site id

    @classmethod
    def of(cls, model, free_foot: bool) -> _Run:  # noqa: ANN001
        return cls(model, _mujoco().MjData(model), _address(model, "ankle"), _address(model, "rail"),
                   _address(model, "foot_roll") if free_foot else None,
                   model.body("leg").id, model.site("hip").id)

    def place(self, theta: float, theta_dot: float, y: float, y_dot: float) -> None:
        (q_a, v_a), (q_r, v_r) = self.ankle, self.rail
        self.data.qpos[q_a], self.data.qvel[v_a] = theta, theta_dot
        self.data.qpos[q_r], self.data.qvel[v_r] = y, y_dot

    def settle(self, theta: float, theta_dot: float, y: float, y_dot: float) -> None:
        """The contact settled under the pose held (ankle and rail at rest), then the pose
        set again: the ankle at theta less the foot's settled roll, the velocities x's."""
        mujoco = _mujoco()
        self.data.ctrl[:] = 0.0
        for _ in range(int(round(SETTLE_S / self.model.opt.timestep))):
            mujoco.mj_step(self.model, self.data)
            self.place(theta - self.foot_roll(), 0.0, y, 0.0)
        self.data.qvel[:] = 0.0
        self.place(theta - self.foot_roll(), theta_dot, y, y_dot)
        self.data.time = 0.0
        mujoco.mj_forward(self.model, self.data)

    def state(self) -> tuple[float, float, float, float]:
        """theta, theta_dot (the leg's angle from the vertical: foot roll + ankle), y, y_dot."""
        q, v = self.data.qpos, self.data.qvel
        (q_a, v_a), (q_r, v_r) = self.ankle, self.rail
        if self.roll is None:
            return float(q[q_a]), float(v[v_a]), float(q[q_r]), float(v[v_r])
        q_f, v_f = self.roll
        return float(q[q_a] + q[q_f]), float(v[v_a] + v[v_f]), float(q[q_r]), float(v[v_r])

    def foot_roll(self) -> float:
        return 0.0 if self.roll is None else float(self.data.qpos[self.roll[0]])


SETTLE_S = 0.5  # s the contact settles under the held pose before a run starts


class MujocoPlant:
    """The robot in MuJoCo, one model per run (a sweep varies the robot per run)."""

    name = "mujoco"

    def __init__(self, robot: dict[str, np.ndarray], half_width: float, Ts: float,
                 free_foot: bool = True) -> None:
        self.free_foot = free_foot
        n = len(np.atleast_1d(robot["m"]))
        self.runs: list[_Run] = []
        for i in range(n):
            values = {k: float(np.broadcast_to(v, (n,))[i]) for k, v in robot.items()}
            model = _model(mjcf(values, half_width, free_foot, Ts / STEPS_PER_SAMPLE))
            self.runs.append(_Run.of(model, free_foot))
        self.rail_acceleration = np.zeros(n)  # m/s^2 over each run's last step

    def start(self, x: np.ndarray) -> None:
        """Place each run at x = (theta, theta_dot, y, y_dot), its foot on a settled contact:
        held at the pose with no command for SETTLE_S, the foot takes the robot's weight on
        the floor first (an unloaded soft contact would take the first command's whole
        torque at once); theta stays the leg's angle from the vertical."""
        mujoco = _mujoco()
        self.rail_acceleration[:] = 0.0
        for run, state in zip(self.runs, x, strict=True):
            mujoco.mj_resetData(run.model, run.data)
            run.place(*state)
            mujoco.mj_forward(run.model, run.data)
            if run.roll is not None:
                run.settle(*state)

    def state(self) -> np.ndarray:
        """(n, 4): theta, theta_dot, y, y_dot of each run."""
        return np.array([run.state() for run in self.runs], dtype=float).reshape(len(self.runs), 4)

    def foot_roll(self) -> np.ndarray:
        return np.array([run.foot_roll() for run in self.runs])

    def energy(self) -> np.ndarray:
        return np.array([float(run.data.energy.sum()) for run in self.runs])

    def step(self, force: np.ndarray, torque: np.ndarray, push: np.ndarray, alive: np.ndarray,
             dt: np.ndarray) -> None:
        """One MuJoCo step of dt (per run) of every live run: the cart force, the ankle
        torque, and a horizontal push (N) on the body at hip height."""
        mujoco = _mujoco()
        for i in np.flatnonzero(alive):
            run = self.runs[i]
            run.model.opt.timestep = dt[i]  # a model may be shared by identical robots
            run.data.ctrl[0], run.data.ctrl[1] = force[i], torque[i]
            run.data.qfrc_applied[:] = 0.0
            if push[i] != 0.0:
                mujoco.mj_applyFT(run.model, run.data, np.array([push[i], 0.0, 0.0]), np.zeros(3),
                                  run.data.site_xpos[run.hip].copy(), run.leg, run.data.qfrc_applied)
            before = float(run.data.qvel[run.rail[1]])
            mujoco.mj_step(run.model, run.data)
            self.rail_acceleration[i] = (float(run.data.qvel[run.rail[1]]) - before) / dt[i]


class FirstOrder:
    """The exact step of a first-order lag over dt with the target held, within the slew
    limit; where the lag is 0 the value is left as it is (the sample applied it). The
    exact-step counterpart of sim/loop/hardware.py Lag (whose rate RK4 integrates): what depends
    on the lag and dt alone is worked out once per sample, not once per step."""

    def __init__(self, lag: np.ndarray, dt: np.ndarray, rate_max: np.ndarray | float = np.inf) -> None:
        self.lagged = lag > 0
        lag = np.where(self.lagged, lag, 1.0)
        self.gain = 1.0 - np.exp(-np.asarray(dt) / lag)
        self.mean_gain = 1.0 - lag / np.asarray(dt) * self.gain  # the step's mean of the response
        self.bound = rate_max * dt

    def step(self, applied: np.ndarray, target: np.ndarray) -> np.ndarray:
        change = np.minimum(np.maximum(self.gain * (target - applied), -self.bound), self.bound)
        return np.where(self.lagged, applied + change, applied)

    def ramp(self, applied: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
        """The exact step (no slew limit) with the target moving linearly from start to end
        over it, as a sampled signal the lag follows between MuJoCo's steps does."""
        moved = applied + self.gain * (start - applied) + self.mean_gain * (end - start)
        return np.where(self.lagged, moved, applied)

    def mean(self, applied: np.ndarray, target: np.ndarray) -> np.ndarray:
        """The value's mean over the step, what the mechanics take in over it: exact within
        the slew limit, and the ramp's mean where the limit holds the change."""
        full = self.gain * (target - applied)
        limited = np.abs(full) > self.bound
        change = np.where(limited, 0.5 * np.clip(full, -self.bound, self.bound),
                          self.mean_gain * (target - applied))
        return np.where(self.lagged, applied + change, applied)


def advance(plant: MujocoPlant, z: np.ndarray, commands: tuple[np.ndarray, np.ndarray],
            hw: dict[str, np.ndarray], push: np.ndarray | float, disturbance: float | np.ndarray,
            alive: np.ndarray, hold: np.ndarray, servo: Servo | None = None
            ) -> tuple[np.ndarray, np.ndarray]:
    """One controller sample, `hold` s long per run, of the robot with its hardware: z as in
    sim/loop/simulate.py (theta, theta_dot, y, y_dot, applied force, applied torque, the IMU's
    lagged tilt and rate). Returns the new z and the peak |applied torque| over the sample."""
    u_cmd, tau_cmd = commands
    z = z.copy()
    peak = np.abs(z[:, 5])
    dt = hold / STEPS_PER_SAMPLE
    cart, ankle = FirstOrder(hw["cart_lag"], dt), FirstOrder(hw["ankle_lag"], dt, hw["ankle_rate_max"])
    imu = FirstOrder(hw["theta_lag"], dt)
    pushed = np.broadcast_to(push, (len(z),))
    for _ in range(STEPS_PER_SAMPLE):
        target = tau_cmd if servo is None else servo.torque(tau_cmd, z[:, 0], z[:, 1])
        middle = z[:, 3] + 0.5 * dt * plant.rail_acceleration  # the cart's speed mid-step
        force = cart.mean(z[:, 4], u_cmd) - coulomb(middle, hw["cart_coulomb"]) + disturbance
        plant.step(force, ankle.mean(z[:, 5], target), pushed, alive, dt)
        z[:, 4] = cart.step(z[:, 4], u_cmd)
        z[:, 5] = ankle.step(z[:, 5], target)
        before = z[:, :2].copy()
        z[:, :4] = np.where(alive[:, None], plant.state(), z[:, :4])
        z[:, 6] = imu.ramp(z[:, 6], before[:, 0], z[:, 0])
        z[:, 7] = imu.ramp(z[:, 7], before[:, 1], z[:, 1])
        peak = np.maximum(peak, np.abs(z[:, 5]))
    return z, peak


OPEN_LOOP_INPUTS = {"u": 1.5, "tau": 0.2}  # N, N m, held: the robot falls through tens of degrees


def open_loop(robot: dict[str, np.ndarray], half_width: float, x0: np.ndarray,
              duration: float = 1.0) -> dict[str, object]:
    """theta every 10 ms from x0 with OPEN_LOOP_INPUTS held and the foot pinned: the derived
    plant (sim/loop/plant.py, RK4 at 0.1 ms) against MuJoCo (its own RK4 at 1 ms)."""
    from sim.loop.plant import Plant, rk4

    derived, x = Plant("derived", robot), x0[None, :].astype(float)
    u, tau = np.array([OPEN_LOOP_INPUTS["u"]]), np.array([OPEN_LOOP_INPUTS["tau"]])
    theta_derived = []
    for k in range(int(round(duration / 1e-4)) + 1):
        if k % 100 == 0:
            theta_derived.append(x[0, 0])
        x = rk4(lambda s: derived.coupled(s, u, tau), x, 1e-4)  # noqa: B023
    engine = MujocoPlant(robot, half_width, 0.01, free_foot=False)
    engine.start(x0[None, :])
    theta_mujoco, alive, dt = [], np.array([True]), np.array([1e-3])
    for k in range(int(round(duration / 1e-3)) + 1):
        if k % 10 == 0:
            theta_mujoco.append(engine.state()[0, 0])
        engine.step(u, tau, np.zeros(1), alive, dt)
    a, b = np.array(theta_derived), np.array(theta_mujoco)
    return {"duration_s": duration, "theta_travel_rad": float(abs(a[-1] - a[0])),
            "max_theta_difference_rad": float(np.abs(a - b).max())}
