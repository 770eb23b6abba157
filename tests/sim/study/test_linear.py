"""sim/study/linear.py: the linearised coupled loop, cross-checked against python-control on the
same matrices and against the nonlinear simulator's delay margin."""

from __future__ import annotations

from dataclasses import replace

import control
import numpy as np
import pytest

from codegen.outputs import record_of
from derive.params import load
from sim.loop.hardware import Hardware
from sim.loop.simulate import Setup, simulate
from sim.study import linear
from sim.study.margins import gate_shortfalls

from ...conftest import PARAMS, REPO

FOLDER = REPO / "generated" / "ankle-assist" / "scenario1"


def _white():
    """Scenario 1 with the white-noise tilt: the model the independent analysis (issue 20)
    and the delay-limit runs below were made on. Under the MPU-6000 ankle-assist's loop is
    unstable (tests/balance/test_report_imu.py, docs/guide.md "The IMU")."""
    return load(PARAMS[0]).replace(imu_model="white_tilt")


@pytest.fixture(scope="module")
def loops():
    p = _white()
    rec = record_of(FOLDER)
    controller = linear.controller_matrices(FOLDER, rec.y_eq)
    return p, linear.open_loops(rec.linear, Hardware.of(p), controller, p.Ts)


@pytest.fixture(scope="module")
def analysis():
    return linear.analyse(_white(), FOLDER)


@pytest.mark.parametrize("channel", [0, 1], ids=["u_c", "tau"])
def test_single_loop_margins_match_python_control(loops, analysis, channel):
    p, systems = loops
    L = linear._single(systems["commands"], channel)
    ours = analysis["loops"][linear.COMMANDS[channel]]
    omega = linear.frequencies(p.Ts)
    sys_L = control.ss(L.A, L.B, L.C, L.D, p.Ts)
    gm, pm, sm, wpc, wgc, wms = control.stability_margins(control.frd(sys_L, omega), returnall=True)
    # every crossover python-control finds on the grid is one of ours, with its phase margin
    for w in wgc:
        nearest = min(ours["crossover_rad_s"], key=lambda x: abs(x - w))
        assert nearest == pytest.approx(w, rel=2e-3)
    assert min(pm, key=abs) == pytest.approx(ours["phase_margin_deg"], abs=0.05)
    # python-control interpolates the FRD between grid points; ours is the grid's maximum
    assert 1.0 / min(sm) == pytest.approx(ours["peak_S"], rel=1e-4)
    dm, dgm, dpm = control.disk_margins(sys_L, omega)
    assert dm == pytest.approx(ours["disk_alpha"], rel=1e-9)
    assert (dgm, dpm) == pytest.approx((ours["disk_gain_db"], ours["disk_phase_deg"]), rel=1e-9)


def test_mimo_disk_margin_matches_python_control(loops, analysis):
    p, systems = loops
    c = systems["commands"]
    dm, dgm, dpm = control.disk_margins(control.ss(c.A, c.B, -c.C, -c.D, p.Ts), linear.frequencies(p.Ts))
    ours = analysis["mimo_disk_margin"]
    assert dm == pytest.approx(ours["disk_alpha"], rel=1e-6)
    assert (dgm, dpm) == pytest.approx((ours["disk_gain_db"], ours["disk_phase_deg"]), rel=1e-6)


def test_closed_loop_modes_match_python_control_feedback(loops, analysis):
    """python-control closes the commands loop itself: the hidden modes are its poles on the
    unit circle (the adaptive-gain directions nothing sees) and the gyro's lag, which a design
    that does not read theta_dot never sees; the slowest of the rest is ours."""
    p, systems = loops
    c = systems["commands"]
    z = control.poles(control.feedback(control.ss(c.A, c.B, c.C, c.D, p.Ts), np.eye(2), sign=1))
    on_circle = np.abs(np.abs(z) - 1.0) < 1e-9
    gyro_lag = np.abs(z - np.exp(-p.Ts / p.theta_lag)) < 1e-9
    assert on_circle.sum() + gyro_lag.sum() == analysis["hidden_modes"] == 3
    rest = z[~on_circle & ~gyro_lag & (np.abs(z) > 1e-12)]
    assert np.log(np.abs(rest)).max() / p.Ts == pytest.approx(analysis["slowest_mode_per_s"], rel=1e-6)
    assert analysis["stable"] and np.abs(rest).max() < 1.0


