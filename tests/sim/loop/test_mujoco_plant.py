"""MuJoCo, built from the parameter file alone, against the derived plant (sim/loop/mujoco_plant.py)."""

from pathlib import Path

import numpy as np
import pytest

from derive.designs import DEFAULT_DESIGN, DESIGNS
from derive.params import load
from sim.loop.plant import ROBOT_KEYS
from sim.loop.simulate import Setup, simulate

from ...conftest import PARAMS, REPO

pytest.importorskip("mujoco")

from sim.loop.mujoco_plant import mjcf, open_loop  # noqa: E402

OPEN_LOOP_S = 1.0
THETA_AGREEMENT_RAD = 1e-6  # the bound; measured 4.4e-10 rad (pytest -s prints it)


def _robot(**changes: float) -> dict[str, np.ndarray]:
    p = load(PARAMS[0])
    robot = {k: np.array([float(getattr(p, k))]) for k in ROBOT_KEYS}
    robot.update({k: np.array([v]) for k, v in changes.items()})
    return robot


@pytest.mark.parametrize("changes", [{}, {"I_c": 0.02, "h": 0.05}], ids=["file", "inertia-and-rail-height"])
def test_open_loop_agrees_with_the_derived_plant(changes):
    """Same state, same held inputs, foot pinned: theta agrees within 1e-6 rad over 1 s while
    the robot falls through tens of degrees (every coupling term is exercised)."""
    robot = _robot(**changes)
    y_eq = float(robot["m"][0] * robot["y_m"][0] / robot["M"][0])
    x0 = np.array([np.deg2rad(2.0), -0.02, y_eq + 0.01, 0.05])
    r = open_loop(robot, load(PARAMS[0]).half_width, x0, OPEN_LOOP_S)
    assert r["theta_travel_rad"] > np.deg2rad(5.0)  # it did move far
    print(f"max |theta_derived - theta_mujoco| over {OPEN_LOOP_S} s: {r['max_theta_difference_rad']:.2e} rad")
    assert r["max_theta_difference_rad"] < THETA_AGREEMENT_RAD


def test_the_model_is_written_from_the_parameter_file():
    text = mjcf({k: float(v[0]) for k, v in _robot(y_m=0.0539).items()}, 0.04, True, 1e-3)
    assert 'pos="-0.0539 0 0.42"' in text and 'type="plane"' in text
    assert 'type="plane"' not in mjcf({k: float(v[0]) for k, v in _robot().items()}, 0.04, False, 1e-3)


def _outcome(design: str, imu: str | None = None, **kw) -> tuple[bool, str | None]:
    p = load(PARAMS[0]) if imu is None else load(PARAMS[0]).replace(imu_model=imu)
    setup = Setup(params=p, generated=REPO / "generated" / design / "scenario1",
                  duration=4.0, **kw)
    r = simulate(setup)
    return bool(r.fell[0]), r.fall_reason[0]


@pytest.mark.parametrize("design", DESIGNS)
def test_closed_loop_outcome_is_the_same_on_both(design):
    """Scenario 1 at its [hardware]: each design falls (and why) or stands alike on the
    derived plant and on MuJoCo, with the foot pinned and with the foot free on the floor."""
    derived = _outcome(design)
    assert _outcome(design, plant="mujoco", foot="pinned") == derived
    fell, reason = _outcome(design, plant="mujoco", foot="free")
    assert fell == derived[0]
    assert reason == (derived[1] if derived[1] != "tipping_onset" else "foot_roll")


def _fine(lag: float, start: float, end: float, applied: float, dt: float, rate_max: float = np.inf,
          steps: int = 20000) -> tuple[float, float]:
    """A first-order lag over dt by small Euler steps, its input a ramp from start to end:
    the value it ends at and its mean over the step."""
    h, value, total = dt / steps, applied, 0.0
    for k in range(steps):
        target = start + (end - start) * (k + 0.5) / steps
        value += float(np.clip((target - value) / lag, -rate_max, rate_max)) * h
        total += value
    return value, total / steps


@pytest.mark.parametrize(("lag", "rate_max"), [(0.02, np.inf), (5e-4, np.inf), (0.02, 10.0)])
def test_a_step_takes_in_the_lags_mean_and_follows_a_ramp(lag, rate_max):
    """FirstOrder over a 1 ms step against small steps: the end value and the mean with the
    target held (within the slew limit where it holds: the ramp's mean), and the end value
    with a ramp in, each to 2e-4 of the change (measured within 4.2e-5, the small steps' own
    error; the value at the step's start, held before, is half the change off the mean)."""
    from sim.loop.mujoco_plant import FirstOrder

    dt, applied, target = np.array([1e-3]), np.array([0.2]), np.array([1.0])
    lagged = FirstOrder(np.array([lag]), dt, rate_max)
    end, mean = _fine(lag, 1.0, 1.0, 0.2, 1e-3, rate_max)
    change = abs(end - 0.2)
    assert abs(lagged.step(applied, target)[0] - end) < 2e-4 * change
    assert abs(lagged.mean(applied, target)[0] - mean) < 2e-4 * change
    if rate_max == np.inf:
        end, _ = _fine(lag, 0.5, 1.0, 0.2, 1e-3)
        assert abs(lagged.ramp(applied, np.array([0.5]), target)[0] - end) < 2e-4 * abs(end - 0.2)


