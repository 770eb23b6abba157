"""A second search for a quiet and robust controller (numbers printed, never asserted): a
fixed-order structure optimised directly for the MIMO disk margin, beside bench/quiet_frontier.py's
LQG grid. Issue 20's section 3 asks, at the default hardware, for a steady ankle torque of at
most 0.05 N m rms with a MIMO disk margin of at least +-6 dB / +-35 degrees.

The structure: the measured tilt through a second-order low-pass (natural frequency w_f,
damping zeta in [0.3, 1.5]), whose output and rate feed both commands; the encoder's y and
y_dot feed the cart force directly. So no command sees the noisy tilt without the filter.
  tau = -(k_p theta_f + k_d theta_f_dot)
  u_c = -(c_p theta_f + c_d theta_f_dot + c_y (y - y_eq) + c_v y_dot)
Nelder-Mead maximises the disk margin's alpha (1 / max sigma_max(S - I/2) on a grid, an upper
bound of the mu the shipped analysis computes) with a penalty above the torque-noise bound,
from seeded random starts; the best point is then judged by sim/study/linear.py both_regimes
(with and without the cart's friction), the analysis of the shipped designs.

    .venv/bin/python bench/quiet_fixed_order.py [--params params/scenario1.toml] [--starts 40]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.linalg import expm
from scipy.optimize import minimize

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "bench"))

from quiet_frontier import add_plant_arguments, loop_of  # noqa: E402

from derive.record import LinearModel  # noqa: E402
from sim.loop.hardware import Hardware  # noqa: E402
from sim.study.linear import both_regimes, controller_noise_rms, loop_modes, open_loops  # noqa: E402

NOISE_BOUNDS_NM = (0.05, np.inf)
KEPT = 6  # the best stable starts, each refined


def controller(x: np.ndarray, Ts: float) -> tuple[np.ndarray, ...]:
    """(Ac, Bc, Cc, Dc): inputs (theta, y, y_dot, theta_dot: the rate unused), outputs (u_c, tau)."""
    log_wf, z, kp, kd, cp, cd, cy, cv = x
    wf, zeta = np.exp(log_wf), 0.3 + 1.2 / (1.0 + np.exp(-z))
    aug = np.zeros((3, 3))
    aug[:2, :2] = [[0.0, 1.0], [-wf**2, -2.0 * zeta * wf]]
    aug[1, 2] = wf**2
    E = expm(aug * Ts)  # the filter held over a sample
    Bc = np.hstack([E[:2, 2:], np.zeros((2, 3))])
    Cc = -np.array([[cp, cd], [kp, kd]])
    Dc = -np.array([[0.0, cy, cv, 0.0], [0.0, 0.0, 0.0, 0.0]])
    return E[:2, :2], Bc, Cc, Dc


def figures(model: LinearModel, hw: Hardware, Ts: float, omega: np.ndarray, x: np.ndarray
            ) -> tuple[float, float] | None:
    """(alpha bound, tau noise rms), or None when the loop is unstable."""
    c = controller(x, Ts)
    commands = open_loops(model, hw, c, Ts)["commands"]
    if not loop_modes(commands)["stable"]:
        return None
    G = commands.response(omega)[:, :2, :2]
    S = np.linalg.inv(np.eye(2) - G)
    peak = np.linalg.svd(S - 0.5 * np.eye(2), compute_uv=False)[:, 0].max()
    return 1.0 / peak, controller_noise_rms(model, hw, c, Ts)["tau"]


def search(model: LinearModel, hw: Hardware, Ts: float, bound: float, starts: int, seed: int) -> np.ndarray:
    omega = np.logspace(-3, np.log10(np.pi / Ts * (1 - 1e-9)), 1500)

    def cost(x: np.ndarray) -> float:
        f = figures(model, hw, Ts, omega, x)
        if f is None:
            return 10.0
        alpha, tau = f
        return -alpha + (50.0 * max(0.0, tau - bound) if np.isfinite(bound) else 0.0)

    rng = np.random.default_rng(seed)
    draws = [np.array([np.log(rng.uniform(8, 40)), rng.uniform(-2, 2), rng.uniform(30, 80),
                       rng.uniform(2, 10), rng.uniform(-50, 50), rng.uniform(-5, 5),
                       rng.uniform(-100, 100), rng.uniform(-20, 20)]) for _ in range(starts)]
    stable = sorted((cost(x), i) for i, x in enumerate(draws) if cost(x) < 10.0)
    best = None
    for _, i in stable[:KEPT]:
        r = minimize(cost, draws[i], method="Nelder-Mead",
                     options={"maxiter": 3000, "xatol": 1e-4, "fatol": 1e-6})
        if best is None or r.fun < best.fun:
            best = r
    if best is None:
        raise SystemExit("no stable start: widen the draws")
    return best.x


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_plant_arguments(parser)
    parser.add_argument("--starts", type=int, default=40, help="random starts per bound")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    p, hw, model = loop_of(args, "quiet_fixed_order.py")
    print("tau rms bound (N m) | MIMO disk margin (dB, deg) | tau rms (N m) | u_c rms (N) | "
          "delay limit, friction 0 (samples) | slowest mode (1/s) | w_f (rad/s)")
    for bound in NOISE_BOUNDS_NM:
        x = search(model, hw, p.Ts, bound, args.starts, args.seed)
        r = both_regimes(model, hw, controller(x, p.Ts), p.Ts)
        if not r["stable"]:
            print(f"{bound:g} | unstable in one friction regime")
            continue
        d, noise = r["mimo_disk_margin"], r["noise_rms"]
        print(f"{bound:g} | +-{d['disk_gain_db']:.2f} dB / +-{d['disk_phase_deg']:.1f} deg | "
              f"{noise['tau']:.4f} | {noise['u_c']:.4f} | {r['delay_steps_stable_up_to']} | "
              f"{r['slowest_mode_per_s']:.3f} | {np.exp(x[0]):.1f}")


if __name__ == "__main__":
    main()
