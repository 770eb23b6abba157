"""Closed-loop simulation: the generated controller at T_s (zero-order hold) on a plant
integrated with fixed-step RK4 at T_s/10, vectorised over runs.

Loops: `cascade`, as the paper simulated it (the pendulum sees the cart exactly at the
reference the first subsystem produces; the MRAC drives the real cart after it; the
cart never acts back), and `coupled`, the real closed loop (the actual cart drives the
pendulum and the ankle torque, where the design has one, acts on the leg). A run has
fallen when |theta| > 30 degrees, the cart leaves its travel or the ankle torque asks
for a centre of pressure outside the simulated robot's sole ((M+m) g half_width);
a fallen coupled run is frozen there, a cascade run goes on (its pendulum does not
depend on the cart) so X1 can be read to the end. The cascade is the paper's
construction of Eq. 12 and exists for the paper and corrected designs only.
"""

from __future__ import annotations

import ctypes
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from derive.params import Params
from sim.controllers import CController, python_controller
from sim.plant import ROBOT_KEYS, Plant, rk4

FALL_THETA = np.deg2rad(30.0)
SUBSTEPS = 10
LOOPS = ("cascade", "coupled")
PLANTS = ("paper", "derived")
CASCADE_DESIGNS = ("paper", "corrected")  # the cascade is Eq. 12's construction


@dataclass
class Setup:
    params: Params
    generated: Path
    plant: str = "derived"
    loop: str = "coupled"
    duration: float = 10.0
    theta0_deg: float = 2.0
    controller: str = "python"
    noise_theta_deg: float = 0.0
    noise_y: float = 0.0
    disturbance: float | np.ndarray = 0.0
    runs: int = 1
    robot: dict[str, np.ndarray] = field(default_factory=dict)
    theta0: np.ndarray | None = None
    seed: int = 0
    jitter: float = 0.0          # s, 1 sigma of the sampling instant (the hold stays T_s long)
    pushes: np.ndarray | None = None  # (runs, 3): time s, duration s, force N on the body


@dataclass
class Result:
    t: np.ndarray
    theta: np.ndarray
    y: np.ndarray
    y_ref: np.ndarray
    u_c: np.ndarray
    v: np.ndarray
    X1: np.ndarray
    status: np.ndarray
    fell: np.ndarray
    t_fall: np.ndarray
    fall_reason: list[str | None]
    gains: np.ndarray | None = None
    tau: np.ndarray | None = None


def _robot(setup: Setup) -> dict[str, np.ndarray]:
    p = setup.params
    base = {k: np.full(setup.runs, getattr(p, k), dtype=float) for k in ROBOT_KEYS}
    if setup.plant == "paper":
        base.update(I_c=np.zeros(setup.runs), h=np.zeros(setup.runs))
    base.update({k: np.asarray(v, dtype=float) for k, v in setup.robot.items()})
    return base


def _controller(setup: Setup):  # noqa: ANN202
    if setup.controller == "python":
        return python_controller(setup.generated, setup.runs)
    if setup.runs != 1:
        raise ValueError("the C controller runs one simulation at a time (--controller python "
                         "vectorises)")
    return _ScalarAsVector(CController(setup.generated))


class _ScalarAsVector:
    def __init__(self, ctrl: CController) -> None:
        self.ctrl = ctrl

    def state(self) -> bytes:
        return bytes(self.ctrl.state)

    def set_state(self, saved: bytes) -> None:
        ctypes.memmove(ctypes.addressof(self.ctrl.state), saved, len(saved))

    def step(self, theta, y, y_dot):  # noqa: ANN001, ANN201
        out = self.ctrl.step(float(theta[0]), float(y[0]), float(y_dot[0]))
        return tuple(np.array([x]) for x in out)

    def gains(self) -> np.ndarray:
        s = self.ctrl.state_values()
        return np.array([[s["k_x1"], s["k_x2"], s["k_r"]]])


def _gains(ctrl) -> np.ndarray:  # noqa: ANN001
    if isinstance(ctrl, _ScalarAsVector):
        return ctrl.gains()
    return np.column_stack([np.broadcast_to(getattr(ctrl, k), (ctrl.n,))
                            for k in ("k_x1", "k_x2", "k_r")])


