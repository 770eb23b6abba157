"""The logs the fit's code did not make (sim/ident/sources.py), and the fit on each of them
(issue 36 sections 1 and 5): within 5 % on m, M, y_m and b, the delay exact, and every
interval holding the truth or a warning that says why the model does not describe the log."""

from dataclasses import replace

import numpy as np
import pytest

from codegen.programs import IMU_MODULE, committed
from derive.designs import DEFAULT_DESIGN
from derive.params import load
from sim.ident.experiment import design
from sim.ident.identify import identify, warnings_of
from sim.ident.identify_study import SHOWCASE
from sim.ident.sources import SOURCES, kane_model, robot_of
from sim.loop.hardware import Hardware
from sim.loop.plant import Plant
from sim.loop.simulate import Setup

from ...conftest import REPO

PARAMS = REPO / "params" / "scenario1.toml"
ACCURATE = ("m", "M", "y_m", "b")
TOLERANCE = 0.05
DURATION_S = 30.0
# What the fit gets wrong by more than TOLERANCE, and says so: its Coulomb friction turns over
# 5 mm/s (sim/loop/hardware.py CART_STICTION_SPEED), and a sharper one is taken partly for
# viscous friction (b 6 % high on this log; docs/results.md identify-sources)
BIASED = {"sharp-friction": ["b"]}


def _setup() -> Setup:
    return Setup(params=load(PARAMS), generated=REPO / "generated" / DEFAULT_DESIGN / "scenario1",
                 theta0_deg=0.5)


def test_kanes_method_gives_the_derived_plant():
    """The independent robot's mechanics (sympy.physics.mechanics) are derive/lagrange.py's, to
    rounding, at states far from rest, with a body inertia and a rail height."""
    rng = np.random.default_rng(0)
    robot = {"m": 4.3, "M": 2.2, "y_m": 0.045, "b": 3.7, "L": 0.42, "g": 9.81, "I_c": 0.012, "h": 0.03}
    plant = Plant("derived", {k: np.full(8, v) for k, v in robot.items()})
    x = rng.normal(size=(8, 4)) * [0.2, 1.0, 0.03, 0.3] + [0.0, 0.0, 0.1, 0.0]
    force, torque = rng.normal(size=8) * 5.0, rng.normal(size=8)
    expected = plant.coupled(x, force, torque)
    for i in range(8):
        mass, forcing = kane_model()(x[i, 0], x[i, 2], x[i, 1], x[i, 3], force[i], torque[i],
                                     *(robot[k] for k in ("m", "M", "y_m", "b", "L", "g", "I_c", "h")))
        np.testing.assert_allclose(np.linalg.solve(mass, forcing), expected[i, [1, 3]], rtol=1e-10,
                                   atol=1e-12)


def test_the_mount_point_reads_the_derived_specific_force():
    """The independent robot's accelerometer, from its own kinematics, is derive/imu.py's."""
    robot = robot_of(_setup(), {})
    readings = committed(IMU_MODULE).specific_force
    imu = robot.imu
    for theta, rate, accel in ((0.1, -0.7, 3.0), (-0.3, 2.0, -5.0), (0.0, 0.0, 0.0)):
        f_y, f_z = readings(np.array([theta]), np.array([rate]), np.array([accel]),
                            imu.mount_height, imu.lateral_offset, np.array([robot.g]))
        np.testing.assert_allclose(robot.sensed(theta, rate, accel)[:2], [f_y[0], f_z[0]], rtol=1e-12)


def test_the_white_noise_tilt_has_no_independent_robot(tmp_path):
    text = PARAMS.read_text() + '\n[imu]\nmodel = "white_tilt"\n'
    (tmp_path / "white.toml").write_text(text)
    setup = replace(_setup(), params=load(tmp_path / "white.toml"))
    with pytest.raises(Exception, match="independent robot reads an MPU-6000"):
        robot_of(setup, {})
    assert Hardware.of(setup.params).imu is None


@pytest.fixture(scope="module")
def plan():
    setup = _setup()
    return replace(design(setup, DEFAULT_DESIGN, DURATION_S), duration=DURATION_S)