CLOSED_LOOP_AGREEMENT_RAD = 5e-5  # measured 1.7e-5 rad; 8.4e-4 with the forces held per step


def _trace(plant: str) -> np.ndarray:
    foot = {"foot": "pinned"} if plant == "mujoco" else {}
    setup = Setup(params=load(PARAMS[0]), generated=REPO / "generated" / DEFAULT_DESIGN / "scenario1",
                  duration=3.0, plant=plant, **foot)
    return np.asarray(simulate(setup).theta)[:, 0]


def test_the_closed_loop_with_its_actuators_agrees_with_the_derived_plant():
    """Scenario 1's default design from 2 degrees with the file's lags, friction, delay and
    IMU, on MuJoCo with the foot pinned and on the derived plant: the same tilt to within a
    thousandth of its 0.049 rad travel. MuJoCo's steps take in each lag's mean over the step,
    the friction at the mid-step speed and the tilt's ramp into the IMU's lag; with the values
    at each step's start held (before), the actuators lagged by another half step and the
    traces parted by 8.4e-4 rad."""
    derived, mujoco = _trace("derived"), _trace("mujoco")
    assert np.ptp(derived) > 0.04
    assert np.abs(mujoco - derived).max() < CLOSED_LOOP_AGREEMENT_RAD


def test_a_foot_on_its_edge_is_not_a_fall():
    """A body 46 % lighter than designed (2.2 kg): the ankle torque reaches the tipping limit, so the
    conservative rule calls a fall; on a floor the foot rocks onto its edge and comes back.
    With the white-noise tilt: under the MPU-6000 ankle-assist's limit cycle rolls the foot."""
    light = {"robot": {"m": np.array([2.2])}, "imu": "white_tilt"}
    assert _outcome("ankle-assist", **light) == (True, "tipping_onset")
    assert _outcome("ankle-assist", plant="mujoco", foot="free", **light) == (False, None)
    assert _outcome("ankle-assist", plant="mujoco", foot="pinned", **light) == (True, "tipping_onset")


def test_the_foot_rolled_over_is_a_fall():
    fell, reason = _outcome("ankle-assist", "white_tilt", plant="mujoco", foot="free",
                            robot={"m": np.array([1.8])})
    assert fell and reason == "foot_roll"


def test_cli_refuses_a_foot_without_mujoco(tmp_path: Path):
    import subprocess
    import sys

    run = subprocess.run([sys.executable, "-m", "balance", "simulate", "--params", str(PARAMS[0]),
                          "--foot", "pinned"], capture_output=True, text=True, cwd=REPO)
    assert run.returncode == 2 and run.stderr.count("\n") == 1 and "--foot" in run.stderr


def test_a_run_starts_on_a_settled_contact(monkeypatch):
    """With ideal hardware the ankle's first command arrives at once: on an unloaded soft
    contact it rolled the free foot over in 0.01 s. Started on the contact settled under
    the held pose, ankle-assist stands and the foot rolls under 1.2 degrees."""
    from sim.loop import mujoco_plant
    from sim.loop.hardware import Hardware

    worst = [0.0]
    roll = mujoco_plant.MujocoPlant.foot_roll

    def tracked(self):  # noqa: ANN001, ANN202
        r = roll(self)
        worst[0] = max(worst[0], float(np.abs(r).max()))
        return r

    monkeypatch.setattr(mujoco_plant.MujocoPlant, "foot_roll", tracked)
    p = load(PARAMS[0])
    r = simulate(Setup(params=p, generated=REPO / "generated" / "ankle-assist" / "scenario1",
                       plant="mujoco", hardware=Hardware.ideal()))
    assert not r.fell[0]
    assert np.degrees(worst[0]) < 1.2


def test_the_settled_start_keeps_the_asked_tilt():
    from sim.loop.mujoco_plant import MujocoPlant

    p = load(PARAMS[0])
    robot = {k: np.array([float(getattr(p, k))]) for k in ROBOT_KEYS}
    plant = MujocoPlant(robot, p.half_width, p.Ts, free_foot=True)
    x0 = np.array([[np.deg2rad(2.0), 0.0, 0.1, 0.0]])
    plant.start(x0)
    assert plant.state() == pytest.approx(x0, abs=1e-12)
    assert 0.0 < abs(plant.foot_roll()[0]) < np.deg2rad(0.5)  # the foot took the weight
