"""balance identify: the grey-box fit recovers a robot it was not given, with intervals that
hold the truth as often as they say, and writes a parameter file ready for generate."""

import hashlib
import tomllib
from dataclasses import replace

import numpy as np
import pytest
from scipy import sparse

from balance.records import wck_setup
from derive.designs import DEFAULT_DESIGN
from derive.discrete import filter_step_sigma
from derive.errors import UserError
from derive.params import load, rewrite
from sim.ident.experiment import design, run
from sim.ident.identify import (
    CLOSE,
    DEFAULT_FREE,
    SEGMENT,
    WARM_UP,
    WHITE_P,
    Z95,
    identify,
    residual_band,
    residual_tests,
    warnings_of,
    write_identified,
)
from sim.ident.identify_study import SERVO_SEED, SERVO_SHOWCASE, trial
from sim.ident.log import log_of, write_columns
from sim.ident.sources import on_robot
from sim.loop.hardware import Hardware
from sim.loop.simulate import Setup

from ...balance.test_cli import _balance, _one_line
from ...conftest import REPO

PARAMS = REPO / "params" / "scenario1.toml"
# a robot within +-30 % of scenario 1 in every fitted parameter, with one more sample of delay
TRUTH = {"m": 4.6494, "M": 2.37, "y_m": 0.038808, "b": 4.512, "cart_coulomb": 0.6045,
         "theta_bias": 0.004705, "cart_lag": 0.02064, "ankle_lag": 0.01976, "delay_steps": 2}


def _setup() -> Setup:
    return Setup(params=load(PARAMS), generated=REPO / "generated" / DEFAULT_DESIGN / "scenario1",
                 theta0_deg=0.5)


@pytest.fixture(scope="module")
def plan():
    return replace(design(_setup(), DEFAULT_DESIGN, 20.0), duration=20.0)


@pytest.fixture(scope="module")
def fitted(plan):
    """A 20 s log of TRUTH fitted from scenario 1's values, the delay by its profile."""

    log = log_of(run(on_robot(_setup(), TRUTH, seed=3), plan))
    return log, identify(load(PARAMS), log)


@pytest.mark.slow
def test_the_fit_finds_the_robot_and_the_delay_exactly(fitted):
    _, fit = fitted
    assert fit.delay == TRUTH["delay_steps"]
    costs = sorted(fit.delay_costs.values())
    assert costs[1] > 2 * CLOSE * costs[0]  # the next delay is far beyond the profile's rule
    for key in ("m", "M", "y_m", "b"):
        assert fit.estimate[key] == pytest.approx(TRUTH[key], rel=0.05)
    for key in DEFAULT_FREE:  # and each is far closer than 5 %, inside its interval
        lo, hi = fit.interval(key)
        assert lo <= TRUTH[key] <= hi or abs(fit.estimate[key] - TRUTH[key]) < 3 * fit.std[key], key
        # the interval is never narrower than the white residuals' or the segments' sandwich
        assert fit.std[key] >= max(fit.std_noise[key], fit.std_segments[key]) > 0, key


@pytest.mark.slow
def test_the_noise_the_fit_shows_is_the_noise_simulated(fitted):
    _, fit = fitted
    params = load(PARAMS)
    # one sample of the board's filter on the MPU-6000's noise; a segment's first sample,
    # whose tangential acceleration comes from the fitted start, adds about 5 %
    imu = Hardware.of(params).imu
    assert fit.sigma[0] == pytest.approx(filter_step_sigma(imu, params.Ts), rel=0.1)
    assert fit.sigma[1] == pytest.approx(params.encoder_resolution / np.sqrt(12), rel=0.05)


@pytest.mark.slow
def test_a_log_shorter_than_two_segments_is_one_clear_error(fitted):
    log, _ = fitted
    short = {k: v[:WARM_UP + SEGMENT] for k, v in log.items()}
    with pytest.raises(Exception, match="identification needs at least"):
        identify(load(PARAMS), short)


