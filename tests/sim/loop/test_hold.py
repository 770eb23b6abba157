"""The compiled hold step (sim/loop/hold.py, sim/loop/csrc/hold.c) against sim/loop/simulate.py hold_step,
the numpy reference it replaces: the same bits wherever no tanh is taken, and within the
last place of numpy's tanh where the cart's Coulomb friction is on."""

from pathlib import Path

import numpy as np
import pytest

from derive.params import load
from sim.loop import hold
from sim.loop.hardware import Hardware, Servo
from sim.loop.plant import ROBOT_KEYS, Plant
from sim.loop.simulate import SUBSTEPS, Setup, hold_step, hold_stepper, lags_of, simulate

from ...conftest import PARAMS, REPO

WCK = Servo(stiffness=17.0, damping=0.05, resolution=0.0185, stall_torque=1.27, no_load_speed=6.98,
            bus_time=0.001)
N = 64
# a servo of its own on every run (a fit's variants, a robot drawn from a fit): the driver's k
# stays the file's
PER_RUN = WCK.with_values(**{f"servo_{k}": getattr(WCK, k) * np.random.default_rng(5).uniform(0.5, 2.0, N)
                             for k in ("stiffness", "damping", "stall_torque", "no_load_speed")})


def _robot(n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    p = load(PARAMS[0])
    return {k: getattr(p, k) * rng.uniform(0.7, 1.3, n) for k in ROBOT_KEYS}


def _hardware(n: int, rng: np.random.Generator, coulomb: bool) -> dict[str, np.ndarray]:
    """Per-run hardware with every branch taken: lags zero on some runs, slew limits finite
    on some and infinite on others."""
    def some_zero(scale: float) -> np.ndarray:
        return np.where(rng.random(n) < 0.3, 0.0, rng.uniform(0.2, 2.0, n) * scale)

    return {"cart_lag": some_zero(0.02), "ankle_lag": some_zero(0.02), "theta_lag": some_zero(0.005),
            "ankle_rate_max": np.where(rng.random(n) < 0.5, np.inf, rng.uniform(1.0, 60.0, n)),
            "cart_coulomb": rng.uniform(0.0, 1.0, n) * coulomb}


def _inputs(n: int, rng: np.random.Generator) -> tuple:
    y_dot = rng.normal(0, 0.3, n) * rng.choice([1e-2, 1.0], n)
    z = np.column_stack([rng.normal(0, 0.2, n), rng.normal(0, 1.0, n), rng.uniform(0, 0.15, n),
                         y_dot, rng.normal(0, 5, n), rng.normal(0, 1, n), rng.normal(0, 0.2, n),
                         rng.normal(0, 1.0, n)])
    z[3, 0] = np.nan  # a run gone non-finite stays non-finite, as in numpy
    commands = (rng.normal(0, 10, n), rng.normal(0, 1.5, n))
    return z, commands, np.full(n, 0.01) + rng.uniform(-0.004, 0.004, n)


def _both(model: str, servo: Servo | None, coulomb: bool, push: object, disturbance: object,
          seed: int) -> tuple:
    rng = np.random.default_rng(seed)
    robot, hw = _robot(N, rng), _hardware(N, rng, coulomb)
    plant = Plant(model, robot)
    z, commands, held = _inputs(N, rng)
    z_numpy, z_compiled = z.copy(), z.copy()
    step = hold.CompiledHold(hold.library(), model, robot, hw, servo, N, SUBSTEPS)
    expected = hold_step(z_numpy, plant, hw, lags_of(hw), commands, held, push, disturbance, servo)
    got = step(z_compiled, commands, held, push, disturbance)
    return (z_numpy, *expected), (z_compiled, *got)


@pytest.mark.parametrize("model", ["paper", "derived"])
@pytest.mark.parametrize("servo", [None, WCK, PER_RUN], ids=["torque", "servo", "servo-per-run"])
@pytest.mark.parametrize("seed", range(3))
def test_the_compiled_step_is_the_numpy_step_bit_for_bit(model, servo, seed):
    rng = np.random.default_rng(100 + seed)
    push, disturbance = rng.normal(0, 0.5, N), 0.3
    expected, got = _both(model, servo, False, push, disturbance, seed)
    for name, a, b in zip(("z at the sample", "z after the hold", "peak |tau|"), expected, got,
                          strict=True):
        assert np.array_equal(a, b, equal_nan=True), name
    assert np.isnan(got[1][3, 0]) and np.isfinite(np.delete(got[1], 3, axis=0)).all()


@pytest.mark.parametrize("model", ["paper", "derived"])
def test_with_coulomb_friction_only_numpys_tanh_differs_in_the_last_place(model):
    expected, got = _both(model, None, True, 0.0, np.linspace(-1, 1, N), seed=7)
    finite = np.isfinite(expected[1])
    assert np.array_equal(np.isfinite(got[1]), finite)
    # the cart slow enough on half the runs that tanh(y_dot / 5 mm/s) is not yet +-1; one
    # hold carries its last-place difference (2.2e-16 relative) through a 0.01 s step
    assert np.allclose(got[1][finite], expected[1][finite], rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize("imu", ["white_tilt", "mpu6000"])
def test_a_closed_loop_run_is_the_same_compiled_or_not(monkeypatch, imu):
    """With the MPU-6000 the readings are rounded to counts, where tanh's last-place
    difference could flip one: that run is without Coulomb friction, and bit-exact."""
    p = load(PARAMS[0]).replace(imu_model=imu)
    hardware = Hardware.of(p)
    if imu == "mpu6000":
        hardware = hardware.with_values(cart_coulomb=0.0)
    setup = Setup(p, REPO / "generated" / "ankle-assist" / "scenario1", runs=4,
                  noise_theta_deg=0.1, duration=3.0, hardware=hardware)
    compiled = simulate(setup)
    monkeypatch.setenv("BALANCE_HOLD", "numpy")
    hold.library.cache_clear()
    try:
        reference = simulate(setup)
    finally:
        hold.library.cache_clear()
    assert np.array_equal(compiled.fell, reference.fell)
    if imu == "mpu6000":
        assert np.array_equal(compiled.theta, reference.theta)
        assert np.array_equal(compiled.u_c, reference.u_c)
    else:
        assert np.allclose(compiled.theta, reference.theta, rtol=0, atol=1e-13)
        assert np.allclose(compiled.u_c, reference.u_c, rtol=0, atol=1e-11)


def test_balance_hold_numpy_selects_the_reference(monkeypatch):
    rng = np.random.default_rng(0)
    hw = _hardware(3, rng, True)
    plant = Plant("derived", _robot(3, rng))
    assert isinstance(hold_stepper(plant, hw), hold.CompiledHold)
    monkeypatch.setenv("BALANCE_HOLD", "numpy")
    hold.library.cache_clear()
    try:
        assert not isinstance(hold_stepper(plant, hw), hold.CompiledHold)
    finally:
        hold.library.cache_clear()


def test_the_library_is_built_from_the_committed_plant_c():
    names = {path.name for path in hold._sources()}
    assert {"hold.c", "plant_derived.c", "plant_paper.c", "plant_derived.h"} <= names
    assert all(Path(REPO / "generated" / "program" / n).exists() for n in names if n != "hold.c")


def test_a_lag_short_against_the_step_takes_more_steps_and_decays_as_it_should():
    """A 1 ms cart lag over a 10 ms hold: 8 RK4 steps, and the applied force is the exact
    first-order response to within 1e-4 of the command (at 2 steps, RK4 diverged there);
    a run's steps follow its own lags, not its batch-mates'."""
    from sim.loop.hardware import shortest_lag, substeps

    hw = {"cart_lag": np.array([1e-3, 0.02]), "ankle_lag": np.array([0.02, 0.02]),
          "theta_lag": np.array([0.0048, 0.0048]), "ankle_rate_max": np.full(2, np.inf),
          "cart_coulomb": np.zeros(2)}
    held = np.full(2, 0.01)
    assert substeps(SUBSTEPS, shortest_lag(hw), held).tolist() == [8, 2]
    robot = {k: np.full(2, v) for k, v in _robot(1, np.random.default_rng(0)).items()}
    z = np.zeros((2, 8))
    z[:, 2] = 0.1
    for step in (hold.CompiledHold(hold.library(), "derived", robot, hw, None, 2, SUBSTEPS),
                 lambda z, c, h: hold_step(z, Plant("derived", robot), hw, lags_of(hw), c, h)):
        z_new, _ = step(z.copy(), (np.ones(2), np.zeros(2)), held)
        exact = 1.0 - np.exp(-held / hw["cart_lag"])
        np.testing.assert_allclose(z_new[:, 4], exact, atol=1e-4)


@pytest.mark.parametrize("servo", [None, WCK], ids=["torque", "servo"])
def test_a_path_is_the_step_sample_after_sample_on_any_number_of_threads(monkeypatch, servo):
    """CompiledHold.path over 30 samples of 1000 runs against the step called sample after
    sample, and the warm-up, on one thread and on 2, 3 and 7 (sim/loop/hold.py threads, from
    OMP_NUM_THREADS): the same bytes, the NaN run included."""
    from sim.loop.hardware import shortest_lag, substeps

    rng = np.random.default_rng(11)
    n, samples = 1000, 30
    robot, hw = _robot(n, rng), _hardware(n, rng, True)
    z, _, held = _inputs(n, rng)
    u, ankle = rng.normal(0, 10, (samples - 1, n)), rng.normal(0, 1.5, (samples - 1, n))
    logged_u, logged_tau = rng.normal(0, 10, 600), rng.normal(0, 1.5, 600)
    logged_u[[40, 41, 300]] = np.nan
    first, steps = rng.integers(0, 560, n), substeps(SUBSTEPS, shortest_lag(hw), held)

    def stepper() -> hold.CompiledHold:
        return hold.CompiledHold(hold.library(), "derived", robot, hw, servo, n, SUBSTEPS)

    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    step, at, expected = stepper(), z.copy(), []
    for j in range(samples - 1):
        expected.append(at.copy())
        at, _ = step(at, (u[j], ankle[j]), held)
    expected = np.stack([*expected, at])
    assert np.isfinite(expected).sum() > 0.99 * expected.size
    warm = hold.warm_up(hold.library(), first, 20, 2, logged_u, logged_tau, hw, held, steps)
    for threads in (1, 2, 3, 7):
        monkeypatch.setenv("OMP_NUM_THREADS", str(threads))
        assert hold.threads() == threads
        assert stepper().path(z, u, ankle, held).tobytes() == expected.tobytes()
        again = hold.warm_up(hold.library(), first, 20, 2, logged_u, logged_tau, hw, held, steps)
        assert again.tobytes() == warm.tobytes()
