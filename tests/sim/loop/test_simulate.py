import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from derive.designs import DESIGNS, spec
from derive.params import load
from sim.loop.hardware import Hardware
from sim.loop.simulate import Setup, simulate, summary

from ...conftest import PARAMS, REPO

GOLDEN = Path(__file__).parent / "golden" / "scenario1_cascade_paper.csv"
COLUMNS = ("t", "theta", "X1", "y", "y_ref", "u_c")


def _scenario1(**kw) -> Setup:
    return Setup(params=load(PARAMS[0]), generated=REPO / "generated" / "paper" / "scenario1", **kw)


def test_golden_cascade_run(update_golden):
    """A functional change indicator: the scenario-1 cascade on the paper plant, every 0.1 s."""
    r = simulate(_scenario1(plant="paper", loop="cascade", duration=3.0))
    rows = np.column_stack([getattr(r, c)[:, 0] if c != "t" else r.t for c in COLUMNS])[::10]
    if update_golden:
        GOLDEN.parent.mkdir(parents=True, exist_ok=True)
        with GOLDEN.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(COLUMNS)
            w.writerows([[f"{v:.12e}" for v in row] for row in rows])
    with GOLDEN.open() as fh:
        data = list(csv.reader(fh))
    assert tuple(data[0]) == COLUMNS
    golden = np.array(data[1:], dtype=float)
    np.testing.assert_allclose(rows, golden, rtol=1e-8, atol=1e-12)


