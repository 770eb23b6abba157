"""Sensor faults: NaN, Inf and impossible readings stop the force, keep the state and clear."""

import math

import numpy as np
import pytest

from derive.program import DESIGNS
from sim.controllers import CController, python_controller

from ..conftest import REPO

FAULTS = [((math.nan, 0.1, 0.0), 0x01), ((0.0, math.inf, 0.0), 0x01),
          ((0.0, 0.1, -math.inf), 0x01), ((2.0, 0.1, 0.0), 0x02), ((0.0, 0.5, 0.0), 0x02),
          ((0.0, 0.1, 50.0), 0x02)]


def _controllers(design: str):
    folder = REPO / "generated" / ("scenario1" if design == "paper" else f"{design}/scenario1")
    return [python_controller(folder), CController(folder), CController(folder, double=True)]


def _motion(steps: int = 50) -> list[tuple[float, float, float]]:
    t = np.arange(steps) * 0.01
    return [(0.01 * math.cos(3 * x), 0.1 + 0.005 * math.sin(2 * x), 0.01 * math.cos(2 * x))
            for x in t]


@pytest.mark.parametrize("design", DESIGNS)
@pytest.mark.parametrize("fault, bit", FAULTS)
def test_fault_stops_the_force_keeps_the_state_and_clears(design, fault, bit):
    for ctrl, twin in zip(_controllers(design), _controllers(design), strict=True):
        for row in _motion():
            ctrl.step(*row)
            twin.step(*row)
        u_c, y_ref, v, status, tau = ctrl.step(*fault)
        assert status & bit and u_c == 0.0 and tau == 0.0 and v == 0.0
        assert all(math.isfinite(x) for x in (u_c, y_ref, v, tau))
        nxt = (0.004, 0.101, 0.0)
        assert ctrl.step(*nxt) == twin.step(*nxt)  # state untouched: identical from here on
        assert not ctrl.step(*nxt)[3] & 0x03