def _explained(warnings: list[str]) -> bool:
    """A warning that the model does not describe the log: a coloured residual with its
    cause (not the encoder's quantisation), or structure the file fixes that the log
    contradicts."""
    return any(("residual correlated" in w and "quantisation" not in w) or "the model the file "
               "fixes does not describe this log" in w for w in warnings)


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n in SOURCES if n != "simulator"])
def test_the_fit_on_a_log_it_did_not_make(plan, name):
    source = SOURCES[name]
    log, failed, truth = source.log(_setup(), plan, dict(SHOWCASE["B"]), 7)
    assert not failed, name
    fit = identify(_setup().params, log)
    warnings = warnings_of(fit)
    errors = {k: fit.estimate[k] / truth[k] - 1 for k in ACCURATE}
    biased = [k for k, e in errors.items() if abs(e) > TOLERANCE]
    assert biased == BIASED.get(name, []), (errors, warnings)
    assert not biased or _explained(warnings), warnings
    assert fit.delay == truth["delay_steps"] or not source.delay_judged, (fit.delay, fit.delay_costs)
    missed = [k for k in source.judged
              if not fit.interval(k)[0] <= truth[k] <= fit.interval(k)[1]]
    assert not missed or _explained(warnings), (missed, warnings)


@pytest.mark.slow
@pytest.mark.toolchain
def test_the_fit_reads_a_position_servos_telemetry_log(tmp_path):
    """The flight image on the wCK-1413 preset streams the position its servo driver commanded
    from (telemetry servo_position): its log, fitted, replays the board's own servo commands
    and finds the robot and the servo's stiffness within 1 %, the delay, and intervals that
    hold the truth."""
    from balance.records import wck_setup
    from sim.board.hil import hil
    from sim.ident.identify import read
    from sim.ident.identify_study import SERVO_SEED, SERVO_SHOWCASE
    from sim.ident.sources import on_robot

    truth = SERVO_SHOWCASE["S-board"]  # S, 10 % off, falls under the board's float32 controller
    setup = wck_setup(tmp_path, theta0_deg=0.5)
    plan = replace(design(setup, DEFAULT_DESIGN, 20.0), duration=20.0)
    robot = replace(on_robot(setup, truth, SERVO_SEED), duration=plan.duration)
    path = tmp_path / "telemetry.csv"
    out = hil(robot, tmp_path / "build", io="uart", log=path, plan=plan)
    assert not out["fell"] and out["experiment"]["stopped_at_sample"] is None
    assert out["servo_positions_match"]
    log, _ = read(path)
    assert "servo_position" in log and np.ptp(log["servo_position"]) > 0
    fit = identify(setup.params, log)
    for key in (*ACCURATE, "servo_stiffness"):  # 0.26 % and 0.05 % on this log
        assert fit.estimate[key] == pytest.approx(truth[key], rel=0.01), (key, warnings_of(fit))
    assert fit.delay == truth["delay_steps"]
    missed = [k for k in fit.free if not fit.interval(k)[0] <= truth[k] <= fit.interval(k)[1]]
    assert not missed, [(k, fit.interval(k), truth[k]) for k in missed]


@pytest.mark.slow
def test_the_fit_on_an_independent_position_servo(tmp_path):
    """The independent robot with a servo of its own (sim/ident/sources.py PositionServo: its
    driver commands from the position one sample old, as the board's does, and the log says
    which): m, M, y_m, b and the stiffness within 1 % (0.24 % and under 0.01 % on this log), the
    delay exact, and the servo's intervals holding the truth; the damping, loose, is named."""
    from balance.records import wck_setup
    from sim.ident.identify_study import SERVO_SHOWCASE
    from sim.ident.sources import closed_loop

    truth = SERVO_SHOWCASE["S"]
    setup = wck_setup(tmp_path, theta0_deg=0.5)
    plan = replace(design(setup, DEFAULT_DESIGN, 20.0), duration=20.0)
    log = closed_loop(setup, plan, robot_of(setup, truth), 20)
    assert len(log["t"]) == 2000 and "servo_position" in log  # it stood the whole plan
    fit = identify(setup.params, log)
    for key in (*ACCURATE, "servo_stiffness"):
        assert fit.estimate[key] == pytest.approx(truth[key], rel=0.01), key
    assert fit.delay == truth["delay_steps"]
    for key in ("servo_stiffness", "servo_damping"):
        assert fit.interval(key)[0] <= truth[key] <= fit.interval(key)[1], (key, fit.interval(key))
    assert any(w.startswith("servo_damping: the 95 % interval") for w in warnings_of(fit))
