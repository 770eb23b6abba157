"""The plant as a sampled controller sees it: the full model's linearisation (A, B) with the
hardware's actuator lags, the IMU's low-pass and the command delay, discretised exactly
over one held sample. Stated once: the linear analysis of sim/study/linear.py and the
gyro-LQG design (derive/lqg.py) both build on it.

`hw` is anything with the attributes of sim/loop/hardware.py Hardware that a linear model
has: delay_steps, cart_lag, ankle_lag, theta_lag, encoder_resolution, servo (stiffness,
damping; None for a torque ankle) and imu (derive/imu.py Imu; None for the white-noise
tilt). `LoopHardware.of(params)` makes one from a parameter file.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from derive.contract import INPUT_NAMES
from derive.imu import Imu


@dataclass(frozen=True)
class LinearServo:
    stiffness: float
    damping: float


@dataclass(frozen=True)
class LoopHardware:
    """The parameter file's hardware as the linear model takes it."""

    delay_steps: int
    cart_lag: float
    ankle_lag: float
    theta_lag: float
    encoder_resolution: float
    servo: LinearServo | None
    imu: Imu | None

    @classmethod
    def of(cls, p: object) -> LoopHardware:
        imu, theta_lag = imu_of(p)
        servo = (LinearServo(p.servo_stiffness, p.servo_damping)
                 if p.ankle_interface == "position" else None)
        return cls(int(p.delay_steps), float(p.cart_lag), float(p.ankle_lag), theta_lag,
                   float(p.encoder_resolution), servo, imu)


def imu_of(p: object) -> tuple[Imu | None, float]:
    """The file's IMU model and the lag of its tilt: the MPU-6000 (its DLPF) or None for
    the white-noise tilt ([hardware] theta_lag)."""
    if p.imu_model == "mpu6000":
        imu = Imu.of(p.imu(), p.g)
        return imu, imu.lag
    return None, float(p.theta_lag)


def filter_blend(imu: Imu, Ts: float) -> float:
    """a of the board's complementary filter (derive/imu.py filter_program)."""
    return imu.filter_time_constant / (imu.filter_time_constant + Ts)


def complementary(tilt: np.ndarray, f_y: np.ndarray, f_z: np.ndarray, rate: np.ndarray, a: float,
                  Ts: float) -> np.ndarray:
    """One sample of the board's filter (derive/imu.py filter_program) in float64 with an
    exact atan2: the tilt from the last one and the gyro, blended with the accelerometer's."""
    return a * (tilt + rate * Ts) + (1.0 - a) * np.arctan2(f_y, f_z)


def filter_step_sigma(imu: Imu, Ts: float) -> float:
    """The rms that one sample of complementary adds to the tilt from the accelerometer's and
    the gyro's white noise."""
    a = filter_blend(imu, Ts)
    return float(np.hypot((1.0 - a) * imu.accel_sigma / imu.g, a * Ts * imu.gyro_sigma))


