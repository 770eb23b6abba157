import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from derive.designs import DEFAULT_DESIGN
from derive.params import load
from sim.loop.hardware import Hardware, Lag, quantise
from sim.loop.simulate import Setup, simulate, summary
from sim.study.margins import IMU_SEARCH, keys_of, margins, search_of

from ...conftest import PARAMS, REPO

ANKLE = REPO / "generated" / "ankle-assist" / "scenario1"
DEFAULT = REPO / "generated" / DEFAULT_DESIGN / "scenario1"


def test_margins_bracket_where_the_design_falls():
    """Every margin found is a value the design stands at, and just past it, it falls: the
    default design, whose IMU keys (the MPU-6000's) are searched in place of theta_noise's."""
    setup = Setup(params=load(PARAMS[0]), generated=DEFAULT, duration=3.0)
    out = margins(setup)
    base = Hardware.of(setup.params)
    assert out["stands_at_defaults"] and set(out["margins"]) == set(keys_of(base))
    assert {"gyro_sigma", "mount_height"} <= set(out["margins"])
    for key, fell_at in out["falls_at"].items():
        stood = out["margins"][key]
        assert (stood < fell_at) == (search_of(key)[1] == "larger")
        pair = np.array([stood, fell_at])
        hw = (base.with_values(imu=replace(base.imu, **{key: pair})) if key in IMU_SEARCH
              else base.with_values(**{key: pair}))
        result = simulate(Setup(params=setup.params, generated=DEFAULT, duration=3.0, runs=2,
                                hardware=hw, run_seeds=np.zeros(2, dtype=int)))
        assert list(result.fell) == [False, True], key


def test_margins_json_of_a_design_that_falls_at_the_defaults():
    run = subprocess.run([sys.executable, "-m", "balance", "margins", "--params", str(PARAMS[0]),
                          "--design", "paper", "--json"], capture_output=True, text=True, cwd=REPO)
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)
    assert out["design"] == "paper" and out["stands_at_defaults"] is False
    assert set(out["margins"]) == set(keys_of(Hardware.of(load(PARAMS[0]))))
    assert all(v is None for v in out["margins"].values())


def test_ideal_switches_every_model_off():
    run = subprocess.run([sys.executable, "-m", "balance", "simulate", "--params", str(PARAMS[0]),
                          "--design", "ankle-assist", "--duration", "1", "--ideal", "--json"],
                         capture_output=True, text=True, cwd=REPO, check=True)
    hw = json.loads(run.stdout)["hardware"]
    assert hw["ideal"] and hw["delay_steps"] == 0 and hw["ankle_rate_max"] == float("inf")


def test_delay_holds_the_command_back_by_whole_samples():
    """With delay_steps = d and nothing else, the tilt is untouched by control for d samples:
    the first d+1 recorded samples equal a run whose actuators are switched off."""
    p = load(PARAMS[0])
    runs = {}
    for d in (0, 2):
        runs[d] = simulate(Setup(params=p, generated=ANKLE, duration=0.1,
                                 hardware=Hardware.ideal().with_values(delay_steps=d))).theta[:, 0]
    free = simulate(Setup(params=p, generated=ANKLE, duration=0.1, hardware=Hardware(
        delay_steps=50))).theta[:, 0]
    assert np.array_equal(runs[2][:3], free[:3]) and not np.array_equal(runs[2][3], free[3])
    assert not np.array_equal(runs[0][1], free[1])


def test_sensor_models():
    assert np.allclose(quantise(np.array([0.10004, 0.10006]), np.array([1e-4, 1e-4])), [0.1, 0.1001])
    assert quantise(np.array([0.123456]), np.array([0.0]))[0] == 0.123456
    rate = Lag(np.array([0.02, 0.0]), 10.0).rate(np.array([1.0, 1.0]), np.array([0.0, 0.0]))
    assert list(rate) == [10.0, 0.0]  # 1/0.02 = 50 N m/s, slew-limited to 10; no lag: direct


def test_bias_is_what_the_robot_stands_at():
    p = load(PARAMS[0])
    hw = Hardware.ideal().with_values(theta_bias=0.01)
    s = summary(simulate(Setup(params=p, generated=ANKLE, hardware=hw)))
    assert abs(s["theta_steady"] + 0.01) < 1e-5


def test_with_the_mpu6000_the_search_and_the_gate_speak_the_imus_keys():
    """The white-noise tilt's theta_noise and theta_bias are not the MPU-6000's: its gyro and
    accelerometer noise, biases and mount height are searched, and the gate asks its factors
    of them."""
    from sim.study.margins import GATE, IMU_SEARCH, gate_required, keys_of

    p = load(PARAMS[0]).replace(imu_model="mpu6000")
    hw = Hardware.of(p)
    keys = keys_of(hw)
    assert "theta_noise" not in keys and "theta_bias" not in keys
    assert set(IMU_SEARCH) <= set(keys) <= set(GATE)
    assert gate_required("mount_height", 0.46) == pytest.approx(0.51)
    assert gate_required("gyro_sigma", hw.imu.gyro_sigma) == pytest.approx(3 * hw.imu.gyro_sigma)
    result = margins(Setup(params=p, generated=REPO / "generated" / "ankle-assist" / "scenario1",
                           hardware=hw))
    assert set(result["margins"]) == set(keys)
    assert result["margins"]["mount_height"] > 0.46  # what the simulated loop takes
    assert not result["linear"]["at_hardware"]["stable"]  # and why the gate refuses it there
