"""The position servo at the ankle (sim/loop/hardware.py Servo)."""

import numpy as np
import pytest

from codegen.outputs import record_of
from sim.loop.hardware import Servo

WCK = Servo(stiffness=17.0, damping=0.05, resolution=0.0185, stall_torque=1.27, no_load_speed=6.98,
            bus_time=5.2e-4)


def test_the_command_is_whole_counts_from_the_servo_reading():
    q = WCK.command(np.array([0.0101]), np.array([0.5]))
    counts = q / WCK.resolution
    assert np.allclose(counts, np.round(counts))
    assert q[0] == pytest.approx(round((0.0185 + 0.5 / 17.0) / 0.0185) * 0.0185)


def test_torque_is_stiffness_times_error_within_the_derated_stall():
    theta, q_cmd = np.zeros(3), np.array([0.01, 1.0, -1.0])
    assert WCK.torque(q_cmd, theta, np.zeros(3)) == pytest.approx([0.17, 1.27, -1.27])
    half_speed = WCK.torque(np.array([1.0]), np.zeros(1), np.array([3.49]))
    assert half_speed[0] == pytest.approx(0.635, rel=1e-3)
    assert WCK.torque(np.array([1.0]), np.zeros(1), np.array([10.0]))[0] == 0.0


@pytest.mark.slow
def test_ankle_assist_with_the_wck_preset(tmp_path):
    """The design's torque bound is the servo's stall torque, below the sole's; the robot stands."""

    from codegen.generate import generate_params
    from derive.params import load
    from sim.loop.simulate import Setup, simulate

    from ...conftest import PARAMS, REPO

    path = tmp_path / "scenario1-wck.toml"
    preset = (REPO / "params" / "hardware" / "wck-1413.toml").as_posix()
    path.write_text(PARAMS[0].read_text() + f'\n[hardware]\npreset = "{preset}"\n')
    p = load(path)
    folder = generate_params([p], tmp_path / "generated", ("ankle-assist",))[0]
    assert record_of(folder).bounds["tau"] == 1.27
    r = simulate(Setup(params=p, generated=folder, duration=4.0))
    assert not r.fell[0] and np.abs(r.tau).max() <= 1.27 + 1e-6
