"""sim/study/push_bound.py: the open-loop bound on the push any controller could recover."""

from __future__ import annotations

import pytest

from codegen.outputs import record_of
from derive.params import load
from sim.study import push_bound

from ...conftest import PARAMS, REPO

FOLDER = REPO / "generated" / "gyro-lqg" / "scenario1"


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_small_push_is_recovered_and_one_three_times_the_bound_is_not(sign):
    p = load(PARAMS[0])
    y_eq, tau_max, sole = push_bound.limits(record_of(FOLDER))
    ok, status, _ = push_bound.recoverable(p, y_eq, tau_max, sign * 0.3)
    assert ok and status == "Solve_Succeeded"
    ok, status, _ = push_bound.recoverable(p, y_eq, tau_max, sign * 3.0)
    assert not ok and status == "Infeasible_Problem_Detected"


def test_a_wider_sole_recovers_more():
    """Toward the cart the ankle's torque binds: the push found with the whole sole is one
    the designs' 80 % of it cannot recover."""
    p = load(PARAMS[0])
    y_eq, tau_max, sole = push_bound.limits(record_of(FOLDER))
    assert push_bound.recoverable(p, y_eq, sole, 1.2)[0]
    assert not push_bound.recoverable(p, y_eq, tau_max, 1.2)[0]
