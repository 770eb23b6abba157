"""Sensor faults: NaN, Inf and impossible readings stop the force, hold the state, and the
observer restarts bumplessly from the next valid sample."""

import ctypes
import math

import numpy as np
import pytest

from codegen.programs import design
from derive.contract import OUTPUT_NAMES
from derive.designs import DESIGNS, spec
from derive.params import load
from sim.loop.controllers import CController, load_python_module, python_controller

from ..conftest import PARAMS, REPO

FAULTS = [((math.nan, 0.1, 0.0, 0.0), 0x01), ((0.0, math.inf, 0.0, 0.0), 0x01),
          ((0.0, 0.1, -math.inf, 0.0), 0x01), ((0.0, 0.1, 0.0, math.nan), 0x01),
          ((2.0, 0.1, 0.0, 0.0), 0x02), ((0.0, 0.5, 0.0, 0.0), 0x02),
          ((0.0, 0.1, 50.0, 0.0), 0x02), ((0.0, 0.1, 0.0, 9.0), 0x02)]


def _folder(design_name: str):
    return REPO / "generated" / design_name / "scenario1"


def _controllers(design_name: str):
    folder = _folder(design_name)
    return [python_controller(folder), CController(folder), CController(folder, double=True)]


def _rel(ctrl, design_name: str) -> float:
    """The float32 build is held to the design's float tolerance, the others to 2e-6."""
    single = isinstance(ctrl, CController) and ctrl.Input._fields_[0][1] is ctypes.c_float
    return max(2e-6, spec(design_name).float_rtol) if single else 2e-6


def _motion(steps: int = 50) -> list[tuple[float, float, float, float]]:
    t = np.arange(steps) * 0.01
    return [(0.01 * math.cos(3 * x), 0.1 + 0.005 * math.sin(2 * x), 0.01 * math.cos(2 * x),
             -0.03 * math.sin(3 * x)) for x in t]


def _state(ctrl, design_name: str) -> dict[str, float]:
    if isinstance(ctrl, CController):
        return ctrl.state_values()
    names = load_python_module(_folder(design_name)).STATE
    return dict(zip(names, ctrl.state(), strict=True))


def _first_command(design_name: str, theta: float, before: list[tuple] = ()) -> float:
    """What the controller asks for at a first sample with the estimated rate at zero (the
    LQG: its estimate started at rest at the measured tilt, from the reference controller
    that saw the same samples `before`)."""
    d = design(load(PARAMS[0]), design_name)
    if d.spec.loop.drives_cart:
        from .reference import ReferenceController

        ref = ReferenceController(d)
        for row in before:
            ref.step(*row)
        out = ref.step(theta, 0.101 if before else d.first.y_eq, 0.0, 0.0)
        return out[OUTPUT_NAMES.index(d.spec.loop.held_output)]
    if d.spec.loop.kind == "ankle":
        a = d.own_loop
        return float(np.clip(-a.k1_d * theta, -a.tau_max, a.tau_max))
    return -d.tilt_loop.k1_d * theta / (1.0 - d.first.lam * d.tilt_loop.k1_d)


@pytest.mark.parametrize("design_name", DESIGNS)
@pytest.mark.parametrize("fault, bit", FAULTS)
def test_fault_stops_the_force_holds_the_state_and_restarts_the_observer(design_name, fault, bit):
    nxt = (0.004, 0.101, 0.0, 0.0)
    for ctrl in _controllers(design_name):
        for row in _motion():
            ctrl.step(*row)
        before = _state(ctrl, design_name)
        u_c, y_ref, v, status, tau = ctrl.step(*fault)
        assert status & bit and u_c == 0.0 and tau == 0.0 and v == 0.0
        assert all(math.isfinite(x) for x in (u_c, y_ref, v, tau))
        after = _state(ctrl, design_name)
        assert after == before | {"started": 0.0}  # only the observer is told to restart
        out = ctrl.step(*nxt)
        assert not out[3] & 0x03
        command = out[OUTPUT_NAMES.index(spec(design_name).loop.held_output)]
        expected = _first_command(design_name, nxt[0], [*_motion(), fault])
        assert command == pytest.approx(expected, rel=_rel(ctrl, design_name))


@pytest.mark.parametrize("design_name", DESIGNS)
@pytest.mark.parametrize("theta0_deg", [1.0, 2.0])
def test_first_sample_has_zero_estimated_rate(design_name, theta0_deg):
    """From rest, the first command is -k1*X1 (ankle: tau = -K_a1*theta, clamped)."""
    theta = math.radians(theta0_deg)
    y_eq = design(load(PARAMS[0]), design_name).first.y_eq
    for ctrl in _controllers(design_name):
        out = ctrl.step(theta, y_eq, 0.0, 0.0)
        command = out[OUTPUT_NAMES.index(spec(design_name).loop.held_output)]
        assert command == pytest.approx(_first_command(design_name, theta), rel=_rel(ctrl, design_name))


def test_one_degree_start_of_the_ankle_design_is_not_saturated():
    d = design(load(PARAMS[0]), "ankle-assist")
    for ctrl in _controllers("ankle-assist"):
        out = ctrl.step(math.radians(1.0), d.first.y_eq, 0.0, 0.0)
        assert not out[3] & 0x20 and abs(out[4]) < d.own_loop.tau_max


@pytest.mark.parametrize("design_name", DESIGNS)
def test_the_reference_follows_the_same_fault_rules(design_name):
    """derive/contract.py's fault rules, stated once: the reference controller (written from
    them), the generated Python and the generated C agree through every kind of input fault."""
    from .reference import ReferenceController

    d = design(load(PARAMS[0]), design_name)
    motion = _motion(120)
    for k, (inputs, _) in zip(range(10, 120, 18), FAULTS, strict=False):
        motion[k] = inputs
    ref = ReferenceController(d)
    runs = {"reference": [ref.step(*row) for row in motion]}
    for ctrl in _controllers(design_name)[:2]:
        ctrl.reset()
        runs[type(ctrl).__name__] = [ctrl.step(*row) for row in motion]
    statuses = {name: [int(r[3]) for r in rows] for name, rows in runs.items()}
    assert len({tuple(s) for s in statuses.values()}) == 1, statuses
    assert {s & 0x03 for s in statuses["reference"]} == {0, 0x01, 0x02}
    values = {name: np.array([[r[0], r[1], r[2], r[4]] for r in rows]) for name, rows in runs.items()}
    scale = np.abs(values["reference"]).max(axis=0) + 1e-12
    for name in values:
        assert np.all(np.abs(values[name] - values["reference"]).max(axis=0) <= 1e-3 * scale), name
