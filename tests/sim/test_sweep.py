import numpy as np

from derive.params import load
from sim.noise_study import Study, noise_study
from sim.simulate import Setup, simulate
from sim.sweep import KINDS, recoverable_tilt, robustness

from ..conftest import PARAMS, REPO

ANKLE = REPO / "generated" / "ankle-assist" / "scenario1"


def _setup(**kw) -> Setup:
    return Setup(params=load(PARAMS[0]), generated=ANKLE, **kw)


def test_robustness_report_has_every_kind():
    report = robustness(_setup(duration=3.0), runs=3, seed=1)
    assert list(report["kinds"]) == list(KINDS)
    for entry in report["kinds"].values():
        assert 0.0 <= entry["success_rate"] <= 1.0
        assert set(entry["fall_reasons"]) == {"theta", "cart_travel", "foot_tipping"}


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


def test_recoverable_tilt_of_the_ankle_design_covers_two_degrees():
    result = recoverable_tilt(_setup(duration=4.0), runs=12, largest_deg=8.0)
    assert result["recoverable_tilt_deg"] >= 2.0


def test_projection_bounds_the_gain_the_plain_law_lets_drift():
    """Issue 6's mechanism at CI size: a k_x2 bound of 0.05 about its matching value holds
    under noise and a constant force; the plain Eq. 37 law passes it (drift ~27/h)."""
    p = load(PARAMS[0]).replace(gain_bounds=(60.0, 0.05, 60.0))
    out = noise_study(Study(params=p, duration=20.0), parallel=False)
    assert out["robust"]["max_gain_offset"]["k_x2"] <= 0.05 + 1e-9
    assert out["plain"]["max_gain_offset"]["k_x2"] > 0.1
    assert not out["robust"]["fell"] and not out["plain"]["fell"]
