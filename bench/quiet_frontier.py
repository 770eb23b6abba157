"""Can any linear controller be quiet and robust at the file's [hardware]? (numbers printed,
never asserted). Issue 20's section 3 asks, at the default hardware, for a steady ankle torque
of at most 0.05 N m rms with a MIMO disk margin of at least +-6 dB / +-35 degrees.

A grid of LQG controllers (LQR on the coupled loop's linear plant with its lags, IMU filter and
delay line, sim/study/linear.py sampled_plant; a Kalman predictor from the IMU's and the encoder's noise, so
the commands have no direct feed-through of the noisy tilt) is judged by the same analysis as
the shipped designs (sim/study/linear.py both_regimes: with and without the cart's friction).
It prints every stable design, and the frontier: the best disk margin found below each
torque-noise bound.

    .venv/bin/python bench/quiet_frontier.py [--params params/scenario1.toml] [--design ankle-assist]
"""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

import numpy as np
import scipy.linalg as la

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from codegen.outputs import Generated  # noqa: E402
from derive.params import Params, load  # noqa: E402
from derive.record import LinearModel  # noqa: E402
from sim.loop.hardware import Hardware  # noqa: E402
from sim.study.linear import both_regimes, delayed, sampled_plant  # noqa: E402

# LQR: theta, y - y_eq; r_u, r_tau on the commands. Kalman: process noise at the actuators.
GRID = {"q_theta": (1e2, 1e3), "q_y": (1e1, 1e2, 1e3), "r_u": (1e-3, 1e-2, 1e-1),
        "r_tau": (0.1, 1.0, 10.0), "w_tau": (1e-2, 1e-1, 1.0), "w_u": (1e-1, 1.0, 10.0)}
NOISE_BOUNDS_NM = (0.05, 0.1, 0.15, 0.2, 0.3, 0.5)


def delayed_plant(model: LinearModel, hw: Hardware, Ts: float) -> tuple[np.ndarray, ...]:
    """(A, B, C, Gamma): the plant with its delay line (sim/study/linear.py delayed); C gives the
    IMU-filtered tilt and the encoder's y; Gamma the plant's own input matrix (the disturbances)."""
    Phi, Gam, Cm = sampled_plant(model, hw, Ts)
    A, B = delayed(Phi, Gam, int(hw.delay_steps))
    n_p, n = Phi.shape[0], A.shape[0]
    C = np.zeros((2, n))
    C[:, :n_p] = Cm[:2]
    G = np.zeros((n, 2))
    G[:n_p] = Gam
    return A, B, C, G


def lqg(plant: tuple[np.ndarray, ...], hw: Hardware, w: dict[str, float]) -> tuple[np.ndarray, ...]:
    """(Ac, Bc, Cc, Dc) of the LQG predictor controller, inputs (theta, y, y_dot, theta_dot),
    outputs (u_c, tau)."""
    A, B, C, G = plant
    n = A.shape[0]
    Q = np.zeros((n, n))
    Q[0, 0], Q[2, 2] = w["q_theta"], w["q_y"]
    R = np.diag([w["r_u"], w["r_tau"]])
    X = la.solve_discrete_are(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ X @ B, B.T @ X @ A)
    W = G @ np.diag([w["w_u"], w["w_tau"]]) @ G.T + 1e-14 * np.eye(n)
    V = np.diag([float(hw.theta_noise) ** 2, float(hw.encoder_resolution) ** 2 / 12.0 + 1e-16])
    Y = la.solve_discrete_are(A.T, C.T, W, V)
    L = A @ Y @ C.T @ np.linalg.inv(C @ Y @ C.T + V)
    unused = np.zeros((n, 2))  # y_dot and theta_dot
    return A - B @ K - L @ C, np.hstack([L, unused]), -K, np.zeros((2, 4))


def add_plant_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--params", type=Path, default=REPO / "params" / "scenario1.toml")
    parser.add_argument("--design", default="ankle-assist", help="whose record gives the plant")


def loop_of(args: argparse.Namespace, bench: str) -> tuple[Params, Hardware, LinearModel]:
    """The parameter file, its [hardware] and the generated design whose linear plant the quiet
    benches search on; a position-servo ankle is refused (they model a torque command)."""
    p = load(args.params)
    hw = Hardware.of(p)
    if hw.servo is not None:
        raise SystemExit(f"bench/{bench} models a torque-commanded ankle; this file's "
                         "ankle_interface is position")
    return p, hw, Generated.fresh(args.params, args.design).record.linear


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_plant_arguments(parser)
    p, hw, model = loop_of(parser.parse_args(), "quiet_frontier.py")
    plant = delayed_plant(model, hw, p.Ts)
    found = []
    print("q_theta q_y r_u r_tau w_tau w_u | tau rms (N m)  u_c rms (N)  MIMO disk (dB, deg)  "
          "slowest (1/s)")
    for values in itertools.product(*GRID.values()):
        w = dict(zip(GRID, values, strict=True))
        try:
            controller = lqg(plant, hw, w)
            r = both_regimes(model, hw, controller, p.Ts, delay_limit=False)
        except (np.linalg.LinAlgError, ValueError):
            continue
        if not r["stable"]:
            continue
        d = r["mimo_disk_margin"]
        found.append((r["noise_rms"]["tau"], d["disk_gain_db"], d["disk_phase_deg"], controller))
        print(" ".join(f"{v:g}" for v in values), f"| {r['noise_rms']['tau']:.4f}  "
              f"{r['noise_rms']['u_c']:.4f}  {d['disk_gain_db']:.2f} {d['disk_phase_deg']:.1f}  "
              f"{r['slowest_mode_per_s']:.3f}")
    print(f"\n{len(found)} stable designs of {np.prod([len(v) for v in GRID.values()])}. Frontier:")
    print("tau rms bound (N m) | best MIMO disk margin found (dB, deg) | its tau rms, delay limit")
    for bound in NOISE_BOUNDS_NM:
        under = [f for f in found if f[0] <= bound]
        if not under:
            print(f"{bound:g} | none")
            continue
        best = max(under, key=lambda f: f[1])
        limit = both_regimes(model, hw, best[3], p.Ts)["delay_steps_stable_up_to"]
        print(f"{bound:g} | +-{best[1]:.2f} dB / +-{best[2]:.1f} deg | {best[0]:.4f}, {limit}")


if __name__ == "__main__":
    main()
