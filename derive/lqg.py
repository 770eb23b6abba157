"""The gyro-LQG design (derive/designs/loops/gyro_lqg.py): a discrete LQR and a current-
estimator Kalman filter on the sampled full model (derive/discrete.py) with the file's delay,
actuator lags and IMU, computed numerically at `balance generate` from the derived
linearisation, and realised in the estimator's modal coordinates so that a step costs
about a hundred multiply-adds.

The measurements:
- the accelerometer's tilt, recovered from the board's filter output and the gyro
  (MPU-6000: theta_acc = (theta_k - a (theta_(k-1) + T_s theta_dot_k)) / (1 - a), the
  filter of derive/imu.py undone exactly), or the tilt itself (the white-noise model);
- the cart position y (the encoder);
- the gyro's rate theta_dot, with its bias a state of the estimator (a random walk).

The regulated state: the robot's, the commands in the delay line, and the integral of the
ankle torque, so that in steady state the ankle carries nothing and the cart the load.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from derive.discrete import LoopHardware, filter_blend, sampled_plant

MEASURED = ("tilt", "y", "theta_dot")  # the estimator's measurements, in order
CONDITION_LIMIT = 1e4  # the modal basis is refused beyond this condition number (Schur then)


@dataclass(frozen=True)
class Weights:
    """The [lqg] table: the LQR's state and input weights and the Kalman filter's process
    noise (the sensor noise comes from the IMU model). The process noise enters where the
    commands do, so raising it trades the IMU's noise in the commands for the regulator's
    margins at the plant input (loop transfer recovery)."""

    q_theta: float        # 1/rad^2
    q_y: float            # 1/m^2
    q_tau_integral: float  # 1/(N m s)^2
    r_u: float            # 1/N^2
    r_tau: float          # 1/(N m)^2
    w_torque: float       # N m, 1 sigma per sample of a torque at the ankle actuator's input
    w_force: float        # N, 1 sigma per sample of a force at the cart drive's input
    w_bias: float         # rad/s, 1 sigma per sample of the gyro bias' random walk
    r_dtau: float = 0.0   # 1/(N m)^2, on tau_k - tau_(k-1): a torque that moves slowly
    r_duc: float = 0.0    # 1/N^2, on u_c_k - u_c_(k-1)

    @classmethod
    def of(cls, p: object) -> Weights:
        return cls(*(float(getattr(p, f"lqg_{k}")) for k in cls.__dataclass_fields__))


@dataclass(frozen=True)
class LqgController:
    """One step, in deviations from the balance point (m = [tilt, y - y_eq, theta_dot]):

        u_raw = H_xi xi + H_m m + H_ring ring + H_z z      (u = [u_c, tau], then clamped)
        xi'   = Lambda xi + B_m m + B_u u_applied          (u_applied: ring's oldest, or u)
        ring' = [u, ring[:-1]];  z' = z + T_s tau

    Lambda is block diagonal (1x1 and 2x2 real blocks) in the modal basis, upper
    quasi-triangular in the Schur basis. xi_start maps [tilt, y - y_eq] to the state of a
    robot at rest there (the bumpless start)."""

    n: int
    delay: int
    Lambda: np.ndarray
    B_m: np.ndarray
    B_u: np.ndarray
    H_xi: np.ndarray
    H_m: np.ndarray
    H_ring: np.ndarray
    H_z: np.ndarray
    xi_start: np.ndarray
    blend: float          # a of the board's filter (0: the tilt is measured directly)
    basis: str            # "modal" or "schur"
    condition: float
    K: np.ndarray         # the LQR gain on [plant, ring, z]
    L: np.ndarray         # the current estimator's gain on [plant, bias]
    closed_loop: np.ndarray  # design-model closed-loop poles, s = ln(z)/T_s
    estimator: np.ndarray    # estimator poles, s = ln(z)/T_s
    Phi_e: np.ndarray        # the estimator's model [plant, bias] in its own basis (for checks)
    Gam_e: np.ndarray
    C_e: np.ndarray
    start: np.ndarray        # [tilt, y - y_eq] -> the estimate of a robot at rest there


def design(A: np.ndarray, B: np.ndarray, p: object, accel: tuple[float, float],
           weights: Weights) -> LqgController:
    """The LQG of the parameter file `p` on the linearisation (A; B's columns u_c, tau)."""
    import scipy.linalg as la

    Ts, hw = float(p.Ts), LoopHardware.of(p)
    Phi, Gam, Cm = sampled_plant(A, B, hw, Ts, accel)
    n_p, d = Phi.shape[0], int(hw.delay_steps)
    Phi_e, Gam_e, C_e = _estimator_model(Phi, Gam, Cm)
    n_e = Phi_e.shape[0]
    As, Bs = _regulator_model(Phi, Gam, d, Ts)
    Q = np.zeros(As.shape)
    Q[0, 0], Q[2, 2], Q[-1, -1] = weights.q_theta, weights.q_y, weights.q_tau_integral
    R = np.diag([weights.r_u, weights.r_tau])
    N = _rate_weights(Q, R, n_p, d, weights)
    X = la.solve_discrete_are(As, Bs, Q, R, s=N)
    K = np.linalg.solve(R + Bs.T @ X @ Bs, Bs.T @ X @ As + N.T)
    W, V = _noise(Gam, hw, weights, n_p, sensor_sigmas(p, hw))
    P = la.solve_discrete_are(Phi_e.T, C_e.T, W, V)
    L = P @ C_e.T @ np.linalg.inv(C_e @ P @ C_e.T + V)
    Kx, K_ring, K_z = K[:, :n_p], K[:, n_p:n_p + 2 * d], K[:, n_p + 2 * d:]
    Sx = np.hstack([np.eye(n_p), np.zeros((n_p, n_e - n_p))])
    M = np.eye(n_e) - L @ C_e
    Lambda, T, basis, condition = _basis(Phi_e @ M)
    T_inv = np.linalg.inv(T)
    start = np.zeros((n_e, 2))  # at rest at the measured tilt: theta and its lagged copy
    start[0, 0] = 1.0
    start[2, 1] = 1.0
    if float(hw.theta_lag) > 0:
        start[n_p - 2, 0] = 1.0
    closed = np.linalg.eigvals(As - Bs @ K)
    return LqgController(
        n=n_e, delay=d, Lambda=Lambda, B_m=T @ Phi_e @ L, B_u=T @ Gam_e, H_xi=-Kx @ Sx @ M @ T_inv,
        H_m=-Kx @ Sx @ L, H_ring=-K_ring, H_z=-K_z, xi_start=T @ start,
        blend=filter_blend(hw.imu, Ts) if hw.imu is not None else 0.0, basis=basis,
        condition=condition, K=K, L=L, closed_loop=_poles(closed, Ts),
        estimator=_poles(np.linalg.eigvals(Phi_e @ M), Ts), Phi_e=Phi_e, Gam_e=Gam_e, C_e=C_e,
        start=start)


def _rate_weights(Q: np.ndarray, R: np.ndarray, n_p: int, d: int, w: Weights) -> np.ndarray:
    """r (u_k - u_(k-1))^2 for each command, as Q, R and the cross weight N of the LQR cost
    (u_(k-1) is the ring's newest entry); Q and R are added to in place."""
    from derive.errors import UserError

    N = np.zeros((Q.shape[0], 2))
    rates = (w.r_duc, w.r_dtau)
    if d == 0 and any(rates):
        raise UserError("[lqg] r_dtau and r_duc weigh a command against the last one, which the "
                        "delay ring keeps: with [hardware] delay_steps = 0 there is none (set them 0)")
    for j, r in enumerate(rates):
        R[j, j] += r
        Q[n_p + j, n_p + j] += r
        N[n_p + j, j] = -r
    return N


def _estimator_model(Phi: np.ndarray, Gam: np.ndarray, Cm: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """[plant, gyro bias] with the applied commands in; rows MEASURED."""
    n_p = Phi.shape[0]
    Phi_e = np.eye(n_p + 1)
    Phi_e[:n_p, :n_p] = Phi
    Gam_e = np.vstack([Gam, np.zeros((1, 2))])
    C_e = np.zeros((3, n_p + 1))
    C_e[0, :n_p], C_e[1, :n_p], C_e[2, :n_p] = Cm[0], Cm[1], Cm[3]
    C_e[2, n_p] = 1.0
    return Phi_e, Gam_e, C_e


def _regulator_model(Phi: np.ndarray, Gam: np.ndarray, d: int, Ts: float
                     ) -> tuple[np.ndarray, np.ndarray]:
    """[plant, ring of the last d commands (u_c, tau; newest first), integral of tau]."""
    n_p = Phi.shape[0]
    n = n_p + 2 * d + 1
    A, B = np.zeros((n, n)), np.zeros((n, 2))
    A[:n_p, :n_p] = Phi
    if d == 0:
        B[:n_p] = Gam
    else:
        A[:n_p, n_p + 2 * (d - 1):n_p + 2 * d] = Gam
        B[n_p:n_p + 2] = np.eye(2)
        for k in range(1, d):
            A[n_p + 2 * k:n_p + 2 * k + 2, n_p + 2 * (k - 1):n_p + 2 * k] = np.eye(2)
    A[-1, -1] = 1.0
    B[-1, 1] = Ts
    return A, B


def _noise(gamma: np.ndarray, hw: LoopHardware, w: Weights, n_p: int,
           sigmas: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """(W, V): process noise (a torque and a force at the actuators' inputs, where the
    commands enter and held over the sample, and the bias' walk) and the measurements' white
    noise (the IMU model's). Noise at the inputs also recovers the regulator's margins at the
    plant input (loop transfer recovery): w_torque and w_force weigh that against noise."""
    n_e = n_p + 1
    G = np.zeros((n_e, 3))
    G[:n_p, :2] = gamma[:, ::-1]  # at the actuators' inputs, as the commands enter
    G[n_p, 2] = 1.0
    W = G @ np.diag([w.w_torque, w.w_force, w.w_bias]) ** 2 @ G.T
    tilt, gyro = sigmas
    V = np.diag([tilt, hw.encoder_resolution / np.sqrt(12.0) + 1e-7, gyro]) ** 2
    return W, V


def sensor_sigmas(p: object, hw: LoopHardware) -> tuple[float, float]:
    """1 sigma per sample of the tilt the estimator reads (the accelerometer's, or the
    white-noise tilt's theta_noise) and of the gyro ([imu] gyro_noise_density)."""
    from derive.imu import Imu

    imu = hw.imu or Imu.of(p.imu(), p.g)
    if hw.imu is not None:
        return imu.accel_sigma / imu.g, imu.gyro_sigma
    return float(p.theta_noise), imu.gyro_sigma


def _basis(F: np.ndarray) -> tuple[np.ndarray, np.ndarray, str, float]:
    """(Lambda, T, basis, cond T) with Lambda = T F T^-1: the real modal (block-diagonal)
    form where its basis is well conditioned, else the real Schur form."""
    import scipy.linalg as la

    values, vectors = la.eig(F)
    if np.all(np.abs(values) > 0):
        order = np.argsort(-np.abs(values), kind="stable")
        values, vectors = values[order], vectors[:, order]
        real_vectors = _real_basis(values, vectors)
        condition = float(np.linalg.cond(real_vectors))
        if condition < CONDITION_LIMIT:
            T = np.linalg.inv(real_vectors)
            Lambda = T @ F @ real_vectors
            Lambda[np.abs(Lambda) < 1e-12 * np.abs(Lambda).max()] = 0.0
            return Lambda, T, "modal", condition
    S, Z = la.schur(F, output="real")
    return S, Z.T, "schur", 1.0


def _real_basis(values: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Columns: each real eigenvector, and the real and imaginary parts of one of each
    complex pair, normalised."""
    cols, skip = [], False
    for i, value in enumerate(values):
        if skip:
            skip = False
            continue
        v = vectors[:, i]
        if abs(value.imag) > 1e-12:
            cols += [v.real / np.linalg.norm(v.real), v.imag / np.linalg.norm(v.imag)]
            skip = True
        else:
            cols.append(v.real / np.linalg.norm(v.real))
    return np.column_stack(cols)


def _poles(z: np.ndarray, Ts: float) -> np.ndarray:
    z = z[np.abs(z) > 1e-12]
    return np.log(z.astype(complex)) / Ts


def linear_controller(c: LqgController, Ts: float) -> tuple[np.ndarray, ...]:
    """(Ac, Bc, Cc, Dc) of the controller started and unsaturated: state [xi, ring, z,
    tilt_prev], inputs INPUT_NAMES (theta, y, y_dot, theta_dot) as deviations, outputs
    (u_c, tau); what the generated step computes about the balance point."""
    from derive.contract import INPUT_NAMES

    n, d = c.n, c.delay
    r0, z_i, t_i = n, n + 2 * d, n + 2 * d + 1
    size = t_i + 1
    theta, y, rate = (INPUT_NAMES.index(k) for k in ("theta", "y", "theta_dot"))
    # m = Mx x + Mu inputs (the tilt recovered from the board's filter)
    Mx, Mu = np.zeros((3, size)), np.zeros((3, len(INPUT_NAMES)))
    if c.blend > 0:
        a = c.blend
        Mu[0, theta], Mu[0, rate], Mx[0, t_i] = 1.0 / (1 - a), -a * Ts / (1 - a), -a / (1 - a)
    else:
        Mu[0, theta] = 1.0
    Mu[1, y], Mu[2, rate] = 1.0, 1.0
    Cc = np.zeros((2, size))
    Cc[:, :n], Cc[:, r0:r0 + 2 * d], Cc[:, z_i] = c.H_xi, c.H_ring, c.H_z[:, 0]
    Cc += c.H_m @ Mx
    Dc = c.H_m @ Mu
    Ac, Bc = np.zeros((size, size)), np.zeros((size, len(INPUT_NAMES)))
    Ac[:n, :n] = c.Lambda
    Ac[:n] += c.B_m @ Mx
    Bc[:n] = c.B_m @ Mu
    if d == 0:
        Ac[:n] += c.B_u @ Cc
        Bc[:n] += c.B_u @ Dc
    else:
        Ac[:n, r0 + 2 * (d - 1):r0 + 2 * d] += c.B_u
        Ac[r0:r0 + 2], Bc[r0:r0 + 2] = Cc, Dc
        for k in range(1, d):
            Ac[r0 + 2 * k:r0 + 2 * k + 2, r0 + 2 * (k - 1):r0 + 2 * k] = np.eye(2)
    Ac[z_i] += Ts * Cc[1]
    Ac[z_i, z_i] += 1.0
    Bc[z_i] += Ts * Dc[1]
    Bc[t_i, theta] = 1.0
    return Ac, Bc, Cc, Dc
