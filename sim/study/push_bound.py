"""The largest sideways push any controller could recover from on this robot and hardware:
an open-loop optimal-control bound to set beside the goals table's push search (issue 34's
1.3 N s goal), with perfect knowledge of the push and the state, and no sensor noise.

The plant is the derived nonlinear model the simulator runs (codegen.programs plant,
I_c, h and every coupling term) with the file's command delay (whole samples) and its
first-order cart and ankle lags; the commands are held over each sample. The push is the
goals table's (sim/study/sweep.py PUSH_TEST): a force on the body at hip height for 0.1 s,
here from rest at the balance point. A push counts as recoverable when CasADi's IPOPT
finds commands within +-F_max and +-tau_max (the sole's bound, the design's) that keep the
tilt inside the fall tilt and the cart inside its rail and bring the robot to rest (no
speed, no acceleration) within HORIZON_S. A trajectory found proves the push recoverable
for this model; IPOPT's "infeasible" is local, not a proof, so the bisection's answer is
a lower bound of the true limit. No controller on the robot (with noise, an estimator and
Coulomb friction, and without knowing the push) recovers more than that true limit.

Then each limit relaxed alone (the rail, F_max, tau_max, the delay and lags) says which
one binds.

bench/push_bound.py runs it and stores docs/records/push-bound.json, which the report prints.
"""

from __future__ import annotations

import casadi as ca

from codegen.programs import plant
from derive.params import ROBOT_KEYS
from derive.safety import FALL_THETA_RAD
from sim.loop.plant import accelerations
from sim.study.sweep import PUSH_TEST

HORIZON_S = 3.0
SUBSTEPS = 2          # RK4 steps per sample
BISECTIONS = 9
UPPER_NS = 4.0        # N s: the bisection's top


def recoverable(p, y_eq: float, tau_max: float, impulse: float) -> tuple[bool, str, float]:  # noqa: ANN001
    """Whether IPOPT finds commands that recover a push of `impulse` N s (signed: + toward
    the cart's side), IPOPT's return status, and the commands' cost it ended at."""
    Ts, d = float(p.Ts), int(p.delay_steps)
    n = int(round(HORIZON_S / Ts))
    pushed = int(round(PUSH_TEST["duration"] / Ts))
    step, rates = _sample(p)
    opti = ca.Opti()
    commands = opti.variable(2, n)
    z = opti.variable(6, n + 1)
    opti.subject_to(z[:, 0] == ca.DM([0.0, 0.0, y_eq, 0.0, 0.0, 0.0]))
    for k in range(n):
        applied = commands[:, k - d] if k >= d else ca.DM.zeros(2)  # before the push: at rest
        push = impulse / PUSH_TEST["duration"] if k < pushed else 0.0
        opti.subject_to(z[:, k + 1] == step(z[:, k], applied, push))
    opti.subject_to(opti.bounded(-p.F_max, commands[0, :], p.F_max))
    opti.subject_to(opti.bounded(-tau_max, commands[1, :], tau_max))
    opti.subject_to(opti.bounded(-FALL_THETA_RAD, z[0, :], FALL_THETA_RAD))
    opti.subject_to(opti.bounded(p.y_min, z[2, :], p.y_max))
    end = z[:, n]
    rest = rates(end, end[4:6], 0.0)
    opti.subject_to(ca.vertcat(end[1], end[3], rest[1], rest[3]) == 0)
    opti.subject_to(commands[:, n - d - 1] == end[4:6])  # the lags settled
    opti.minimize(ca.sumsqr(commands[0, :]) / p.F_max ** 2 + ca.sumsqr(commands[1, :]) / tau_max ** 2)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "max_iter": 3000, "sb": "yes"})
    try:
        opti.solve()
    except RuntimeError:
        return False, str(opti.stats()["return_status"]), float(opti.debug.value(opti.f))
    return True, str(opti.stats()["return_status"]), float(opti.value(opti.f))