def zoh(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation through the augmented matrix exponential."""
    from scipy.linalg import expm

    n, k = B.shape
    aug = np.zeros((n + k, n + k))
    aug[:n, :n], aug[:n, n:] = A, B
    E = expm(aug * Ts)
    return E[:n, :n], E[:n, n:]


def sampled_plant(A: np.ndarray, B: np.ndarray, hw: object, Ts: float,
                  accel: tuple[float, float] = (1.0, 0.0)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Phi, Gamma, C_meas): the plant (A, and B's columns u_c and tau) with its lags and IMU
    low-pass over one held sample; inputs (u_c, tau) as applied after the delay. State:
    [theta, theta_dot, y - y_eq, y_dot, the applied force and torque where lagged, the lagged
    tilt and rate where the IMU lags]. Rows of C_meas: the tilt the sensor gives (with the
    MPU-6000: the accelerometer's, accel = its d/d theta and d/d theta_ddot, before the
    board's filter), y, y_dot, and the rate the gyro gives."""
    lags = [("cart_lag", B[:, 0]), ("ankle_lag", B[:, 1])]
    imu_lag = float(hw.theta_lag) > 0
    n = 4 + sum(float(getattr(hw, k)) > 0 for k, _ in lags) + 2 * imu_lag
    Ac, Bc = np.zeros((n, n)), np.zeros((n, 2))
    Ac[:4, :4] = A
    i = 4
    for j, (key, column) in enumerate(lags):
        lag = float(getattr(hw, key))
        if lag > 0:  # applied' = (command - applied)/lag, and the plant sees the applied one
            Ac[:4, i], Ac[i, i], Bc[i, j] = column, -1.0 / lag, 1.0 / lag
            if key == "ankle_lag" and hw.servo is not None:  # aims at k (q_cmd - q) - d q_dot
                Ac[i, 0], Ac[i, 1] = -hw.servo.stiffness / lag, -hw.servo.damping / lag
            i += 1
        else:
            Bc[:4, j] = column
    C = np.zeros((4, n))
    C[1, 2], C[2, 3], C[3, 1] = 1.0, 1.0, 1.0
    if not imu_lag:
        C[0, 0] = 1.0
    else:
        lag = float(hw.theta_lag)
        Ac[i, 0], Ac[i, i] = 1.0 / lag, -1.0 / lag
        Ac[i + 1, 1], Ac[i + 1, i + 1] = 1.0 / lag, -1.0 / lag
        C[3, :] = 0.0
        C[3, i + 1] = 1.0
        d_theta, d_theta_ddot = accel if hw.imu is not None else (1.0, 0.0)
        C[0, i] = d_theta  # the lagged acceleration is (theta_dot - w)/lag, w the lagged rate
        C[0, 1] += d_theta_ddot / lag
        C[0, i + 1] -= d_theta_ddot / lag
    Phi, Gamma = zoh(Ac, Bc, Ts)
    return Phi, Gamma, C


def delayed(Phi: np.ndarray, Gam: np.ndarray, d: int) -> tuple[np.ndarray, np.ndarray]:
    """The plant with a delay line of d samples per command: state [plant, u_c's line,
    tau's line (newest first)], inputs the commands as computed."""
    n_p = Phi.shape[0]
    n = n_p + 2 * d
    A, B = np.zeros((n, n)), np.zeros((n, 2))
    A[:n_p, :n_p] = Phi
    if d == 0:
        B[:n_p, :] = Gam
        return A, B
    for ch in range(2):
        first, last = n_p + ch * d, n_p + ch * d + d - 1
        B[first, ch] = 1.0
        for k in range(first + 1, last + 1):
            A[k, k - 1] = 1.0
        A[:n_p, last] = Gam[:, ch]
    return A, B


def measured_plant(A_c: np.ndarray, B_c: np.ndarray, hw: object, Ts: float,
                   accel: tuple[float, float] = (1.0, 0.0)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) of the plant as the controller sees it at T_s: state [plant, delay line
    (u_c then tau, newest first), y_prev, the board's tilt filter (with the MPU-6000)];
    inputs the commands (u_c, tau) as computed; outputs the measurements (INPUT_NAMES: theta,
    y, y_dot, theta_dot), y_dot differenced from the encoder, theta from the board's
    complementary filter (linearised: tilt_k = a tilt_(k-1) + a T_s gyro_k + (1 - a)
    accel_tilt_k)."""
    Phi, Gam, Cm = sampled_plant(A_c, B_c, hw, Ts, accel)
    n_p, d = Phi.shape[0], int(hw.delay_steps)
    filtered = hw.imu is not None
    n = n_p + 2 * d + 1 + filtered
    P, S = slice(0, n_p), n_p + 2 * d
    C = np.zeros((len(INPUT_NAMES), n))  # m = C @ x (no feed-through from the commands)
    C[:, P] = Cm
    if float(hw.encoder_resolution) > 0:  # y_dot = (y - y_prev)/Ts
        C[2, P] = Cm[1] / Ts
        C[2, S] = -1.0 / Ts
    A, B = np.zeros((n, n)), np.zeros((n, 2))
    Q = slice(0, S)
    A[Q, Q], B[Q, :] = delayed(Phi, Gam, d)
    if hw.servo is not None:  # the driver's q_cmd = q + tau/k: the channel carries k q_cmd
        if d == 0:
            A[P, 0] += Gam[:, 1] * hw.servo.stiffness
        else:
            A[n_p + d, 0] += hw.servo.stiffness
    A[S, P] = Cm[1]
    if filtered:  # the filter's state is its last output
        a = filter_blend(hw.imu, Ts)
        F = S + 1
        C[0, :] = 0.0
        C[0, P] = a * Ts * Cm[3] + (1.0 - a) * Cm[0]
        C[0, F] = a
        A[F, :] = C[0, :]
    return A, B, C
