import numpy as np
import pytest

from codegen.generate import generate_params
from derive.designs import DEFAULT_DESIGN
from derive.params import load
from derive.safety import FALL_REASONS, TIP_TIME_S, samples
from sim.loop.hardware import Hardware
from sim.loop.simulate import Setup, simulate
from sim.study.noise_study import Study, noise_study
from sim.study.sweep import KINDS, recoverable_tilt, robustness

from ...conftest import PARAMS, REPO

DEFAULT = REPO / "generated" / DEFAULT_DESIGN / "scenario1"


def _setup(**kw) -> Setup:
    return Setup(params=load(PARAMS[0]), generated=DEFAULT, **kw)


def test_robustness_report_has_every_kind():
    report = robustness(_setup(duration=3.0), runs=3, seed=1)
    assert list(report["kinds"]) == list(KINDS)
    for entry in report["kinds"].values():
        assert 0.0 <= entry["success_rate"] <= 1.0
        assert set(entry["fall_reasons"]) == set(FALL_REASONS)


def test_a_push_moves_the_robot():
    calm = simulate(_setup(duration=3.0))
    pushed = simulate(_setup(duration=3.0, pushes=np.array([[1.0, 0.1, 5.0]])))
    before = slice(0, 100)
    assert np.array_equal(calm.theta[before], pushed.theta[before])
    assert np.abs(pushed.theta[150:] - calm.theta[150:]).max() > 1e-3


def test_jitter_changes_the_run_but_not_the_outcome():
    jittered = simulate(_setup(duration=3.0, jitter=1e-3))
    calm = simulate(_setup(duration=3.0))
    assert not jittered.fell[0] and not np.array_equal(jittered.theta, calm.theta)


def test_projection_bounds_the_gain_the_plain_law_lets_drift():
    """Issue 6's mechanism at CI size: a k_x2 bound of 0.05 about its matching value holds
    under noise and a constant force; the plain Eq. 37 law passes it (drift ~27/h). On
    ankle-assist, whose cart loop adapts, with the white-noise tilt the study was made on."""
    p = load(PARAMS[0]).replace(gain_bounds=(60.0, 0.05, 60.0), imu_model="white_tilt")
    out = noise_study(Study(params=p, duration=20.0, design="ankle-assist"), parallel=False)
    assert out["robust"]["max_gain_offset"]["k_x2"] <= 0.05 + 1e-9
    assert out["plain"]["max_gain_offset"]["k_x2"] > 0.1
    assert not out["robust"]["fell"] and not out["plain"]["fell"]


@pytest.mark.parametrize("design_name, loop, expected", [
    ("paper", "coupled", (0.0, 0.0)), ("corrected", "coupled", (0.0, 0.0)),
    ("ankle-assist", "coupled", (3.0, 4.0))])
def test_recoverable_tilt_of_every_design(design_name, loop, expected):
    """Measured on the default hardware, 12-point grid to 8 degrees, 10 s: the cart-only
    designs fall from the grid's smallest tilt (0.001 degree); ankle-assist recovers 3.3."""
    folder = REPO / "generated" / design_name / "scenario1"
    setup = Setup(params=load(PARAMS[0]), generated=folder, loop=loop)
    result = recoverable_tilt(setup, runs=12, largest_deg=8.0)
    assert expected[0] <= result["recoverable_tilt_deg"] <= expected[1], result


def test_foot_tipping_is_reported(tmp_path):
    """A clamp at the whole sole (cop_margin = 1) on a robot 30 % lighter than designed: the
    first samples' tau = -K_a1 * 2 degrees = 2.19 N m exceeds its sole's 1.68 N m for longer
    than TIP_TIME_S (derive/safety.py), so the foot tips. 20 % lighter, it is back inside the
    sole within TIP_TIME_S on ideal hardware (on the default hardware it tips at 0.1 s)."""
    p = load(PARAMS[0]).replace(cop_margin=1.0)
    folder = generate_params([p], tmp_path, ("ankle-assist",))[0]
    result = simulate(Setup(params=p, generated=folder, runs=2, duration=1.0,
                            robot={"m": np.array([0.7, 1.0]) * p.m, "M": np.array([0.7, 1.0]) * p.M},
                            hardware=Hardware.ideal()))
    assert result.fall_reason == ["tipping_onset", None]
    assert result.t_fall[0] == pytest.approx(0.01 * (samples(TIP_TIME_S, p.Ts) + 1))