def _sample(p):  # noqa: ANN001, ANN202
    """(step, rates): one sample of the plant and its lags under held commands and a push
    (RK4, SUBSTEPS steps), and the state's rates, as CasADi functions."""
    ca.GlobalOptions.setNumpyMode(-1)
    dynamics, _ = plant("derived")(**{k: getattr(p, k) for k in ROBOT_KEYS})
    z, command, push = ca.SX.sym("z", 6), ca.SX.sym("command", 2), ca.SX.sym("push")
    theta, theta_dot, y, y_dot, f, tau = (z[i] for i in range(6))
    theta_dd, y_dd = accelerations(*dynamics(theta, theta_dot, y, y_dot, f, tau + push * p.L))
    rates = ca.Function("rates", [z, command, push], [ca.vertcat(
        theta_dot, theta_dd, y_dot, y_dd,
        (command[0] - f) / p.cart_lag, (command[1] - tau) / p.ankle_lag)])
    h, x = float(p.Ts) / SUBSTEPS, z
    for _ in range(SUBSTEPS):
        k1 = rates(x, command, push)
        k2 = rates(x + h / 2 * k1, command, push)
        k3 = rates(x + h / 2 * k2, command, push)
        k4 = rates(x + h * k3, command, push)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("step", [z, command, push], [x]), rates


def bound(p, y_eq: float, tau_max: float, sign: float) -> tuple[float, float, str]:  # noqa: ANN001
    """(found, not found, IPOPT's status there): the largest push found recoverable and the
    smallest not, by bisection between 0 and UPPER_NS N s."""
    low, high, status = 0.0, UPPER_NS, ""
    ok, why, _ = recoverable(p, y_eq, tau_max, sign * high)
    if ok:
        return high, float("inf"), why
    status = why
    for _ in range(BISECTIONS):
        mid = 0.5 * (low + high)
        ok, why, _ = recoverable(p, y_eq, tau_max, sign * mid)
        if ok:
            low = mid
        else:
            high, status = mid, why
    return low, high, status


def limits(record) -> tuple[float, float, float]:  # noqa: ANN001 (derive.record.ControllerRecord)
    """(y_eq, tau_max, the whole sole's torque) of a design record: where the robot rests, the
    design's bound on tau (the centre of pressure at cop_margin of the sole), and the torque
    that puts it at the sole's edge (the supervisor's tipping torque)."""
    tau_max = next(float(t["default"]) for t in record.tunables if t["name"] == "tau_max")
    return float(record.y_eq), tau_max, float(record.safety["fall_tip_tau_nm"])


def variants(p, tau_max: float, sole: float) -> dict[str, tuple[object, float]]:  # noqa: ANN001
    """What binds: the file, then one limit relaxed at a time."""
    return {"the file": (p, tau_max),
            "the rail 1 m long each way": (p.replace(y_min=p.y_min - 1.0, y_max=p.y_max + 1.0), tau_max),
            "F_max doubled": (p.replace(F_max=2 * p.F_max), tau_max),
            "tau_max at the whole sole (cop_margin 1: the centre of pressure at its edge)": (p, sole),
            "no delay, 1 ms lags": (p.replace(delay_steps=0, cart_lag=1e-3, ankle_lag=1e-3), tau_max)}


def study(p, record) -> list[dict[str, object]]:  # noqa: ANN001
    """bound() toward and away from the cart for each of variants(), from the design record's
    limits."""
    y_eq, design_tau, sole = limits(record)
    rows = []
    for name, (q, tau_max) in variants(p, design_tau, sole).items():
        row: dict[str, object] = {"limits": name, "tau_max_Nm": tau_max}
        for key, sign in (("toward_cart", 1.0), ("away_from_cart", -1.0)):
            found, missed, status = bound(q, y_eq, tau_max, sign)
            row[key] = {"recoverable_Ns": found, "none_found_Ns": missed, "ipopt": status}
        rows.append(row)
    return rows