@pytest.fixture(scope="module")
def observer_20(tmp_path_factory):
    """ankle-assist on scenario 1 with the slower observer of the trade-off: -20 1/s."""
    from codegen.generate import generate_params

    p = _white().replace(ankle_observer_pole=-20.0)
    return p, generate_params([p], tmp_path_factory.mktemp("observer-20"), ("ankle-assist",))[0]


@pytest.mark.slow
@pytest.mark.parametrize("which, expected", [("shipped", 2), ("observer -20", 3)])
def test_the_linear_delay_limit_is_where_the_simulator_falls_without_friction(which, expected,
                                                                             observer_20):
    """Friction 0: at the linear delay limit the simulator stands 30 s, one sample more and
    it falls (a 10 s run outlasts the slow divergence: +0.3 1/s for the shipped at delay 3)."""
    p, folder = (_white(), FOLDER) if which == "shipped" else observer_20
    hw = Hardware.of(p).with_values(cart_coulomb=0.0)
    limit = linear.analyse(p, folder, hw)["delay_steps_stable_up_to"]
    assert limit == expected
    runs = hw.with_values(delay_steps=np.array([limit, limit + 1]))
    result = simulate(replace(Setup(params=p, generated=folder, duration=30.0), runs=2, hardware=runs,
                              run_seeds=np.zeros(2, dtype=int)))
    assert list(result.fell) == [False, True]


def test_the_independent_figures_are_reproduced(analysis):
    """The figures an independent python-control analysis of design.json found (issue 20)."""
    u_c = analysis["loops"]["u_c"]
    assert u_c["phase_margin_deg"] == pytest.approx(33.8, abs=0.1)
    assert u_c["peak_S"] == pytest.approx(2.46, abs=0.01)
    assert u_c["delay_margin_samples"] == pytest.approx(2.3, abs=0.05)
    assert analysis["mimo_disk_margin"]["disk_gain_db"] == pytest.approx(3.0, abs=0.05)
    assert analysis["mimo_disk_margin"]["disk_phase_deg"] == pytest.approx(19.6, abs=0.1)
    assert analysis["loops"]["theta"]["peak_S"] == pytest.approx(1.89, abs=0.01)
    assert analysis["slowest_mode_gains_held_per_s"] == pytest.approx(-0.91, abs=0.01)


def test_the_gate_refuses_an_unstable_linear_loop():
    result = {"stands_at_defaults": True, "margins": {}, "defaults": {}, "worse_when": {},
              "linear": {"at_hardware": {"stable": False, "slowest_mode_per_s": 0.3}}}
    assert gate_shortfalls(result) == ["the linearised loop is unstable at the file's [hardware] "
                                       "(slowest mode +0.3 1/s)"]


def test_the_cart_designs_are_unstable_linearly_on_scenario_1():
    p = _white()
    for name in ("paper", "corrected"):
        r = linear.analyse(p, REPO / "generated" / name / "scenario1")
        assert not r["stable"] and r["slowest_mode_per_s"] > 1.0 and "tau" not in r["loops"]


def test_the_linear_noise_torque_is_what_the_simulator_commands():
    """The IMU's noise through the linear loop against the nonlinear run's second half (500
    samples: the rms is estimated to a few per cent)."""
    from sim.loop.simulate import effort

    p = _white()
    simulated = effort(simulate(Setup(params=p, generated=FOLDER)))["tau"]["rms"]
    assert simulated == pytest.approx(linear.noise_rms(p, FOLDER)["tau"], rel=0.08)