@pytest.mark.slow
def test_the_intervals_hold_the_truth_as_often_as_they_claim(plan):
    """Six seeds, three parameters, fixed delay: the standardised errors (estimate - truth)
    / sigma have a mean square near 1 (intervals neither too narrow nor too wide: 0.1 or 10
    would fail), and at most 3 of the 18 intervals miss. The 50-seed run is
    bench/identify_coverage.py (docs/records/identify-coverage.json)."""
    setup = _setup()
    short = replace(plan, duration=10.0)
    z = []
    for seed in range(6):  # what is not fitted is the file's (else the fit is biased, rightly)
        truth = {k: float(getattr(setup.params, k)) for k in (*DEFAULT_FREE, "delay_steps")}
        truth |= {"m": TRUTH["m"] * (1 + 0.03 * seed), "M": TRUTH["M"], "b": TRUTH["b"]}
        log = log_of(run(on_robot(setup, truth, 100 + seed), short))
        result = trial(setup, truth, log, 100 + seed, free=("m", "M", "b"), delays=range(1, 2))
        for key in ("m", "M", "b"):
            p = result["parameters"][key]
            z.append((p["estimate"] - p["truth"]) / p["std_noise"])
    z = np.array(z)
    assert 0.3 < np.mean(z ** 2) < 3.0, z
    assert np.sum(np.abs(z) > Z95) <= 3, z


@pytest.mark.slow
def test_the_identified_file_loads_and_records_the_log(fitted, tmp_path):
    log, fit = fitted
    log_path = write_columns(tmp_path / "run.csv", log)
    digest = hashlib.sha256(log_path.read_bytes()).hexdigest()
    out = write_identified(fit, PARAMS, tmp_path / "robot.toml", log_path, digest)
    text = out.read_text()
    assert digest in text
    identified = load(out)
    assert identified.m == pytest.approx(fit.estimate["m"], rel=1e-5)
    assert identified.delay_steps == fit.delay
    assert identified.poles == load(PARAMS).poles  # the design is the file's
    lo, hi = fit.interval("M")
    assert f"[{lo:.5g}, {hi:.5g}]" in text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["robot.toml", "run.csv"]  # no part left


def test_rewrite_replaces_adds_and_keeps_the_preset_reachable(tmp_path):
    src = tmp_path / "a" / "robot.toml"
    src.parent.mkdir()
    (src.parent / "servo.toml").write_text("[hardware]\nankle_lag = 0.03\n")
    src.write_text("[robot]\nm = 4.1  # kg\nM = 2.0\n\n[hardware]\npreset = \"servo.toml\"\n")
    out = tmp_path / "b" / "out.toml"
    out.parent.mkdir()
    text = rewrite(src, {"robot.m": (5.5, "kg, fitted"), "robot.b": (3.0, "N s/m"),
                         "hardware.cart_lag": (0.021, "s"), "foot.half_width": (0.05, "m")},
                   ["made by a test"], out)
    data = tomllib.loads(text)
    assert text.startswith("# made by a test\n")
    assert data["robot"] == {"m": 5.5, "M": 2.0, "b": 3.0}
    assert data["hardware"]["cart_lag"] == 0.021
    assert data["foot"] == {"half_width": 0.05}
    assert (out.parent / data["hardware"]["preset"]).resolve() == (src.parent / "servo.toml").resolve()


@pytest.mark.parametrize("argv, message", [
    (["--free", "m,mass"], "--free m,mass: a comma-separated list"),
    (["--free", "m,m"], "--free m,m: a comma-separated list"),
    (["--out", "robot.json"], "the identified parameter file is named .toml"),
    (["--log", "/nonexistent.csv"], "cannot read"),
    (["--max-seconds", "0"], "--max-seconds 0: the fit's time cap is a positive number"),
])
def test_bad_options_are_one_line_and_exit_2(argv, message, tmp_path):
    log = tmp_path / "log.csv"
    log.write_text("t,theta,y,u_c,tau\n0,0,0,0,0\n0.01,0,0,0,0\n")
    args = ["identify", "--params", str(PARAMS), "--log", str(log), *argv]
    assert message in _one_line(_balance(*args), 2)


