"""The robot's hardware in the simulated loop: what stands between the controller and the
plant on a real board. Every value may be one number or one per run (numpy arrays), so a
margin search tries many values in one vectorised batch.

- delay_steps: whole samples between measuring and acting (a command computed at sample k
  is applied from sample k + delay_steps; zero before the first command arrives);
- cart_lag, ankle_lag: s, first-order lag from command to applied force or torque;
- cart_coulomb: N, Coulomb friction on the cart, smoothed over CART_STICTION_SPEED;
- ankle_rate_max: N m/s, the servo's torque slew limit;
- theta_noise, theta_bias: rad, white noise (1 sigma per sample) and a constant offset;
- theta_lag: s, the IMU filter's time constant;
- encoder_resolution: m per count; y is quantised and y_dot is differenced from it.

The tilt reaches the controller through one of the IMU models of derive/imu.py ([imu]
model): "mpu6000" (`imu`: the accelerometer's specific force and the gyro's rate at the
mount point, each with its noise, bias and counts, through the DLPF, then the board's
generated complementary filter; theta_lag is then the DLPF, theta_noise is unused and
theta_bias is the mount's misalignment, 0 from the file since [imu] accel_bias stands for the
levelled mount's residual) or "white_tilt" (`imu` None: the filtered tilt plus theta_bias and white
theta_noise, and the lagged rate plus the [imu] gyro's white noise, `gyro_noise`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from derive.discrete import imu_of
from derive.imu import Imu
from derive.params import SCHEMA, SERVO_KEYS, Params

KEYS = tuple(k for k in SCHEMA["hardware"] if k not in (*SERVO_KEYS, "preset", "ankle_interface"))
UNITS = {"delay_steps": "samples", "cart_lag": "s", "ankle_lag": "s", "cart_coulomb": "N",
         "ankle_rate_max": "N m/s", "theta_noise": "rad", "theta_bias": "rad", "theta_lag": "s",
         "encoder_resolution": "m per count"}
# Why each default (derive/params.py SCHEMA["hardware"]) is typical of a small servo-driven
# humanoid such as the UXA-90; `balance report` writes this table into docs/guide.md and
# docs/results.md.
REASONS = {
    "delay_steps": "one sample: the sensors are read at a tick and the command reaches the "
                   "drivers at the next tick (bus servos and a 100 Hz loop)",
    "cart_lag": "20 ms: DC motor current loop, driver PWM filter and belt compliance",
    "ankle_lag": "20 ms: the torque response of a hobby-class bus servo",
    "cart_coulomb": "0.5 N: static friction of a small linear rail and belt carrying 2 kg",
    "ankle_rate_max": "50 N m/s: such a servo reaches its ~3 N m stall torque in ~60 ms",
    "theta_noise": "1 mrad (0.06 degree) rms: a MEMS IMU's fused tilt at 100 Hz",
    "theta_bias": "5 mrad (0.3 degree): IMU mounting and gyro-bias residual after calibration",
    "theta_lag": "5 ms: the IMU's digital low-pass filter (about 30 Hz)",
    "encoder_resolution": "0.05 mm per count: a 500-line quadrature encoder (2000 counts per "
                          "turn) on a 32 mm belt pulley",
}
CART_STICTION_SPEED = 5e-3  # m/s, width of the smoothed sign(y_dot) of the Coulomb force
LAG_KEYS = ("cart_lag", "ankle_lag", "theta_lag")
SUBSTEP_LAG = 1.25   # an RK4 step spans at most this many of the shortest lag it integrates
MAX_SUBSTEPS = 64


def shortest_lag(hw: dict[str, np.ndarray]) -> np.ndarray:
    """s, per run: its shortest non-zero lag (inf: none)."""
    lags = np.stack(np.broadcast_arrays(*(np.asarray(hw[k], dtype=float) for k in LAG_KEYS)))
    return np.where(lags > 0, lags, np.inf).min(axis=0)


def substeps(least: int, shortest: np.ndarray, hold: np.ndarray) -> np.ndarray:
    """RK4 steps over each run's hold: `least`, or as many as keep each step within
    SUBSTEP_LAG of the run's shortest lag, at most MAX_SUBSTEPS; a run's own numbers alone
    decide, so it integrates the same whatever shares its batch. RK4 misstates a lag short
    against its step: at 2 steps per 10 ms a 2 ms lag decays as one of 11.6 ms would, and
    one below 1.8 ms diverges."""
    wanted = np.ceil(np.asarray(hold, dtype=float) / (SUBSTEP_LAG * shortest) - 1e-9)
    return np.clip(np.maximum(wanted, least), least, MAX_SUBSTEPS).astype(np.uint32)


@dataclass(frozen=True)
class Servo:
    """A position servo at the ankle ([hardware] ankle_interface = "position").

    Its driver turns the controller's torque into a position command through the servo's
    stiffness, from the servo's own position reading (both in whole counts):
    q_cmd = q_read + tau/k. The servo then applies k (q_cmd - q) - d q_dot, within its stall
    torque derated linearly with speed to zero at the no-load speed, reached through the
    ankle_lag (the servo's torque response) and its slew limit. Foot flat: q = theta.

    The servo's own keys may be per run (a robot drawn, a fit's variants); the driver's k is
    the file's, a constant of the generated code, whatever servo the robot has."""

    stiffness: float | np.ndarray
    damping: float | np.ndarray
    resolution: float
    stall_torque: float | np.ndarray
    no_load_speed: float | np.ndarray
    bus_time: float
    driver_stiffness: float = 0.0  # N m/rad the driver divides by; 0: stiffness

    @classmethod
    def of(cls, p: Params) -> Servo | None:
        if p.ankle_interface != "position":
            return None
        return cls(*(float(getattr(p, k)) for k in SERVO_KEYS))

    def with_values(self, **changes: object) -> Servo:
        """This servo with other values of its keys (SERVO_KEYS, prefix and all), its
        driver unchanged."""
        values = {k.removeprefix("servo_"): v for k, v in changes.items()}
        return replace(self, **values, driver_stiffness=self.driver_k)

    @property
    def driver_k(self) -> float:
        return self.driver_stiffness or float(self.stiffness)

    def reading(self, theta: np.ndarray) -> np.ndarray:
        """The position the servo reports (rad, whole counts)."""
        return quantise(theta, np.asarray(self.resolution))

    def command(self, theta: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """The position command (rad, whole counts) for the wanted torque."""
        return self.command_from(self.reading(theta), tau)

    def command_from(self, reading: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """The driver's position command from the servo's reported position (a log's
        servo_position): the reading moved by tau / k, in whole counts."""
        return quantise(reading + tau / self.driver_k, np.asarray(self.resolution))

    def torque(self, q_cmd: np.ndarray, theta: np.ndarray, theta_dot: np.ndarray) -> np.ndarray:
        available = self.stall_torque * np.clip(1.0 - np.abs(theta_dot) / self.no_load_speed, 0.0, 1.0)
        wanted = self.stiffness * (q_cmd - theta) - self.damping * theta_dot
        return np.clip(wanted, -available, available)

    def to_json(self) -> dict[str, object]:
        def plain(x: object) -> object:
            a = np.asarray(x)
            return a.item() if a.ndim == 0 else a.tolist()

        return {k: plain(getattr(self, k.removeprefix("servo_"))) for k in SERVO_KEYS}


@dataclass(frozen=True)
class Hardware:
    delay_steps: int | np.ndarray = 0
    cart_lag: float | np.ndarray = 0.0
    ankle_lag: float | np.ndarray = 0.0
    cart_coulomb: float | np.ndarray = 0.0
    ankle_rate_max: float | np.ndarray = np.inf
    theta_noise: float | np.ndarray = 0.0
    theta_bias: float | np.ndarray = 0.0
    theta_lag: float | np.ndarray = 0.0
    encoder_resolution: float | np.ndarray = 0.0
    servo: Servo | None = None  # None: the ankle takes a torque command
    imu: Imu | None = None      # None: the white-noise tilt (white_tilt)
    gyro_noise: float | np.ndarray = 0.0  # rad/s per sample on the white-noise model's rate

    @classmethod
    def ideal(cls) -> Hardware:
        return cls()

    @classmethod
    def of(cls, p: Params) -> Hardware:
        """The parameter file's [hardware] and [imu] tables (defaults where a key is left out)."""
        values = {k: getattr(p, k) for k in KEYS}
        imu, theta_lag = imu_of(p)
        if imu is None:
            return cls(**values, servo=Servo.of(p), gyro_noise=Imu.of(p.imu(), p.g).gyro_sigma)
        values |= {"theta_lag": theta_lag, "theta_noise": 0.0, "theta_bias": 0.0}
        return cls(**values, servo=Servo.of(p), imu=imu)

    def with_values(self, **changes: object) -> Hardware:
        """This hardware with other values of its keys; a servo key (SERVO_KEYS) changes the
        servo (Servo.with_values)."""
        servo = {k: changes.pop(k) for k in SERVO_KEYS if k in changes}
        if servo and self.servo is None:
            raise ValueError(f"{', '.join(servo)}: this hardware's ankle takes a torque command")
        return replace(self, **changes, **({"servo": self.servo.with_values(**servo)} if servo else {}))

    def per_run(self, n: int) -> dict[str, np.ndarray]:
        return {k: np.broadcast_to(np.asarray(getattr(self, k), dtype=float), (n,))
                for k in (*KEYS, "gyro_noise")}

    def is_ideal(self) -> bool:
        return self.servo is None and self.imu is None and bool(np.all(self.gyro_noise == 0)) and all(
            np.all(np.asarray(getattr(self, f.name)) == f.default) for f in fields(self) if f.name in KEYS)

    def to_json(self) -> dict[str, object]:
        def plain(x: object) -> object:
            a = np.asarray(x)
            return a.item() if a.ndim == 0 else a.tolist()

        out: dict[str, object] = {k: plain(getattr(self, k)) for k in KEYS}
        out |= {"ankle_interface": "position", **self.servo.to_json()} if self.servo else {}
        return out | {"imu": self.imu.__dict__ if self.imu else "white_tilt"}


def quantise(y: np.ndarray, resolution: np.ndarray) -> np.ndarray:
    """The encoder's reading: y rounded to whole counts (unchanged where resolution is 0)."""
    counts = np.round(y / np.where(resolution > 0, resolution, 1.0))
    return np.where(resolution > 0, counts * resolution, y)


class Lag:
    """A first-order actuator or filter lag per run, slew-limited, with what depends on the
    runs alone worked out once (the integrator asks for its rate four times a substep)."""

    def __init__(self, lag: np.ndarray, rate_max: np.ndarray | float = np.inf) -> None:
        self.lagged = np.asarray(lag) > 0
        self.time_constant = np.where(self.lagged, lag, 1.0)
        self.rate_max = rate_max
        self.limited = bool(np.any(np.isfinite(rate_max)))

    def rate(self, command: np.ndarray, applied: np.ndarray) -> np.ndarray:
        """d(applied)/dt; 0 where the lag is 0 (the command is applied at the sample)."""
        rate = np.where(self.lagged, (command - applied) / self.time_constant, 0.0)
        if self.limited:
            rate = np.minimum(np.maximum(rate, -self.rate_max), self.rate_max)
        return rate



def direct(command: np.ndarray, applied: np.ndarray, lag: np.ndarray, hold: np.ndarray,
           rate_max: np.ndarray | float = np.inf) -> np.ndarray:
    """Where there is no lag the command is applied at the sample, within the slew limit."""
    step = np.clip(command - applied, -rate_max * hold, rate_max * hold)
    return np.where(lag > 0, applied, applied + step)


def coulomb(y_dot: np.ndarray, force: np.ndarray) -> np.ndarray:
    return force * np.tanh(y_dot / CART_STICTION_SPEED)