def test_a_position_servo_that_meets_its_torque_is_the_torque_ankle():
    """The wCK-like servo (no stall, counts or derating in the linear loop): its driver adds
    k*q at the command's sample and the servo takes k*q(t) off, so the loop is the torque
    ankle's up to the motion within the lag, here within 3 % on every figure compared."""
    from sim.loop.hardware import Servo

    p = _white()
    folder = REPO / "generated" / "ankle-assist" / "scenario1"
    servo = Servo(stiffness=17.0, damping=0.0, resolution=0.0, stall_torque=1.27,
                  no_load_speed=6.98, bus_time=0.0)
    torque, position = (linear.analyse(p, folder, Hardware.of(p).with_values(servo=s))
                        for s in (None, servo))
    assert position["stable"] and position["delay_steps_stable_up_to"] == torque["delay_steps_stable_up_to"]
    for a, b in ((torque["mimo_disk_margin"]["disk_alpha"], position["mimo_disk_margin"]["disk_alpha"]),
                 (torque["slowest_mode_gains_held_per_s"], position["slowest_mode_gains_held_per_s"]),
                 (torque["loops"]["tau"]["peak_S"], position["loops"]["tau"]["peak_S"])):
        assert b == pytest.approx(a, rel=0.03)
    stiffer = linear.analyse(p, folder, Hardware.of(p).with_values(servo=replace(servo, damping=0.5)))
    assert stiffer["slowest_mode_gains_held_per_s"] < position["slowest_mode_gains_held_per_s"]


def test_the_live_parameter_check_uses_the_tuned_controller():
    """sim/study/linear.py stable_with: with the white-noise tilt ankle-assist stays stable
    across its gains' bounds at scenario 1's [hardware], and the corrected design is not
    stable there to begin with; with the file's MPU-6000 ankle-assist is not stable even at
    its own gains."""
    from sim.study.linear import stable_with

    p = _white()
    ankle = REPO / "generated" / "ankle-assist" / "scenario1"
    rows = {r["name"]: r for r in record_of(ankle).tunables}
    for name in ("k1_a", "k2_a"):
        for bound in ("lo", "hi"):
            assert stable_with(p, ankle, {name: rows[name][bound]})["stable"]
    assert stable_with(p, ankle, {})["slowest_mode_per_s"] == \
        stable_with(p, ankle, {})["design_slowest_mode_per_s"]
    assert not stable_with(p, REPO / "generated" / "corrected" / "scenario1", {})["stable"]
    assert not stable_with(load(PARAMS[0]), ankle, {})["stable"]


def test_the_closed_form_sigma_max_is_the_svds():
    """mu_peak's 2 x 2 sigma_max in closed form, against LAPACK's SVD: well and badly
    conditioned, complex, and with rows or columns scaled by 1e-6 to 1e6 (the D-scalings)."""
    from sim.study.linear import sigma_max_2x2

    rng = np.random.default_rng(7)
    m = rng.normal(size=(4000, 2, 2)) + 1j * rng.normal(size=(4000, 2, 2))
    m[:1000, 1, :] *= 10.0 ** rng.uniform(-6, 6, size=(1000, 1))
    m[1000:2000, :, 0] *= 10.0 ** rng.uniform(-6, 6, size=(1000, 1))
    m[2000:2100, 1] = 3.0 * m[2000:2100, 0]  # singular
    expected = np.linalg.svd(m, compute_uv=False)[:, 0]
    np.testing.assert_allclose(sigma_max_2x2(m), expected, rtol=2e-14, atol=0)


def test_a_design_that_holds_only_without_friction_fails_the_criterion():
    """The gyro LQG designed with the MPU-6000's [lqg] weights for the white-noise tilt: its
    linear loop is stable without friction, and with the cart's friction as a damper it is
    not. Judged by loop_figures alone it would pass; both_regimes refuses it. The same
    weights designed for the MPU-6000 hold in both."""
    from codegen.programs import IMU_MODULE, committed, design
    from derive.lqg import Weights, linear_controller
    from derive.lqg import design as lqg_design

    for model, holds in (("white_tilt", False), ("mpu6000", True)):
        p = load(PARAMS[0]).replace(imu_model=model)
        d = design(p, "gyro-lqg")
        A, B = d.linearisation.A, np.column_stack([d.linearisation.B[:, 0], d.linearisation.B_tau])
        accel = committed(IMU_MODULE).accel_tilt_linear(p.imu_mount_height, p.g)
        ctrl = linear_controller(lqg_design(A, B, p, accel, Weights.of(p)), p.Ts)
        hw = Hardware.of(p)
        assert linear.loop_figures(d.linear_model(), hw, ctrl, p.Ts, delay_limit=False)["stable"]
        judged = linear.both_regimes(d.linear_model(), hw, ctrl, p.Ts, delay_limit=False)
        assert judged["stable"] is holds
        assert judged["regimes"]["no friction"]["stable"]