@pytest.mark.slow
def test_a_parameter_the_log_cannot_pin_down_is_named_with_the_excitation_that_helps(fitted):
    from sim.ident.identify import UNKNOWNS, warnings_of

    _, fit = fitted
    assert warnings_of(fit) == []
    wide = replace(fit, std={**fit.std, "M": 0.2 * fit.estimate["M"]})
    (line,) = warnings_of(wide)
    assert line.startswith("M: the 95 % interval") and UNKNOWNS["M"].helps in line
    corr = fit.correlation.copy()
    i, j = fit.free.index("m"), fit.free.index("y_m")
    corr[i, j] = corr[j, i] = 0.995
    lines = warnings_of(replace(fit, correlation=corr))
    assert any(x.startswith("m: correlated beyond") and "y_m" in x for x in lines)


@pytest.mark.slow
def test_a_log_with_a_fall_is_refused(fitted):
    log, _ = fitted
    fallen = {**log, "theta": np.where(log["t"] >= 2.0, 0.6, log["theta"])}
    with pytest.raises(UserError, match="the log holds a fall at t = 2 s"):
        identify(load(PARAMS), fallen)


def test_an_experiment_the_board_stopped_is_refused_and_force_says_so(fitted):
    """A telemetry log whose board_status shows EXPERIMENT_STOPPED (the plan left its bounds)
    is refused before any fitting; --force fits it, and the fit's warnings carry the refusal."""
    from sim.ident.identify import EXPERIMENT_STOPPED

    log, fit = fitted
    status = np.where(log["t"] >= 5.0, EXPERIMENT_STOPPED, 0).astype(float)
    with pytest.raises(UserError, match=r"the board stopped the experiment at t = 5 s .*--force"):
        identify(load(PARAMS), {**log, "board_status": status})
    forced = replace(fit, forced=("the board stopped the experiment at t = 5 s",))
    assert "--force: the board stopped the experiment at t = 5 s" in warnings_of(forced)


@pytest.mark.slow
def test_the_residuals_of_the_fit_s_own_simulator_are_white(fitted):
    """After the autocorrelation the segments' state fit leaves is taken out, the tilt's and
    the cart's residuals pass the Ljung-Box test, and no command correlates with them beyond
    twice the 95 % band."""
    _, fit = fitted
    tests = residual_tests(fit)
    for channel in ("theta", "y"):
        assert tests[channel]["p_value"] > WHITE_P, channel
        assert max(tests[channel]["max_cross_correlation_u_c"],
                   tests[channel]["max_cross_correlation_tau"]) < 2 * tests[channel]["band_95"]
    assert not any("not white" in w for w in warnings_of(fit))


@pytest.mark.slow
def test_a_body_inertia_the_file_leaves_out_is_found_and_warned(plan, fitted):
    """The paper's point mass against a robot with I_c = 0.01 kg m^2: the fit with I_c held
    at 0 is biased (its intervals miss; the residuals look white), and the second fit with
    I_c freed says so, naming the --free that fits it. The log of the point mass says nothing."""

    robot = on_robot(_setup(), TRUTH, seed=3)
    log = log_of(run(replace(robot, robot={**robot.robot, "I_c": 0.01}), plan))
    fit = identify(load(PARAMS), log)
    assert set(fit.structure) == {"I_c"}
    value, std = fit.structure["I_c"]
    assert abs(value - 0.01) <= Z95 * std
    said = [w for w in warnings_of(fit) if w.startswith("I_c: the log shows")]
    assert said and "--free m,M,y_m,b,cart_coulomb,theta_bias,cart_lag,ankle_lag,I_c" in said[0]
    assert fitted[1].structure == {}
    assert not any(w.startswith("I_c:") for w in warnings_of(fitted[1]))


