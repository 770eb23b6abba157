"""The run log (sim/ident/log.py, derive/contract.py LOG_COLUMNS)."""

import subprocess
import sys

import numpy as np
import pytest

from derive.contract import LOG_COLUMNS
from derive.designs import DEFAULT_DESIGN
from derive.errors import UserError
from derive.params import load
from sim.ident.log import read_log, write_log
from sim.loop.hardware import Hardware
from sim.loop.simulate import Setup, simulate

from ...conftest import PARAMS, REPO


@pytest.fixture(scope="module")
def run():
    return simulate(Setup(params=load(PARAMS[0]), generated=REPO / "generated" / DEFAULT_DESIGN / "scenario1",
                          duration=3.0))


def test_the_log_holds_what_the_sensors_measured_and_the_commands(run, tmp_path):
    log = read_log(write_log(tmp_path / "run.csv", run))
    assert tuple(log) == tuple(name for name, *_ in LOG_COLUMNS)
    assert np.array_equal(log["t"], run.t) and np.array_equal(log["tau"], run.tau[:, 0])
    assert np.array_equal(log["theta"], run.theta_measured[:, 0])
    # measured, not true: the MPU-6000's tilt bias, plus its gyro bias over the filter's time
    # constant, once the filter has settled (its noise, correlated over 0.5 s, averaged over 1 s)
    imu = Hardware.of(load(PARAMS[0])).imu
    bias = imu.accel_bias / imu.g + imu.gyro_bias * imu.filter_time_constant
    assert np.mean((log["theta"] - run.theta[:, 0])[run.t >= 2.0]) == pytest.approx(bias, abs=5e-4)
    assert np.abs(log["y"] / 5e-5 - np.round(log["y"] / 5e-5)).max() < 1e-6        # encoder counts


def test_extra_columns_are_ignored(tmp_path):
    path = tmp_path / "board.csv"
    path.write_text("status,t,tau,u_c,y,theta\n7,0.0,0.1,0.2,0.1,0.01\n7,0.01,0.1,0.2,0.1,0.02\n")
    assert read_log(path)["theta"].tolist() == [0.01, 0.02]


@pytest.mark.parametrize(("text", "message"), [
    ("", "empty"),
    ("t,theta,y,u_c\n0,0,0,0\n", "no column tau"),
    ("t,theta,y,u_c,tau\n0,0,0,0,x\n0.01,0,0,0,0\n", "not 5 numbers"),
    ("t,theta,y,u_c,tau\n0,0,0,0,0\n", "at least two rows"),
    ("t,theta,y,u_c,tau\n0,0,0,0,0\n0.01,0,0,0,0\n0.03,0,0,0,0\n", "one sample time per row"),
])
def test_a_log_that_cannot_be_used_is_one_error(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(UserError, match=message):
        read_log(path)


def test_cli_log_into_a_missing_folder_is_refused(tmp_path):
    argv = ["simulate", "--params", str(PARAMS[0]), "--log", str(tmp_path / "none" / "run.csv")]
    r = subprocess.run([sys.executable, "-m", "balance", *argv], capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 2 and r.stderr.count("\n") == 1


def test_a_log_with_lost_rows_is_read_where_gaps_are_allowed(tmp_path):
    path = tmp_path / "gaps.csv"
    path.write_text("t,theta,y,u_c,tau\n0,0,0,0,0\n0.01,0,0,0,0\n0.04,0,0,0,0\n0.05,0,0,0,0\n")
    assert read_log(path, gaps=True)["t"].tolist() == [0.0, 0.01, 0.04, 0.05]
    path.write_text("t,theta,y,u_c,tau\n0,0,0,0,0\n0.01,0,0,0,0\n0.025,0,0,0,0\n")
    with pytest.raises(UserError, match="whole sample times where rows were lost"):
        read_log(path, gaps=True)


def test_a_position_servos_log_carries_what_its_driver_commanded_from(tmp_path):
    """With a position servo the log has one more column, servo_position: the servo's reading
    in whole counts, from which the driver's command is replayed (sim/loop/hardware.py Servo)."""
    preset = (REPO / "params" / "hardware" / "wck-1413.toml").as_posix()
    path = tmp_path / "wck.toml"
    path.write_text(PARAMS[0].read_text() + f'\n[hardware]\npreset = "{preset}"\n')
    p = load(path)
    servo = Hardware.of(p).servo
    run = simulate(Setup(params=p, generated=REPO / "generated" / DEFAULT_DESIGN / "scenario1",
                         duration=1.0, hardware=Hardware.of(p)))
    log = read_log(write_log(tmp_path / "run.csv", run), extra=("servo_position",))
    assert tuple(log) == (*(name for name, *_ in LOG_COLUMNS), "servo_position")
    assert np.array_equal(log["servo_position"], servo.reading(run.theta[:, 0]))
    counts = log["servo_position"] / servo.resolution
    assert np.array_equal(counts, np.round(counts)) and np.ptp(counts) >= 1
