"""How robust can any linear controller be at the file's [hardware], and at what torque noise?
(numbers printed, never asserted). H-infinity synthesis (python-control hinfsyn, slycot) on
the coupled loop's linear plant with its lags, IMU filter and delay line (the plant of
bench/quiet_frontier.py), judged by sim/linear.py loop_figures like the shipped designs.

The problem: a disturbance d at both plant inputs and the IMU's noise n (scaled by sigma)
enter; the output is u + d/2, whose map from d is S - I/2 at the plant input, the matrix the
MIMO disk margin is taken of (alpha = 1 / max sigma_max(S - I/2)). So with sigma = 0 the
optimum gamma bounds the unstructured disk margin any linear controller can reach (alpha
<= 1/gamma), and a larger sigma trades margin for less torque noise. The encoder's y gets a
tiny noise (1e-3) so the problem is regular; the synthesis runs in continuous time on the
bilinear transform of the discrete plant, which keeps the H-infinity norm, and the
controller is mapped back the same way.

    .venv/bin/python bench/quiet_hinf.py [--params params/scenario1.toml] [--sigma 0.001,0.005,0.01,0.02,0.04]
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "bench"))

from quiet_frontier import add_plant_arguments, delayed_plant, loop_of  # noqa: E402

from sim.linear import loop_figures  # noqa: E402

Y_NOISE = 1e-3  # the encoder channel's regularising noise


def tustin_to_continuous(A, B, C, D, Ts: float):  # noqa: ANN001, ANN201
    """The continuous system H_c(s) = H_d((1 + s Ts/2) / (1 - s Ts/2))."""
    a, eye = Ts / 2.0, np.eye(A.shape[0])
    inv = np.linalg.inv(eye + A)
    Ac = inv @ (A - eye) / a
    return Ac, inv @ B / a, C @ (eye - a * Ac), D - C @ inv @ B


def generalised_plant(plant: tuple[np.ndarray, ...], sigma: float) -> tuple[np.ndarray, ...]:
    """Inputs [d (2), n_theta, n_y, u (2)], outputs [u + d/2 (2), theta seen + sigma n_theta,
    y + Y_NOISE n_y]."""
    A, B, C, _ = plant
    n = A.shape[0]
    Bg = np.hstack([B, np.zeros((n, 2)), B])
    Cg = np.vstack([np.zeros((2, n)), C])
    D = np.zeros((4, 6))
    D[:2, :2], D[:2, 4:] = 0.5 * np.eye(2), np.eye(2)
    D[2, 2], D[3, 3] = sigma, Y_NOISE
    return A, Bg, Cg, D


def synthesise(plant: tuple[np.ndarray, ...], sigma: float, Ts: float) -> tuple[float, tuple]:
    """(gamma, the discrete controller as loop_figures takes it: inputs theta, y, y_dot)."""
    import control as ct

    P = ct.ss(*tustin_to_continuous(*generalised_plant(plant, sigma), Ts))
    K, _, gamma, _ = ct.hinfsyn(P, 2, 2)
    Kd = ct.c2d(K, Ts, "tustin")
    Ak, Bk, Ck, Dk = (np.asarray(M) for M in (Kd.A, Kd.B, Kd.C, Kd.D))
    no_rate = np.zeros((Ak.shape[0], 1))
    return float(gamma), (Ak, np.hstack([Bk, no_rate]), Ck, np.hstack([Dk, np.zeros((2, 1))]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_plant_arguments(parser)
    parser.add_argument("--sigma", default="0.001,0.005,0.01,0.02,0.04",
                        help="weights of the IMU noise channel, comma-separated, each above 0 (rad per rad)")
    args = parser.parse_args()
    p, hw, design = loop_of(args, "quiet_hinf.py")
    plant = delayed_plant(design, hw, p.Ts)
    print("sigma | gamma (alpha bound) | MIMO disk margin (dB, deg) | tau rms (N m) | u_c rms (N) | "
          "delay limit, friction 0 | slowest mode (1/s) | controller order")
    for sigma in (float(s) for s in args.sigma.split(",")):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the bilinear map of a near-integrator is ill-conditioned
            gamma, controller = synthesise(plant, sigma, p.Ts)
        r = loop_figures(design, hw, controller, p.Ts)
        if not r["stable"]:
            print(f"{sigma:g} | {gamma:.3f} | unstable at the discrete plant")
            continue
        d, noise = r["mimo_disk_margin"], r["noise_rms"]
        print(f"{sigma:g} | {gamma:.3f} ({1 / gamma:.3f}) | +-{d['disk_gain_db']:.2f} dB / "
              f"+-{d['disk_phase_deg']:.1f} deg | {noise['tau']:.4f} | {noise['u_c']:.4f} | "
              f"{r['delay_steps_stable_up_to']} | {r['slowest_mode_per_s']:.2g} | {controller[0].shape[0]}")


if __name__ == "__main__":
    main()