def test_the_lqg_s_linear_controller_is_what_the_generated_step_computes():
    """derive/lqg.py linear_controller (the design's own statement) against the generated
    Python linearised about the balance point (controller_matrices): the same frequency
    response from the measurements to the commands."""
    from derive.lqg import linear_controller

    p = load(PARAMS[0])
    folder = REPO / "generated" / "gyro-lqg" / "scenario1"
    from codegen.programs import design

    ours = linear_controller(design(p, "gyro-lqg").own_loop.lqg, p.Ts)
    generated = linear.controller_matrices(folder, record_of(folder).y_eq)
    omega = linear.frequencies(p.Ts)[::200]
    responses = [linear.System(Ac, Bc, Cc, Dc, p.Ts).response(omega) for Ac, Bc, Cc, Dc in (ours, generated)]
    np.testing.assert_allclose(responses[0], responses[1], rtol=1e-5, atol=1e-6 * np.abs(responses[0]).max())


def _gyro_lqg(p):
    from codegen.programs import IMU_MODULE, committed, design
    from derive.lqg import Weights, linear_controller
    from derive.lqg import design as lqg_design

    d = design(p, "gyro-lqg")
    A, B = d.linearisation.A, np.column_stack([d.linearisation.B[:, 0], d.linearisation.B_tau])
    accel = committed(IMU_MODULE).accel_tilt_linear(p.imu_mount_height, p.g)
    return d.linear_model(), linear_controller(lqg_design(A, B, p, accel, Weights.of(p)), p.Ts)


def test_the_noise_series_has_the_rms_the_lyapunov_equation_gives():
    p = load(PARAMS[0])
    plant, ctrl = _gyro_lqg(p)
    out = linear.controller_noise_series(plant, Hardware.of(p), ctrl, p.Ts, 20000)
    rms = linear.controller_noise_rms(plant, Hardware.of(p), ctrl, p.Ts)
    # tau decorrelates within a few samples (thousands of independent ones in 200 s); u_c
    # follows the slow cart mode (-0.56 1/s), so 200 s hold about a hundred: ~7 % of spread
    np.testing.assert_allclose(out[:, 1].std(), rms["tau"], rtol=0.02)
    np.testing.assert_allclose(out[:, 0].std(), rms["u_c"], rtol=0.15)


def test_a_torque_rate_weight_makes_the_noise_driven_torque_change_sign_less_often():
    """[lqg] r_dtau weighs tau_k - tau_(k-1) (derive/lqg.py): the IMU's noise then moves the
    torque more slowly, fewer sign changes through the +-0.01 N m band; 0 is the plain LQR."""
    from sim.loop.simulate import SIGN_BAND, sign_changes

    p = load(PARAMS[0])
    counts = []
    for r in (0.0, 5.0):
        plant, ctrl = _gyro_lqg(p.replace(lqg_r_dtau=r))
        out = linear.controller_noise_series(plant, Hardware.of(p), ctrl, p.Ts, 6000)
        counts.append(sign_changes(out[:, 1], SIGN_BAND["tau"]))
    assert counts[1] < 0.5 * counts[0]


def test_a_rate_weight_without_a_delay_ring_is_refused():
    from derive.errors import UserError

    with pytest.raises(UserError, match="delay_steps = 0"):
        _gyro_lqg(load(PARAMS[0]).replace(lqg_r_dtau=1.0, delay_steps=0))