@pytest.mark.slow
def test_robustness_floor_of_the_default_design():
    """Seeded: 8 runs per kind, 10 s from 2 degrees on the default hardware."""
    report = robustness(_setup(), runs=8, seed=3)
    rates = {name: entry["success_rate"] for name, entry in report["kinds"].items()}
    assert all(rate == 1.0 for rate in rates.values()), rates


def test_push_recovery_brackets_the_impulse_that_fells_the_robot():
    """The impulse push_recovery reports stands; a little more, in the same direction, falls."""
    from sim.study.sweep import _pushed, push_recovery

    r = push_recovery(_setup())
    setup = _setup()
    for key, sign in (("toward_cart_Ns", 1.0), ("away_from_cart_Ns", -1.0)):
        assert 0.0 < r[key] < r["search_bound_Ns"]
        assert list(_pushed(setup, sign * np.array([r[key], r[key] + 0.05]))) == [True, False]


@pytest.mark.slow
def test_standing_range_brackets_the_edges():
    """Inside the reported interval the robot stands; one resolution beyond each edge it falls."""
    from dataclasses import replace

    from sim.study.sweep import standing_range

    setup = Setup(params=load(PARAMS[0]), generated=REPO / "generated" / "ankle-assist" / "scenario1",
                  duration=4.0)
    r = standing_range(setup)
    (lo, hi), (d_lo, d_hi) = r["stands"], r["resolution"]
    assert lo < r["nominal"] < hi and 0 < d_lo < 0.01 * r["nominal"]
    masses = np.array([lo, hi, lo - d_lo, hi + d_hi])
    result = simulate(replace(setup, runs=4, robot={"m": masses}, run_seeds=np.zeros(4, dtype=int)))
    assert result.fell.tolist() == [False, False, True, True]


def _without_memory(result: dict) -> dict:
    return {k: v for k, v in result.items() if k != "peak_rss_bytes"}


@pytest.mark.slow
def test_worker_processes_give_the_serial_runs():
    from sim.study.sweep import sweep

    setup = _setup(duration=1.0)
    serial = sweep(setup, 4500, seed=3)
    assert _without_memory(sweep(setup, 4500, seed=3, workers=2)) == _without_memory(serial)


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    # a free port for the dashboard: each test worker may start its own cluster
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as c:
        yield c


@pytest.mark.slow
def test_a_dask_cluster_gives_the_serial_runs(cluster):
    from sim.study.sweep import Gaussian, sweep

    setup = _setup(duration=1.0)
    assert _without_memory(sweep(setup, 4500, seed=3, scheduler=cluster.scheduler_address)) \
        == _without_memory(sweep(setup, 4500, seed=3))
    drawn = Gaussian(("m", "cart_lag"), (4.0, 0.02), ((0.04, 0.0), (0.0, 1e-6)), (0.0, 2e-3))
    assert _without_memory(sweep(setup, 2100, seed=1, drawer=drawn,
                                 scheduler=cluster.scheduler_address)) \
        == _without_memory(sweep(setup, 2100, seed=1, drawer=drawn))


@pytest.mark.slow
def test_peak_memory_per_worker_stays_flat_from_1e4_to_1e5_runs(cluster):
    """Each worker's peak resident memory after 10^5 runs is that after 10^4: a chunk's
    working set (1 s runs: about 30 MB) is freed, and nothing accumulates per run."""
    from sim.study.sweep import sweep

    setup = _setup(duration=1.0)
    small = sweep(setup, 10_000, seed=5, scheduler=cluster.scheduler_address)["peak_rss_bytes"]
    large = sweep(setup, 100_000, seed=6, scheduler=cluster.scheduler_address)["peak_rss_bytes"]
    assert large <= 1.10 * small, (small, large)


def test_a_gaussian_draw_keeps_the_physical_bounds():
    from sim.study.sweep import Gaussian, draw

    drawn = Gaussian(("m", "cart_lag"), (4.0, 0.002), ((1.0, 0.0), (0.0, 1e-4)), (0.5, 1e-3))
    d = draw(_setup(), 5000, seed=2, drawer=drawn)
    assert d.robot["m"].min() >= 0.5 and d.hardware.cart_lag.min() >= 1e-3
    assert np.std(d.robot["m"]) == pytest.approx(1.0, rel=0.1)
    assert d.hardware.cart_coulomb == load(PARAMS[0]).cart_coulomb  # the rest is the file's
