"""Whether identify is biased on the fit's own simulator, per IMU model: one robot (the
coverage test's, delay 2 samples) through the experiment plan on several noise streams,
each log fitted at the true delay without the model-error term, and the standardised error
(estimate - truth) / sigma_noise of each key printed with its mean and mean square over
the streams. A mean near 0 and a mean square near 1 is an unbiased fit whose white sigma
is right; the coverage record's ankle_lag (mean square 2.8 on the MPU-6000) is the
question this bench asks, with the white-tilt IMU as the comparison.

    .venv/bin/python bench/identify_imu_bias.py [--imu mpu6000] [--streams 14] [--duration 30]
                                                [--noise-scale 1]

--noise-scale multiplies the MPU-6000's accelerometer and gyro noise densities: a bias that
stays the same in absolute terms as the noise shrinks is a deterministic difference between
the fit's prediction and the simulator (below about 0.3, the gyro's counts are no longer
dithered by its noise, 5.5 LSB rms at the datasheet's density, and round on their own).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from codegen.outputs import generated_folder  # noqa: E402
from codegen.paths import shipped_params  # noqa: E402
from derive.designs import DEFAULT_DESIGN  # noqa: E402
from derive.params import load  # noqa: E402
from sim.ident.experiment import design, run  # noqa: E402
from sim.ident.identify import identify  # noqa: E402
from sim.ident.log import log_of  # noqa: E402
from sim.ident.sources import on_robot  # noqa: E402
from sim.loop.simulate import Setup  # noqa: E402

# tests/sim/ident/test_identify.py's robot: within +-30 % of scenario 1, two samples of delay
TRUTH = {"m": 4.6494, "M": 2.37, "y_m": 0.038808, "b": 4.512, "cart_coulomb": 0.6045,
         "theta_bias": 0.004705, "cart_lag": 0.02064, "ankle_lag": 0.01976, "delay_steps": 2}
FIRST_STREAM = 100


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--imu", default="", help="[imu] model (default: the file's)")
    ap.add_argument("--streams", type=int, default=14)
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--noise-scale", type=float, default=1.0)
    args = ap.parse_args()
    path = shipped_params()[0]
    params = load(path)
    if args.imu:
        params = params.replace(imu_model=args.imu)
    params = params.replace(
        imu_accel_noise_density=params.imu_accel_noise_density * args.noise_scale,
        imu_gyro_noise_density=params.imu_gyro_noise_density * args.noise_scale)
    setup = Setup(params=params, generated=generated_folder(path, DEFAULT_DESIGN), theta0_deg=0.5)
    plan = replace(design(setup, DEFAULT_DESIGN, args.duration), duration=args.duration)
    keys = [k for k in TRUTH if k != "delay_steps"]
    rows = []
    for stream in range(FIRST_STREAM, FIRST_STREAM + args.streams):
        result = run(on_robot(setup, TRUTH, seed=stream), plan)
        if result.fell[0] or result.excitation_stopped_at is not None:
            print(f"stream {stream}: the plan is not safe", file=sys.stderr)
            continue
        delay = TRUTH["delay_steps"]
        fit = identify(params, log_of(result), delays=range(delay, delay + 1), structure=False)
        rows.append([(fit.estimate[k] - TRUTH[k]) / fit.std_noise[k] for k in keys])
        print(f"stream {stream}: " + " ".join(f"{k} {z:+.2f}" for k, z in zip(keys, rows[-1],
                                                                              strict=True)))
    z = np.array(rows)
    print(f"imu {params.imu_model} (noise x{args.noise_scale:g}), {len(rows)} streams, "
          f"{args.duration:g} s logs")
    for k, mean, square in zip(keys, z.mean(axis=0), (z ** 2).mean(axis=0), strict=True):
        print(f"  {k:13s} mean {mean:+.2f} (+-{1 / np.sqrt(len(rows)):.2f})  mean square {square:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
