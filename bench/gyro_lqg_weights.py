"""Choose the gyro-LQG's weights ([lqg] in the parameter file, derive/lqg.py Weights) against
the gate's linear figures in both friction regimes (sim/study/linear.py both_regimes): the
MIMO disk margin at the plant inputs without friction and with the cart's Coulomb friction
linearised near rest, the slowest closed-loop mode, the ankle torque and cart force that
the IMU's noise alone commands, and how often that torque changes sign (the goals table's
count, +-0.01 N m hysteresis, on 60 s of the linear loop driven by the IMU's noise; the
worse regime). A seeded random search in log space, then a local one around the best;
prints the candidates that meet every target, best disk margin first, the delay limit of
the winner, and the frontier: the best disk margin found at each bound on the sign changes.

    .venv/bin/python bench/gyro_lqg_weights.py [--params FILE] [--imu mpu6000] [--trials 400] [--seed 0]

The weights it prints are the [lqg] defaults of derive/params.py; rerun it after a change of
the robot or its hardware, and set them in your file.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from codegen.programs import IMU_MODULE, committed, design  # noqa: E402
from derive.lqg import Weights, linear_controller  # noqa: E402
from derive.lqg import design as lqg_design  # noqa: E402
from derive.params import load  # noqa: E402
from sim.loop.hardware import Hardware  # noqa: E402
from sim.loop.simulate import SIGN_BAND, sign_changes  # noqa: E402
from sim.study.linear import both_regimes, controller_noise_series, friction_regimes  # noqa: E402

TARGETS = {"disk_gain_db": 6.0, "disk_phase_deg": 35.0, "slowest_mode_per_s": -0.5,
           "tau_rms": 0.05, "u_c_rms": 0.3, "sign_changes_per_s": 5.0}
RANGES = {"q_theta": (-3, 3), "q_y": (0, 5), "q_tau_integral": (-3, 3), "r_u": (-4, 1),
          "r_tau": (-3, 3), "w_torque": (-2, 2), "w_force": (-1, 4), "w_bias": (-6, -3),
          "r_dtau": (-2, 4), "r_duc": (-4, 1)}
NOISE_S = 60.0
FRONTIER = (5.0, 10.0, 20.0, 40.0)  # sign changes per s


def figures(p, d, weights: dict[str, float], delay_limit: bool = False) -> dict[str, object] | None:  # noqa: ANN001
    """The worst of both friction regimes, or None for a loop unstable in either."""
    A, B = d.linearisation.A, np.column_stack([d.linearisation.B[:, 0], d.linearisation.B_tau])
    accel = committed(IMU_MODULE).accel_tilt_linear(p.imu_mount_height, p.g)
    tuned = p.replace(**{f"lqg_{k}": v for k, v in weights.items()})
    try:
        c = lqg_design(A, B, tuned, accel, Weights.of(tuned))
    except (np.linalg.LinAlgError, ValueError):
        return None
    ctrl, hw, lin = linear_controller(c, p.Ts), Hardware.of(p), d.linear_model()
    f = both_regimes(lin, hw, ctrl, p.Ts, delay_limit)
    if not f["stable"]:
        return None
    rates = []
    for plant in friction_regimes(lin).values():
        out = controller_noise_series(plant, hw, ctrl, p.Ts, int(round(NOISE_S / p.Ts)))
        rates.append(sign_changes(out[:, 1], SIGN_BAND["tau"]) / NOISE_S)
    return {"disk_gain_db": f["mimo_disk_margin"]["disk_gain_db"],
            "disk_phase_deg": f["mimo_disk_margin"]["disk_phase_deg"],
            "slowest_mode_per_s": f["slowest_mode_per_s"],
            "tau_rms": f["noise_rms"]["tau"], "u_c_rms": f["noise_rms"]["u_c"],
            "sign_changes_per_s": max(rates),
            "delay_limit": [r["delay_steps_stable_up_to"] for r in f["regimes"].values()]
            if delay_limit else None,
            "order": c.n, "basis": c.basis}


def meets(f: dict[str, object]) -> bool:
    return (f["disk_gain_db"] >= TARGETS["disk_gain_db"] and f["disk_phase_deg"] >= TARGETS["disk_phase_deg"]
            and f["slowest_mode_per_s"] <= TARGETS["slowest_mode_per_s"]
            and f["tau_rms"] <= TARGETS["tau_rms"] and f["u_c_rms"] <= TARGETS["u_c_rms"]
            and f["sign_changes_per_s"] <= TARGETS["sign_changes_per_s"])


def score(f: dict[str, object] | None) -> float:
    """The disk margin, less a penalty for each target missed."""
    if f is None:
        return -np.inf
    penalty = (max(0.0, f["slowest_mode_per_s"] - TARGETS["slowest_mode_per_s"]) * 20
               + max(0.0, f["tau_rms"] / TARGETS["tau_rms"] - 1.0) * 10
               + max(0.0, f["u_c_rms"] / TARGETS["u_c_rms"] - 1.0) * 10
               + max(0.0, TARGETS["disk_phase_deg"] - f["disk_phase_deg"]) * 0.1
               + max(0.0, f["sign_changes_per_s"] / TARGETS["sign_changes_per_s"] - 1.0) * 3)
    return f["disk_gain_db"] - penalty


def search(p, d, trials: int, seed: int = 0) -> list[tuple[float, dict, dict]]:  # noqa: ANN001
    rng = np.random.default_rng(seed)
    start = {k: float(p.__dict__[f"lqg_{k}"]) for k in RANGES}
    first = figures(p, d, start)
    best = [(score(first), start, first)]
    for i in range(trials):
        if i < trials // 2:
            w = {k: 10 ** rng.uniform(*r) for k, r in RANGES.items()}
        else:
            _, centre, _ = max(best, key=lambda b: b[0])
            w = {k: v * 10 ** rng.normal(0, 0.25) for k, v in centre.items()}
        f = figures(p, d, w)
        best.append((score(f), w, f))
    return sorted((b for b in best if b[2] is not None), key=lambda b: -b[0])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", type=Path, default=Path("params/scenario1.toml"))
    ap.add_argument("--imu", default="mpu6000")
    ap.add_argument("--trials", type=int, default=400)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    p = load(args.params).replace(imu_model=args.imu)
    d = design(p, "gyro-lqg")
    ranked = search(p, d, args.trials, args.seed)
    for s, w, f in ranked[:5]:
        print(f"score {s:.3f} meets {meets(f)}: " + ", ".join(f"{k} {v:.3g}" for k, v in f.items()
                                                             if isinstance(v, float)))
        print("  [lqg] " + ", ".join(f"{k} = {v:.3g}" for k, v in w.items()))
    s, w, _ = ranked[0]
    final = figures(p, d, {k: float(f"{v:.3g}") for k, v in w.items()}, delay_limit=True)
    print("the winner, weights rounded to 3 digits:", final)
    print("the frontier: the best disk margin among the candidates that meet every other target")
    for bound in FRONTIER:
        ok = [f for _, _, f in ranked if f["sign_changes_per_s"] <= bound
              and meets({**f, "disk_gain_db": np.inf, "disk_phase_deg": np.inf, "sign_changes_per_s": 0.0})]
        top = max(ok, key=lambda f: f["disk_gain_db"], default=None)
        print(f"  <= {bound:g} sign changes/s: " + ("none found" if top is None else
              f"+-{top['disk_gain_db']:.2f} dB / +-{top['disk_phase_deg']:.1f} deg "
              f"({top['sign_changes_per_s']:.1f}/s, tau {top['tau_rms']:.3g} N m rms)"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
