"""How robust can any linear controller be at the file's [hardware], and at what torque noise?
(numbers printed, never asserted). H-infinity synthesis (python-control hinfsyn, slycot) on
the coupled loop's linear plant with its lags, IMU filter and delay line (the plant of
bench/quiet_frontier.py), judged by sim/study/linear.py both_regimes (with and without the
cart's friction) like the shipped designs.

The problem: a disturbance d at both plant inputs and the IMU's noise n (scaled by sigma)
enter; the output is u + d/2, whose map from d is S - I/2 at the plant input, the matrix the
MIMO disk margin is taken of (alpha = 1 / max sigma_max(S - I/2)). So as sigma goes to 0 the
optimum gamma bounds the unstructured disk margin any linear controller can reach (alpha
<= 1/gamma), and a larger sigma trades margin for less torque noise. A second sweep adds the
torque command through a weight that rises above a corner frequency (`--rho`, `--corner`),
so the noise the controller passes above crossover costs more. The encoder's y gets a
tiny noise (1e-3) so the problem is regular; the synthesis runs in continuous time on the
bilinear transform of the discrete plant, which keeps the H-infinity norm, and the
controller is mapped back the same way.

    .venv/bin/python bench/quiet_hinf.py [--params params/scenario1.toml] [--sigma 0.001,...]
        [--rho 0.1,0.3,1,3] [--corner 10]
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

from derive.record import LinearModel  # noqa: E402
from sim.study.linear import both_regimes  # noqa: E402

Y_NOISE = 1e-3  # the encoder channel's regularising noise
WEIGHT_POLE = 3000.0  # rad/s: where the torque weight levels off
SIGMA_WEIGHTED = 0.001  # the noise channel's weight beside the torque weight


def tustin_to_continuous(A, B, C, D, Ts: float):  # noqa: ANN001, ANN201
    """The continuous system H_c(s) = H_d((1 + s Ts/2) / (1 - s Ts/2))."""
    a, eye = Ts / 2.0, np.eye(A.shape[0])
    inv = np.linalg.inv(eye + A)
    Ac = inv @ (A - eye) / a
    return Ac, inv @ B / a, C @ (eye - a * Ac), D - C @ inv @ B


def generalised_plant(plant: tuple[np.ndarray, ...], sigma: float, Ts: float,
                      weight: tuple[float, float] | None = None) -> tuple[np.ndarray, ...]:
    """Inputs [d (2), n_theta, n_y, u (2)], outputs [u + d/2 (2), (W tau,) theta seen +
    sigma n_theta, y + Y_NOISE n_y]. `weight` (rho, corner) adds the torque command through
    W(s) = rho (s/corner + 1)/(s/WEIGHT_POLE + 1), which rises above the corner: the torque
    the noise drives at high frequency costs more than at crossover."""
    import control as ct

    A, B, C, _ = plant
    n = A.shape[0]
    Bg = np.hstack([B, np.zeros((n, 2)), B])
    Cg = np.vstack([np.zeros((2, n)), C])
    D = np.zeros((4, 6))
    D[:2, :2], D[:2, 4:] = 0.5 * np.eye(2), np.eye(2)
    D[2, 2], D[3, 3] = sigma, Y_NOISE
    if weight is None:
        return A, Bg, Cg, D
    rho, corner = weight
    W = ct.c2d(ct.tf([rho / corner, rho], [1.0 / WEIGHT_POLE, 1.0]), Ts, "tustin")
    W = ct.ss(W)
    Aw, Bw, Cw, Dw = (np.asarray(M) for M in (W.A, W.B, W.C, W.D))
    m = Aw.shape[0]
    A2 = np.block([[A, np.zeros((n, m))], [np.zeros((m, n)), Aw]])
    B2 = np.vstack([Bg, np.zeros((m, 6))])
    B2[n:, 5] = Bw[:, 0]                       # the weight's input: the torque command
    C2 = np.vstack([np.hstack([Cg[:2], np.zeros((2, m))]), np.hstack([np.zeros((1, n)), Cw]),
                    np.hstack([Cg[2:], np.zeros((2, m))])])
    D2 = np.vstack([D[:2], np.zeros((1, 6)), D[2:]])
    D2[2, 5] = Dw[0, 0]
    return A2, B2, C2, D2


def synthesise(plant: tuple[np.ndarray, ...], sigma: float, Ts: float,
               weight: tuple[float, float] | None = None) -> tuple[float, tuple]:
    """(gamma, the discrete controller as loop_figures takes it: inputs theta, y, y_dot,
    theta_dot)."""
    import control as ct

    P = ct.ss(*tustin_to_continuous(*generalised_plant(plant, sigma, Ts, weight), Ts))
    K, _, gamma, _ = ct.hinfsyn(P, 2, 2)
    Kd = ct.c2d(K, Ts, "tustin")
    Ak, Bk, Ck, Dk = (np.asarray(M) for M in (Kd.A, Kd.B, Kd.C, Kd.D))
    unused = np.zeros((Ak.shape[0], 2))  # y_dot and theta_dot
    return float(gamma), (Ak, np.hstack([Bk, unused]), Ck, np.hstack([Dk, np.zeros((2, 2))]))


def row(label: str, model: LinearModel, hw, Ts: float, gamma: float, controller: tuple) -> str:  # noqa: ANN001
    r = both_regimes(model, hw, controller, Ts)
    if not r["stable"]:
        return f"{label} | {gamma:.3f} | unstable at the discrete plant"
    d, noise = r["mimo_disk_margin"], r["noise_rms"]
    return (f"{label} | {gamma:.3f} ({1 / gamma:.3f}) | +-{d['disk_gain_db']:.2f} dB / "
            f"+-{d['disk_phase_deg']:.1f} deg | {noise['tau']:.4f} | {noise['u_c']:.4f} | "
            f"{r['delay_steps_stable_up_to']} | {r['slowest_mode_per_s']:.2g} | {controller[0].shape[0]}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_plant_arguments(parser)
    parser.add_argument("--sigma", default="0.001,0.005,0.01,0.02,0.04",
                        help="weights of the IMU noise channel, comma-separated, each above 0 (rad per rad)")
    parser.add_argument("--rho", default="0.1,0.3,1,3",
                        help="gains of the rising torque weight, comma-separated (N m per N m)")
    parser.add_argument("--corner", type=float, default=10.0, help="the torque weight's corner (rad/s)")
    args = parser.parse_args()
    p, hw, model = loop_of(args, "quiet_hinf.py")
    plant = delayed_plant(model, hw, p.Ts)
    columns = ("gamma (alpha bound) | MIMO disk margin (dB, deg) | tau rms (N m) | u_c rms (N) | "
               "delay limit, friction 0 | slowest mode (1/s) | controller order")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the bilinear map of a near-integrator is ill-conditioned
        print(f"A flat weight on the IMU noise\nsigma | {columns}")
        for sigma in (float(s) for s in args.sigma.split(",")):
            print(row(f"{sigma:g}", model, hw, p.Ts, *synthesise(plant, sigma, p.Ts)))
        print(f"\nsigma {SIGMA_WEIGHTED:g}, the torque through W(s) = rho (s/{args.corner:g} + 1)/"
              f"(s/{WEIGHT_POLE:g} + 1)\nrho | {columns}")
        for rho in (float(s) for s in args.rho.split(",")):
            found = synthesise(plant, SIGMA_WEIGHTED, p.Ts, (rho, args.corner))
            print(row(f"{rho:g}", model, hw, p.Ts, *found))


if __name__ == "__main__":
    main()