def _simultaneous_step(ctrl, X1, beta, y_eq, y_meas, y_dot_meas):  # noqa: ANN001, ANN202
    """Both controller kinds offer state()/set_state(), so the probes can be undone.

    Eq. 12's Y = X1 + lam*v holds at the same instant the controller acts, as in the
    paper's continuous simulation: solve theta = X1 + beta*(y_ref(theta) - y_eq) for theta.
    y_ref is affine in theta until it saturates, so two probes and one secant step are
    exact; the probes run on a saved copy of the controller state."""
    saved = ctrl.state()
    probe = []
    for theta in (X1, X1 + 1e-3):
        ctrl.set_state(saved)
        probe.append(np.asarray(ctrl.step(theta, y_meas, y_dot_meas)[1], dtype=float))
    slope = (probe[1] - probe[0]) / 1e-3
    y_ref = y_eq + (probe[0] - y_eq) / (1.0 - beta * slope)
    theta = X1 + beta * (y_ref - y_eq)
    ctrl.set_state(saved)
    return theta, ctrl.step(theta, y_meas, y_dot_meas)


def simulate(setup: Setup) -> Result:
    p = setup.params
    n, Ts = setup.runs, p.Ts
    steps = int(round(setup.duration / Ts))
    design = json.loads((setup.generated / "design.json").read_text())
    if setup.loop == "cascade" and design["design"] not in CASCADE_DESIGNS:
        raise ValueError("the cascade loop is the paper's Eq. 12 construction; the ankle-assist "
                         "design runs --loop coupled")
    robot = _robot(setup)
    plant = Plant(setup.plant, robot)
    rng = np.random.default_rng(setup.seed)
    y_eq = robot["m"] * robot["y_m"] / robot["M"]  # Eq. 7 for the simulated robot
    sole = (robot["M"] + robot["m"]) * robot["g"] * p.half_width
    theta0 = (np.full(n, np.deg2rad(setup.theta0_deg)) if setup.theta0 is None
              else np.asarray(setup.theta0, dtype=float))
    x = np.column_stack([theta0, np.zeros(n), y_eq, np.zeros(n)])
    ctrl = _controller(setup)
    beta = plant.feedthrough(x)
    record = {k: np.zeros((steps, n)) for k in ("theta", "y", "y_ref", "u_c", "v", "status", "tau")}
    gains = np.zeros((steps, n, 3))
    alive = np.ones(n, dtype=bool)
    fell = np.zeros(n, dtype=bool)
    t_fall = np.full(n, np.nan)
    reason: list[str | None] = [None] * n
    y_ref_prev = x[:, 2].copy()
    y_meas_prev = x[:, 2].copy()
    for k in range(steps):
        theta_m = x[:, 0] + rng.normal(0.0, np.deg2rad(setup.noise_theta_deg), n)
        y_m = x[:, 2] + rng.normal(0.0, setup.noise_y, n)
        y_dot_m = (y_m - y_meas_prev) / Ts if setup.noise_y > 0 else x[:, 3]
        y_meas_prev = y_m
        if setup.loop == "cascade":
            X1_plant = x[:, 0] - beta * (y_ref_prev - y_eq)
            theta_now, out = _simultaneous_step(ctrl, X1_plant, beta, y_eq, y_m, y_dot_m)
            x[:, 0] = np.where(alive, theta_now, x[:, 0])
        else:
            out = ctrl.step(theta_m, y_m, y_dot_m)
        u_c, y_ref, v, status, tau = (np.asarray(a, dtype=float) for a in out)
        for name, value in (("theta", x[:, 0]), ("y", x[:, 2]), ("y_ref", y_ref), ("u_c", u_c),
                            ("v", v), ("status", status), ("tau", tau)):
            record[name][k] = value
        gains[k] = _gains(ctrl)
        force = u_c + setup.disturbance
        torque = tau + _push_torque(setup, robot, k * Ts)
        hold = Ts + (np.clip(rng.normal(0.0, setup.jitter, n), -0.5 * Ts, 0.5 * Ts)
                     if setup.jitter > 0 else np.zeros(n))
        dt = (hold / SUBSTEPS)[:, None]
        x_new = x
        if setup.loop == "cascade":
            y_ref_prev = y_ref
            for _ in range(SUBSTEPS):
                x_new = rk4(lambda s: plant.cascade(s, force, y_ref, torque), x_new, dt)  # noqa: B023
        else:
            for _ in range(SUBSTEPS):
                x_new = rk4(lambda s: plant.coupled(s, force, torque), x_new, dt)  # noqa: B023
        x = np.where(alive[:, None], x_new, x)
        over_theta = np.abs(x[:, 0]) > FALL_THETA
        over_cart = (x[:, 2] < p.y_min) | (x[:, 2] > p.y_max) | ~np.isfinite(x).all(axis=1)
        over_sole = np.abs(tau) > sole * (1 + 1e-6)
        newly = (over_theta | over_cart | over_sole) & ~fell
        for i in np.flatnonzero(newly):
            reason[i] = ("theta" if over_theta[i] else "cart_travel" if over_cart[i]
                         else "foot_tipping")
        t_fall[newly] = (k + 1) * Ts
        fell |= newly
        if setup.loop == "coupled":
            alive &= ~fell
    t = np.arange(steps) * Ts
    X1 = record["theta"] - design["lambda"] * record["v"]
    return Result(t, record["theta"], record["y"], record["y_ref"], record["u_c"], record["v"],
                  X1, record["status"].astype(np.uint32), fell, t_fall, reason, gains,
                  record["tau"])


