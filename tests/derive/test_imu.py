"""The IMU model (derive/imu.py): the accelerometer's specific force against an independent
formula, its linearisation, the numbers of the MPU-6000 and the arctangent's bound."""

from __future__ import annotations

import math

import numpy as np
import pytest

from codegen.programs import IMU_MODULE, committed
from derive.imu import ATAN_A, ATAN_ERROR, DLPF, TABLE, Imu, counts, noise_bandwidth
from derive.params import SCHEMA


def _independent(theta: float, rate: float, accel: float, r: float, d: float, g: float
                 ) -> tuple[float, float]:
    """The mount point p(theta) = r z2 + d y2 differentiated numerically: p_dd = p' theta_dd
    + p'' theta_dot^2; specific force p_dd + g z_hat, read along -y2 and z2."""
    def p(q: float) -> np.ndarray:
        return r * np.array([math.sin(q), math.cos(q)]) + d * np.array([math.cos(q), -math.sin(q)])

    h = 1e-4
    first = (p(theta + h) - p(theta - h)) / (2 * h)
    second = (p(theta + h) - 2 * p(theta) + p(theta - h)) / h**2
    f = first * accel + second * rate**2 + np.array([0.0, g])
    y2, z2 = np.array([math.cos(theta), -math.sin(theta)]), np.array([math.sin(theta), math.cos(theta)])
    return float(-f @ y2), float(f @ z2)


def test_specific_force_matches_an_independent_formula_at_random_states() -> None:
    rng = np.random.default_rng(3)
    readings = committed(IMU_MODULE).specific_force
    for _ in range(50):
        theta, rate, accel = rng.uniform(-1.2, 1.2), rng.normal(0, 3), rng.normal(0, 40)
        r, d, g = rng.uniform(0.2, 0.7), rng.uniform(-0.05, 0.05), rng.uniform(9.7, 9.9)
        got = readings(theta, rate, accel, r, d, g)
        want = _independent(theta, rate, accel, r, d, g)
        assert got == pytest.approx(want, abs=1e-5)


def test_at_rest_the_accelerometer_reads_gravity_along_the_tilt() -> None:
    f_y, f_z = committed(IMU_MODULE).specific_force(0.3, 0.0, 0.0, 0.46, 0.02, 9.81)
    assert (f_y, f_z) == pytest.approx((9.81 * math.sin(0.3), 9.81 * math.cos(0.3)), abs=1e-12)


def test_the_linear_accelerometer_tilt_is_theta_minus_r_theta_ddot_over_g() -> None:
    """Above the ankle the tangential acceleration enters the tilt: at the mount height
    of the default file it cancels most of the tilt of a falling inverted pendulum."""
    d_theta, d_accel = committed(IMU_MODULE).accel_tilt_linear(0.46, 9.81)
    assert d_theta == 1 and d_accel == pytest.approx(-0.46 / 9.81)
    f = committed(IMU_MODULE).specific_force
    small = 1e-5
    tilt = math.atan2(*f(small, 0.0, 3 * small, 0.46, 0.0, 9.81))
    assert tilt == pytest.approx(d_theta * small + d_accel * 3 * small, rel=1e-6)


def test_the_mpu6000_numbers() -> None:
    imu = Imu.of(SCHEMA["imu"], 9.81)
    assert imu.accel_lsb == pytest.approx(9.80665 / 16384)
    assert imu.gyro_lsb == pytest.approx(math.radians(1 / 65.5))
    assert imu.lag == DLPF[3][3] == 4.8e-3
    # per-sample sigma = density * sqrt(pi/2 * bandwidth)
    assert imu.gyro_sigma == pytest.approx(math.radians(0.005) * math.sqrt(math.pi / 2 * 42))
    assert math.degrees(imu.gyro_sigma) < 0.05  # the conservative 0.05 deg/s a sample
    assert noise_bandwidth(260.0, 50.0) == 50.0
    assert all(len(v) == 3 for v in TABLE.values())


def test_counts_round_and_saturate() -> None:
    got = counts(np.array([0.49, -0.51, 1e9, -1e9]), 1.0)
    assert got.dtype == np.int16 and list(got) == [0, -1, 32767, -32768]


def test_the_arctangent_polynomial_bound() -> None:
    x = np.linspace(0.0, 1.0, 200001)
    poly = sum(a * x ** (2 * i + 1) for i, a in enumerate(ATAN_A))
    worst = np.abs(poly - np.arctan(x)).max()
    assert 1e-5 < worst <= ATAN_ERROR
