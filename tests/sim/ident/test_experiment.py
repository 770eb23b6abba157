"""balance experiment: a PRBS excitation the controller carries out safely, its plan and
its simulated log."""

import json
from dataclasses import replace

import numpy as np
import pytest

from derive.designs import DEFAULT_DESIGN
from derive.params import load
from sim.ident.experiment import PRBS_TAPS, Plan, Signal, check, design, prbs, run
from sim.ident.log import NAMES, read_log, write_log
from sim.loop.simulate import Setup, simulate

from ...balance.test_cli import _balance, _one_line
from ...conftest import REPO

PARAMS = REPO / "params" / "scenario1.toml"


def _setup(**changes) -> Setup:
    return Setup(params=load(PARAMS), generated=REPO / "generated" / DEFAULT_DESIGN / "scenario1",
                 theta0_deg=0.5, **changes)


@pytest.mark.parametrize("bits", sorted(PRBS_TAPS))
def test_the_prbs_is_maximal_length_and_balanced(bits):
    period = 2 ** bits - 1
    x = prbs(Signal(1.5, hold=1, bits=bits, seed=1), 2 * period)
    assert set(np.unique(x)) == {-1.5, 1.5}
    assert np.array_equal(x[:period], x[period:])
    assert all(not np.array_equal(x[:50], x[s:s + 50]) for s in range(1, period - 50))
    assert abs(x[:period].sum()) == 1.5  # one more +1 than -1 over a period


@pytest.fixture(scope="module")
def plan():
    return design(_setup(), DEFAULT_DESIGN, 20.0)


def test_the_plan_keeps_the_robot_inside_its_bounds(plan):
    found = plan.checked
    assert found["safe"] and not found["fell"]
    assert found["max_abs_theta_deg"] < plan.theta_bound_deg
    assert found["cart_room_m"] >= plan.cart_margin_m
    assert plan.tau is not None and plan.u_c.amplitude > 0


def test_a_plan_round_trips_through_json(plan):
    again = Plan.from_json(json.loads(json.dumps(plan.to_json())))
    assert again == plan


def test_the_log_carries_the_excitation_in_the_commands(plan, tmp_path):
    setup = _setup(robot={"m": np.array([4.5])})
    result = run(setup, plan)
    log = read_log(write_log(tmp_path / "log.csv", result))
    assert list(log) == list(NAMES) and len(log["t"]) == round(plan.duration / 0.01)
    quiet = simulate(replace(setup, duration=plan.duration))
    assert np.abs(result.u_c[:, 0] - quiet.u_c[:, 0]).max() > plan.u_c.amplitude / 2
    assert np.abs(result.tau[:, 0] - quiet.tau[:, 0]).max() > plan.tau.amplitude / 2


def test_the_excitation_stops_on_the_tilt_the_board_measures(plan):
    """On a robot 10 % heavier than the plan's, the ankle PRBS's tangential acceleration
    reaches the board's filtered tilt (the MPU-6000 at its mount height): it crosses the
    plan's bound while the true tilt stays well inside it, and the excitation stops there."""
    result = run(_setup(robot={"m": np.array([4.5])}), plan)
    k = result.excitation_stopped_at
    assert k is not None
    assert np.degrees(abs(result.theta_measured[k, 0])) > plan.theta_bound_deg
    assert np.degrees(np.abs(result.theta[: k + 1, 0]).max()) < 0.8 * plan.theta_bound_deg


def test_a_plan_too_strong_for_the_robot_is_reported_unsafe(plan):
    strong = replace(plan, u_c=replace(plan.u_c, amplitude=20.0))
    assert not check(_setup(), strong)["safe"]


def test_the_cli_writes_a_plan_and_refuses_a_log_without_simulate(tmp_path):
    out = tmp_path / "plan.json"
    done = _balance("experiment", "--params", str(PARAMS), "--out", str(out), "--duration", "10")
    assert done.returncode == 0, done.stderr
    assert Plan.from_json(json.loads(out.read_text())).checked["safe"]
    assert "needs --simulate" in _one_line(_balance("experiment", "--params", str(PARAMS), "--out",
                                                    str(tmp_path / "log.csv")), 2)
    assert "name it .json" in _one_line(_balance("experiment", "--params", str(PARAMS), "--out",
                                                 str(tmp_path / "log.txt")), 2)


def test_the_link_frame_carries_the_plan_and_its_bounds(plan):
    from derive.contract import LINK_FRAMES
    from sim.ident.experiment import frame_fields, plan_ticks

    p = load(PARAMS)
    fields = frame_fields(plan, (p.y_min, p.y_max))
    frame = next(f for name, _, _, _, f in LINK_FRAMES if name == "experiment")
    assert list(fields) == [name for name, _ in frame]
    assert fields["ticks"] == plan_ticks(plan) == 2000
    assert fields["y_low"] == p.y_min + plan.cart_margin_m
    assert fields["y_high"] == p.y_max - plan.cart_margin_m
    assert fields["theta_bound"] == pytest.approx(np.deg2rad(plan.theta_bound_deg))


def test_a_plan_that_leaves_its_tilt_bound_is_stopped_and_not_safe(plan):
    tight = replace(plan, theta_bound_deg=0.3, duration=3.0)
    found = check(_setup(), tight)
    assert found["excitation_stopped_s"] is not None and not found["safe"]
    assert found["excitation_stopped_s"] < 3.0


def test_a_simulated_experiment_that_fells_the_robot_writes_no_log(tmp_path):
    from ...balance.test_cli import _balance, _one_line

    out = tmp_path / "log.csv"
    line = _one_line(_balance("experiment", "--params", str(PARAMS), "--out", str(out), "--simulate",
                              "--robot", "m=8", "--duration", "10"), 2)
    assert "not written: the simulated robot falls at" in line and not out.exists()


def test_an_unsafe_simulated_experiment_writes_no_log_and_keeps_one_named_unsafe(plan, tmp_path):
    """A plan that leaves its tilt bound on this robot: exit 2 with the reason, no log under
    --out, and the run kept as <stem>.unsafe.csv (issue 36, section 3)."""
    from ...balance.test_cli import _balance, _one_line

    tight = tmp_path / "tight.json"
    tight.write_text(json.dumps(replace(plan, theta_bound_deg=0.3, duration=3.0).to_json()))
    out = tmp_path / "log.csv"
    line = _one_line(_balance("experiment", "--params", str(PARAMS), "--out", str(out), "--simulate",
                              "--plan", str(tight)), 2)
    assert "not written: the plan is unsafe on this robot (the excitation stopped at" in line
    assert not out.exists() and (tmp_path / "log.unsafe.csv").exists()