def _push_torque(setup: Setup, robot: dict[str, np.ndarray], t: float) -> np.ndarray | float:
    """A horizontal push on the body at hip height: torque about the ankle F*L."""
    if setup.pushes is None:
        return 0.0
    start, length, force = setup.pushes.T
    active = (t >= start) & (t < start + length)
    return np.where(active, force * robot["L"], 0.0)


def settling_time(t: np.ndarray, theta: np.ndarray, band: float) -> float | None:
    """Last time |theta| is outside the band, or None if it is outside at the end."""
    outside = np.abs(theta) > band
    if outside[-1]:
        return None
    idx = np.flatnonzero(outside)
    return 0.0 if idx.size == 0 else float(t[idx[-1] + 1])


def summary(result: Result, run: int = 0, theta0_deg: float = 2.0) -> dict[str, object]:
    theta = result.theta[:, run]
    band = 0.02 * np.deg2rad(abs(theta0_deg)) if theta0_deg else 0.02 * np.deg2rad(2.0)
    end = len(result.t)
    if result.fell[run] and not np.isnan(result.t_fall[run]):
        end = max(1, int(round(result.t_fall[run] / (result.t[1] - result.t[0]))))
    sl = slice(0, end)
    t_fall = None if np.isnan(result.t_fall[run]) else float(result.t_fall[run])
    return {
        "fell": bool(result.fell[run]), "t_fall": t_fall, "fall_reason": result.fall_reason[run],
        "settling_time": None if result.fell[run] else settling_time(result.t, theta, band),
        "settling_band_rad": float(band),
        "max_abs_theta": float(np.max(np.abs(theta[sl]))), "theta_final": float(theta[sl][-1]),
        "X1_final": float(result.X1[sl, run][-1]),
        "y_range": [float(result.y[sl, run].min()), float(result.y[sl, run].max())],
        "max_abs_u": float(np.max(np.abs(result.u_c[sl, run]))),
        "max_abs_gain": float(np.max(np.abs(result.gains[sl, run]))),
        "max_abs_tau": float(np.max(np.abs(result.tau[sl, run]))),
        "final_gains": [float(g) for g in result.gains[sl, run][-1]],
    }


def series(result: Result, run: int = 0) -> dict[str, list[float]]:
    return {name: getattr(result, name)[:, run].tolist() if name != "t" else result.t.tolist()
            for name in ("t", "theta", "X1", "y", "y_ref", "u_c", "v", "tau")}