@pytest.mark.slow
def test_a_vibration_the_model_lacks_makes_the_tilt_residual_coloured_and_warned(fitted):
    """A 7 Hz body vibration of three times the tilt's noise, which no parameter can explain:
    the tilt's residuals fail the Ljung-Box test and the fit says so."""
    log, fit = fitted
    shaken = {**log, "theta": log["theta"] + 3 * fit.sigma[0] * np.sin(2 * np.pi * 7.0 * log["t"])}
    again = identify(load(PARAMS), shaken, delays=range(TRUTH["delay_steps"], TRUTH["delay_steps"] + 1))
    assert residual_tests(again)["theta"]["p_value"] < WHITE_P
    line = next(w for w in warnings_of(again) if w.startswith("theta residual correlated at"))
    lo, hi = residual_band(again, "theta")  # 2 Hz bins: a segment is 50 samples
    assert lo - 2.0 < 7.0 < hi + 2.0, line
    assert f"{lo:.0f}" in line and "--free" in line


def _monte_carlo(rho: float, draws: int = 300, segments: int = 60) -> tuple[float, float]:
    """A regression shaped like the fit's (one shared coefficient on a smooth input, a state
    of each segment's own, 2 SEGMENT rows a segment) with AR(1) noise of unit variance and
    lag-1 correlation rho within each segment: the mean of each covariance's variance
    (white, sandwich) over the draws, against the variance the estimates show."""
    from scipy.sparse.linalg import lsqr

    from sim.ident.identify import _covariances

    rng = np.random.default_rng(0)
    n = 2 * SEGMENT
    t = np.arange(n) / n
    x = np.tile(np.sin(2 * np.pi * t) + 0.3 * np.cos(6 * np.pi * t), segments)
    rows = np.arange(n * segments)
    J = sparse.hstack([sparse.csr_matrix(x[:, None]),
                       sparse.csr_matrix((np.ones(len(rows)), (rows, rows // n)))]).tocsr()
    estimates, white, robust = [], [], []
    for _ in range(draws):
        e = np.empty((segments, n))
        e[:, 0] = rng.standard_normal(segments)
        for k in range(1, n):
            e[:, k] = rho * e[:, k - 1] + np.sqrt(1 - rho ** 2) * rng.standard_normal(segments)
        y = 0.5 * x + e.ravel()
        beta = lsqr(J, y, atol=1e-14, btol=1e-14)[0]
        w, s = _covariances(J, y - J @ beta, 1)
        estimates.append(beta[0])
        white.append(w[0, 0])
        robust.append(s[0, 0])
    spread = float(np.var(estimates))
    return float(np.mean(white)) / spread, float(np.mean(robust)) / spread


def test_the_segments_sandwich_is_right_however_the_residuals_are_correlated():
    """Over 300 draws (a variance known to +-8 %): with white noise both covariances give
    the estimates' spread (measured 1.005 and 1.009 of it); with a lag-1 correlation of 0.9
    within each segment the white one is 14 times too small (0.071) and the sandwich still
    gives it (0.999), as the fit's intervals need where a mode or an actuator the model
    lacks colours the residuals."""
    white, robust = _monte_carlo(0.0)
    assert 0.85 < white < 1.18 and 0.85 < robust < 1.18
    white, robust = _monte_carlo(0.9)
    assert white < 0.2
    assert 0.85 < robust < 1.18


@pytest.mark.slow
def test_a_log_with_gaps_is_fitted_on_the_segments_clear_of_them(fitted):
    """Telemetry frames lost in three places (1, 5 and 30 samples): the log is cut around
    them, the fit uses the segments clear of them, finds what the whole log finds within
    its intervals, and says what it left out."""
    log, whole = fitted
    keep = np.ones(len(log["t"]), dtype=bool)
    for start, count in ((333, 1), (777, 5), (1400, 30)):
        keep[start:start + count] = False
    fit = identify(load(PARAMS), {k: v[keep] for k, v in log.items()},
                   delays=range(whole.delay, whole.delay + 1))
    assert fit.lost == (36, 3)
    assert whole.segments - 6 <= fit.segments < whole.segments
    for key in ("m", "M", "y_m", "b"):
        assert abs(fit.estimate[key] - whole.estimate[key]) < Z95 * whole.std_noise[key] * 2, key
    assert any("lacks 36 samples in 3 gaps" in w for w in warnings_of(fit))


@pytest.mark.slow
def test_the_time_cap_stops_the_fit_and_says_what_did_not_converge(fitted):
    """A cap already past when the fit starts: every stage returns where it began, and the
    first warning names the stage the cap stopped and what to do."""
    from sim.ident.identify import Budget

    log, _ = fitted
    lines: list[str] = []
    fit = identify(load(PARAMS), log, budget=Budget(seconds=0.0, progress=lines.append))
    assert not fit.converged and fit.stopped == "delay profile, delay 0"
    said = warnings_of(fit)[0]
    assert said.startswith(f"the fit did not converge: its time cap stopped it in the fit of {fit.stopped}")
    assert "--max-seconds" in said
    assert all(line.startswith("identify: ") for line in lines)


# A position-servo ankle (issue 36 section 3): the wCK-1413 preset on scenario 1
SERVO_TRUTH = SERVO_SHOWCASE["S"]


@pytest.fixture(scope="module")
def servo_fitted(tmp_path_factory):
    setup = wck_setup(tmp_path_factory.mktemp("wck"), theta0_deg=0.5)
    plan = replace(design(setup, DEFAULT_DESIGN, 20.0), duration=20.0)
    result = run(on_robot(setup, SERVO_TRUTH, seed=SERVO_SEED), plan)
    assert not result.fell[0]
    log = log_of(result)
    return setup, log, identify(setup.params, log)


@pytest.mark.slow
def test_a_position_servo_is_fitted_with_its_stiffness_and_damping(servo_fitted):
    """The log carries the position the servo's driver commanded from, so the fit replays the
    servo's command and frees its stiffness and damping: the robot within 1 %, the delay
    exact, the stiffness within 1 %, and every interval holding the truth. The damping is the
    loosest (the tilt rate is small), and the fit says so."""
    setup, log, fit = servo_fitted
    assert set(fit.free) == {*DEFAULT_FREE, "servo_stiffness", "servo_damping"}
    assert fit.delay == SERVO_TRUTH["delay_steps"]
    for key in ("m", "M", "y_m", "b", "servo_stiffness"):
        assert fit.estimate[key] == pytest.approx(SERVO_TRUTH[key], rel=0.01), key
    missed = [k for k in fit.free if not fit.interval(k)[0] <= SERVO_TRUTH[k] <= fit.interval(k)[1]]
    assert not missed, [(k, fit.interval(k), SERVO_TRUTH[k]) for k in missed]
    assert any(w.startswith("servo_damping: the 95 % interval") for w in warnings_of(fit))


@pytest.mark.slow
def test_a_fit_the_servos_stall_limit_keeps_from_converging_says_so(servo_fitted, fitted):
    """The servo's stall limit clips its torque on a few samples of this log (1.9 %), where the
    cost has kinks: a fit that ends unconverged names that, not a start far from the robot. A
    torque ankle clips nothing."""
    from sim.ident.identify import servo_clipped

    _, _, fit = servo_fitted
    assert 0.005 < servo_clipped(fit) < 0.05
    if not fit.converged:
        assert "the servo's stall limit clips its torque on 1.9 %" in warnings_of(fit)[0]
    assert servo_clipped(fitted[1]) == 0.0


@pytest.mark.slow
def test_a_position_servo_log_without_the_servo_position_is_refused(servo_fitted):
    setup, log, _ = servo_fitted
    plain = {k: v for k, v in log.items() if k != "servo_position"}
    with pytest.raises(UserError, match="the log has no servo_position column"):
        identify(setup.params, plain)


@pytest.mark.slow
def test_servo_keys_on_a_torque_ankle_are_refused(fitted):
    log, _ = fitted
    with pytest.raises(UserError, match="--free servo_damping: .* has no position servo"):
        identify(load(PARAMS), log, ("m", "servo_damping"))


@pytest.mark.parametrize("delay", [0, 2])
def test_the_compiled_warm_up_is_the_numpy_warm_up_bit_for_bit(fitted, delay, monkeypatch):
    """identify's warm-up of the actuators' lags before each segment, in sim/loop/csrc/hold.c,
    against its numpy reference (BALANCE_HOLD=numpy): every branch (lags zero and short, slew
    limits finite and not, a gap's NaNs) and the same bits."""
    from sim.ident.identify import WARM_UP, _warm_up, lags_of
    from sim.loop import hold

    log, fit = fitted
    starts = fit.prob.starts
    n = len(starts)
    rng = np.random.default_rng(delay)
    hw = {"cart_lag": np.where(rng.random(n) < 0.3, 0.0, rng.uniform(4e-4, 0.05, n)),
          "ankle_lag": np.where(rng.random(n) < 0.3, 0.0, rng.uniform(4e-4, 0.05, n)),
          "ankle_rate_max": np.where(rng.random(n) < 0.5, np.inf, rng.uniform(1.0, 60.0, n)),
          "theta_lag": np.full(n, 0.0048)}
    tau = log["tau"].copy()
    tau[starts[3] - WARM_UP // 2] = np.nan
    held = np.full(n, fit.prob.params.Ts)
    assert hold.library() is not None
    compiled = _warm_up(starts, log["u_c"], tau, delay, lags_of(hw)[:2], hw, held)
    monkeypatch.setenv("BALANCE_HOLD", "numpy")
    hold.library.cache_clear()
    try:
        reference = _warm_up(starts, log["u_c"], tau, delay, lags_of(hw)[:2], hw, held)
    finally:
        hold.library.cache_clear()
    assert np.array_equal(compiled, reference)


def test_a_segment_starts_the_imus_lag_on_its_path():
    """The IMU's lagged tilt and rate at a segment's start (_lags_on_track), from the state,
    the applied force and torque and the commands alone, against the hold's own lag after
    0.3 s under those commands (1.5 N, 0.2 N m): the second-order start is 16 times nearer
    the lagged rate than the first-order one (3.1e-6 against 4.9e-5 rad/s), and 120 times
    nearer the lagged tilt (2.4e-7 against 2.9e-5 rad)."""
    from sim.ident.identify import _lags_on_track, nominal_values
    from sim.loop.hardware import KEYS as HARDWARE_KEYS
    from sim.loop.plant import ROBOT_KEYS, Plant
    from sim.loop.simulate import Z_IMU, Z_IMU_RATE, hardware_rates, hold_stepper, lags_of

    params = load(PARAMS)
    runs = {k: np.full(1, v) for k, v in nominal_values(params).items()}
    hw = {k: runs[k] for k in HARDWARE_KEYS}
    plant = Plant("derived", {k: runs[k] for k in ROBOT_KEYS})
    step, commands = hold_stepper(plant, hw), (np.array([1.5]), np.array([0.2]))
    z = np.array([[0.01, 0.0, 0.05, 0.0, 0.0, 0.0, 0.01, 0.0]])
    for _ in range(30):
        z, _ = step(z, commands, np.full(1, params.Ts))
    start = _lags_on_track(z[:, :4], z[:, 4:6], plant, hw, commands, None)
    theta_dd = hardware_rates(z, plant, hw, commands, 0.0, 0.0, lags_of(hw), None)[0, 1]
    lag = float(hw["theta_lag"][0])
    rate_error = abs(start[0, Z_IMU_RATE] - z[0, Z_IMU_RATE])
    tilt_error = abs(start[0, Z_IMU] - z[0, Z_IMU])
    assert rate_error < 1e-5 and rate_error < 0.1 * abs(z[0, 1] - lag * theta_dd - z[0, Z_IMU_RATE])
    assert tilt_error < 1e-6 and tilt_error < 0.1 * abs(z[0, 0] - lag * z[0, 1] - z[0, Z_IMU])


def test_the_tilt_is_compared_from_one_imu_lag_after_a_segments_start():
    from sim.ident.identify import problem, tilt_settle

    assert [tilt_settle(lag, 0.01) for lag in (0.0, 0.0048, 0.01, 0.015)] == [0, 1, 1, 2]
    params = load(PARAMS)
    assert Hardware.of(params).theta_lag == pytest.approx(0.0048)
    n = WARM_UP + 3 * SEGMENT
    log = {k: np.zeros(n) for k in ("theta", "y", "u_c", "tau")} | {"t": 0.01 * np.arange(n)}
    prob = problem(params, log, DEFAULT_FREE)
    assert (prob.first_compared("theta"), prob.first_compared("y")) == (1, 0)


@pytest.mark.parametrize("imu_lag", ["file", "none"])
@pytest.mark.parametrize("ankle", ["torque", "position"])
def test_variants_alike_share_one_integration_with_the_bits_of_each_alone(ankle, imu_lag, request):
    """predict integrates once the variants alike in what the warm-up and the hold read (a
    Jacobian's column for the tilt's bias shares its centre's path, and the centre was just
    evaluated): with every key identify can free, the residuals and every Jacobian column
    are the bits of predicting each variant alone. Without an IMU lag (white_tilt's tilt) a
    segment's start is the same for every variant, so only what the hold reads tells them
    apart."""
    from sim.ident.identify import (
        SERVO_FREE,
        UNKNOWNS,
        Residuals,
        _initial_states,
        predict,
        problem,
    )

    # only the fit this case needs (a module's fixture is made in every worker that asks)
    log, fit = (request.getfixturevalue("fitted") if ankle == "torque"
                else request.getfixturevalue("servo_fitted")[1:])
    free = tuple(k for k in UNKNOWNS if ankle == "position" or k not in SERVO_FREE)
    prob = problem(fit.prob.params, log, free)
    prob.sigma = fit.prob.sigma
    if imu_lag == "none":  # white_tilt's tilt, unlagged
        prob = replace(prob, imu=None, nominal=prob.nominal | {"theta_lag": 0.0}, tilt_from=0)
    g, ns, segs = prob.n_free, prob.n_states, len(prob.starts)
    x = np.r_[np.random.default_rng(1).uniform(-0.2, 0.2, g), _initial_states(prob).ravel()]
    res = Residuals(prob, fit.delay)

    def alone(v: np.ndarray) -> np.ndarray:
        values, states = res._split(v)
        return res._weighted(*predict(prob, [values], states, fit.delay))

    centre = res(x)
    J = res.jacobian(x).toarray()
    assert centre.tobytes() == alone(x).tobytes()
    step = 1e-6
    for i in range(g):
        v = x.copy()
        v[i] += step
        assert ((alone(v) - centre) / step).tobytes() == J[:, i].tobytes(), free[i]
    rows = 2 * SEGMENT
    for c in range(ns):
        v = x.copy()
        v[g + c::ns] += step
        column = (alone(v) - centre) / step
        own = [J[s * rows:(s + 1) * rows, g + ns * s + c] for s in range(segs)]
        assert column.tobytes() == np.concatenate(own).tobytes(), c
