"""Issue 7's acceptance: the ankle-assist design keeps the derived robot up; the paper's
and the corrected designs are reported as they are."""

import json
import subprocess
import sys

import numpy as np
import pytest

from derive.params import load
from sim.loop.hardware import Hardware
from sim.loop.simulate import Setup, simulate, summary

from ...conftest import PARAMS, REPO

Y_M_SCALES = (1.0, 0.9, 1.1)


def _setup(path, design: str, **kw) -> Setup:
    return Setup(params=load(path), generated=REPO / "generated" / design / path.stem, **kw)


def _y_m_runs(path, hardware) -> tuple:
    p = load(path)
    y_m = np.array(Y_M_SCALES) * p.y_m
    return p, y_m, simulate(_setup(path, "ankle-assist", runs=len(y_m), robot={"y_m": y_m},
                                   hardware=hardware))


def _stands_inside_its_limits(p, result, run: int) -> dict:
    s = summary(result, run)
    assert not s["fell"], s
    assert s["max_abs_tau"] <= (p.M + p.m) * p.g * p.half_width * p.cop_margin * (1 + 1e-6)
    assert p.y_min <= s["y_range"][0] and s["y_range"][1] <= p.y_max
    return s


@pytest.mark.parametrize("path", PARAMS, ids=lambda p: p.stem)
def test_ankle_assist_holds_the_derived_robot_with_y_m_off_on_ideal_hardware(path):
    p, y_m, result = _y_m_runs(path, Hardware.ideal())
    for run in range(len(y_m)):
        s = _stands_inside_its_limits(p, result, run)
        assert abs(s["theta_final"]) < 1e-5, s  # measured at most 2.0e-6 rad
    # the cart found the simulated robot's own balance point, not the nominal one
    y_eq_true = p.m * y_m / p.M
    assert np.abs(result.y[-1] - y_eq_true).max() < 1e-5  # measured at most 2.3e-6 m


@pytest.mark.parametrize("path", PARAMS, ids=lambda p: p.stem)
def test_ankle_assist_holds_the_derived_robot_with_y_m_off_on_the_default_hardware(path):
    """Issue 11's acceptance: one sample of delay, 20 ms lags, Coulomb friction, slew limit,
    IMU noise, bias and filter, encoder counts. The ankle holds the measured tilt at zero,
    so the robot stands at about -theta_bias."""
    p, y_m, result = _y_m_runs(path, None)
    for run in range(len(y_m)):
        s = _stands_inside_its_limits(p, result, run)
        assert abs(s["theta_steady"] + p.theta_bias) < 2.5e-3, s  # measured at most 1.0e-3


def test_paper_and_corrected_designs_do_not_hold_the_derived_robot():
    """A finding, not a target: both fall from 2 degrees on the derived coupled plant."""
    for design in ("paper", "corrected"):
        s = summary(simulate(_setup(PARAMS[0], design, duration=3.0)))
        assert s["fell"], design


def test_simulate_json_has_max_abs_tau():
    off = load(PARAMS[0]).y_m * 1.1
    run = subprocess.run([sys.executable, "-m", "balance", "simulate", "--params", str(PARAMS[0]),
                          "--design", "ankle-assist", "--plant", "derived", "--loop", "coupled",
                          "--duration", "10", "--robot", f"y_m={off}", "--ideal", "--json"],
                         capture_output=True, text=True, cwd=REPO)
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)
    assert out["design"] == "ankle-assist" and not out["fell"]
    assert 0 < out["max_abs_tau"] <= (4.1 + 2.0) * 9.81 * 0.04 + 1e-9
    assert abs(out["theta_final"]) < 1e-5 and out["hardware"]["ideal"]  # measured 2.0e-6


def test_cascade_is_refused_for_the_ankle_design():
    run = subprocess.run([sys.executable, "-m", "balance", "simulate", "--params", str(PARAMS[0]),
                          "--design", "ankle-assist", "--loop", "cascade"],
                         capture_output=True, text=True, cwd=REPO)
    assert run.returncode == 2 and "Traceback" not in run.stderr and "coupled" in run.stderr


def test_bad_robot_override_is_one_line():
    run = subprocess.run([sys.executable, "-m", "balance", "simulate", "--params", str(PARAMS[0]),
                          "--robot", "mass=3"], capture_output=True, text=True, cwd=REPO)
    assert run.returncode == 2 and "Traceback" not in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1