def test_vectorised_runs_match_single_runs():
    """On the default hardware, noise included: each run draws from its own stream."""
    theta0 = np.deg2rad([1.0, 2.0, -1.5])
    many = simulate(_scenario1(plant="derived", loop="coupled", duration=1.0, runs=3, theta0=theta0,
                               jitter=1e-3))
    for i, th in enumerate(theta0):
        one = simulate(_scenario1(plant="derived", loop="coupled", duration=1.0, theta0=[th],
                                  jitter=1e-3, run_seeds=np.array([i])))
        np.testing.assert_allclose(many.theta[:, i], one.theta[:, 0], rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("plant", ["paper", "derived"])
def test_published_controller_does_not_hold_the_robot_coupled(plant):
    """Reported as found: the paper's controller on the real (coupled) loop."""
    s = summary(simulate(_scenario1(plant=plant, loop="coupled", duration=5.0)))
    assert s["fell"] is True and s["t_fall"] < 5.0


@pytest.mark.slow
def test_cascade_regulates_x1_when_the_cart_is_unconstrained(tmp_path):
    """The paper's own claim holds in its own cascade once saturation is out of the way."""
    wide = tmp_path / "wide.toml"
    text = PARAMS[0].read_text().replace("y_min = 0.0 ", "y_min = -5.0 ")
    wide.write_text(text.replace("y_max = 0.15", "y_max = 5.0").replace("F_max = 20.0", "F_max = 2000.0"))
    generated = tmp_path / "generated"
    subprocess.run([sys.executable, "-m", "balance", "generate", "--params", str(wide), "--design",
                    "paper", "--out", str(generated)], capture_output=True, text=True, cwd=REPO,
                   check=True)
    s = summary(simulate(Setup(params=load(wide), generated=generated / "paper" / "wide",
                               plant="paper", loop="cascade", hardware=Hardware.ideal())))
    assert s["fell"] is False and abs(s["X1_final"]) < 1e-6 and s["settling_time"] is not None
    assert s["y_range"][0] < 0.0  # Eq. 18's negative DC gain sends the real cart the other way


def test_simulate_json_keys():
    out = subprocess.run([sys.executable, "-m", "balance", "simulate", "--params", str(PARAMS[0]),
                          "--design", "paper", "--plant", "paper", "--loop", "cascade",
                          "--duration", "0.5", "--json",
                          "--series"], capture_output=True, text=True, cwd=REPO, check=True)
    s = json.loads(out.stdout)
    for key in ("fell", "t_fall", "settling_time", "max_abs_theta", "theta_final", "X1_final",
                "y_range", "max_abs_u", "series"):
        assert key in s
    assert len(s["series"]["t"]) == 50


@pytest.mark.parametrize("design_name", DESIGNS)
def test_closed_loop_with_the_c_controller(design_name):
    """The generated C (float32, through ctypes) closing the loop for every design, against the
    Python module on the same run: the same outcome and fall time on the default hardware,
    and the same trajectory on ideal hardware (where no noise amplifies float32 rounding)."""
    folder = REPO / "generated" / design_name / "scenario1"
    setup = dict(params=load(PARAMS[0]), generated=folder, duration=3.0)
    c = simulate(Setup(**setup, controller="c"))
    py = simulate(Setup(**setup, controller="python"))
    assert summary(c)["fell"] == summary(py)["fell"]
    assert summary(c)["t_fall"] == summary(py)["t_fall"]
    c = simulate(Setup(**setup, controller="c", hardware=Hardware.ideal()))
    py = simulate(Setup(**setup, controller="python", hardware=Hardware.ideal()))
    alive = slice(0, int(round((summary(py)["t_fall"] or 3.0) / 0.01)) - 1)
    assert np.abs(c.theta[alive] - py.theta[alive]).max() < spec(design_name).closed_loop_theta_atol


def test_effort_counts_sign_changes_and_rates_over_the_second_half():
    from sim.loop.simulate import Result, effort

    t = np.arange(100) * 0.01
    tau = np.where(np.arange(100) % 2 == 0, 1.0, -1.0)[:, None]  # flips every sample
    u_c = np.full((100, 1), 2.0)
    zeros = np.zeros((100, 1))
    r = Result(t, zeros, zeros, zeros, u_c, zeros, zeros, zeros.astype(np.uint32),
               np.array([False]), np.array([np.nan]), [None], np.zeros((100, 1, 3)), tau)
    e = effort(r)
    assert e["window_s"] == [0.5, 1.0]
    assert e["tau"]["rms"] == 1.0 and e["tau"]["peak"] == 1.0 and e["tau"]["mean"] == 0.0
    assert e["tau"]["sign_changes_per_s"] == pytest.approx(49 / 0.5)
    assert e["tau"]["rate_rms"] == pytest.approx(200.0)
    assert e["u_c"]["sign_changes_per_s"] == 0.0 and e["u_c"]["rate_rms"] == 0.0
    r.fell[0] = True
    assert effort(r) is None


def test_the_ankle_design_chatters_on_the_default_hardware_and_not_on_ideal():
    """Reported as found (the torque noise the hardware issue asks to remove), with the
    white-noise tilt; under the MPU-6000 it is a limit cycle (the test below)."""
    folder = REPO / "generated" / "ankle-assist" / "scenario1"
    p = load(PARAMS[0]).replace(imu_model="white_tilt")
    noisy = summary(simulate(Setup(params=p, generated=folder)))["effort"]["tau"]
    ideal = summary(simulate(Setup(params=p, generated=folder,
                                   hardware=Hardware.ideal())))["effort"]["tau"]
    assert noisy["rms"] > 100 * ideal["rms"] and noisy["sign_changes_per_s"] > 20
    assert ideal["sign_changes_per_s"] < 1


def test_the_ankle_design_limit_cycles_on_the_mpu6000_and_the_gyro_design_is_quiet():
    """Scenario 1 at its [hardware] with the MPU-6000 at its mount height: the accelerometer's
    tangential acceleration destabilises ankle-assist's loop, which swings into a limit cycle
    at its torque bound (measured 1.46 N m rms); the gyro LQG stands quietly (0.046)."""
    p = load(PARAMS[0])
    tau = {d: summary(simulate(Setup(params=p, generated=REPO / "generated" / d / "scenario1")))
           ["effort"]["tau"] for d in ("ankle-assist", "gyro-lqg")}
    assert tau["ankle-assist"]["peak"] > 1.8 and tau["ankle-assist"]["rms"] > 1.0  # bound 1.91
    assert tau["gyro-lqg"]["rms"] < 0.05 < 20 * tau["gyro-lqg"]["rms"]


@pytest.mark.slow
@pytest.mark.parametrize("theta0", [2.0, 1.0, 0.5])
def test_the_cascade_takes_the_continuous_root_on_a_wide_rail(tmp_path, theta0):
    """Scenario 1 with the rail widened to [-1, 1] m and F_max 1000 N never saturates, so it
    must be the no-limits reproduction's run exactly, though a saturated root also solves
    Eq. 12 at every sample there (reported in several_roots)."""
    from codegen.generate import generate_params
    from sim.study.figures import UNLIMITED

    p = load(PARAMS[0])
    runs = {}
    for name, q in (("wide", p.replace(y_min=-1.0, y_max=1.0, F_max=1000.0)),
                    ("free", p.replace(**UNLIMITED))):
        folder = generate_params([q], tmp_path / name, ("paper",))[0]
        runs[name] = simulate(Setup(params=q, generated=folder, plant="paper", loop="cascade",
                                    hardware=Hardware.ideal(), theta0_deg=theta0))
    wide, free = runs["wide"], runs["free"]
    assert np.array_equal(wide.theta, free.theta) and np.array_equal(wide.y, free.y)
    s = summary(wide, 0, theta0)
    assert not s["fell"] and abs(s["X1_final"]) < 1e-15
    assert s["several_roots"]["samples"] == len(wide.t) - 1


def test_the_cascade_follows_the_root_continuous_with_the_last_sample():
    """Scenario 1's paper design on Eq. 9's plant: from 0.19 s a saturated root of Eq. 12 2
    mrad from the last tilt solves beside the affine one 0.1 rad away; the continuous one is
    taken, and the run falls on theta at 0.69 s (the affine branch first fell at 1.49 s)."""
    p = load(PARAMS[0])
    r = simulate(Setup(params=p, generated=REPO / "generated" / "paper" / "scenario1",
                       plant="paper", loop="cascade"))
    s = summary(r, 0, 2.0)
    assert s["fell"] and s["t_fall"] == pytest.approx(0.69) and s["fall_reason"] == "theta"
    assert s["several_roots"]["first_t"][0] == pytest.approx(0.19)
    step = np.abs(np.diff(r.theta[:69, 0]))
    assert step.max() < 0.05  # no jump to the branch 0.11 rad away before the fall


def test_a_sample_the_candidates_miss_is_bracketed_and_solved():
    """corrected on Eq. 9's plant: at 5.90 s none of the secant's candidates solves Eq. 12
    (the best left a residual of 0.038 rad); the bracketing search finds the true root, none
    is left unsolved, and the run falls at 8.59 s."""
    p = load(PARAMS[0])
    r = simulate(Setup(params=p, generated=REPO / "generated" / "corrected" / "scenario1",
                       plant="paper", loop="cascade"))
    s = summary(r, 0, 2.0)
    assert s["unsolved_roots"]["samples"] == 0
    assert s["fell"] and s["t_fall"] == pytest.approx(8.59)
