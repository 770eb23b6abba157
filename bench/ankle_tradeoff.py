"""The ankle loop's trade-off (numbers printed, never asserted): for a grid of ankle poles
and observer poles, scenario 1 at its [hardware], the linearised loop's IMU-noise torque (rms),
MIMO disk margin and delay limit (sim/study/linear.py), each controller generated for real.

    .venv/bin/python bench/ankle_tradeoff.py [--poles -4 -6 -8] [--observer -10 -20 -40]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from codegen.generate import generate_params  # noqa: E402
from derive.errors import UserError  # noqa: E402
from derive.params import load  # noqa: E402
from sim.loop.hardware import Hardware  # noqa: E402
from sim.study.linear import analyse, noise_rms  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--params", type=Path, default=REPO / "params" / "scenario1.toml")
    parser.add_argument("--poles", type=float, nargs="+", default=[-3.0, -4.0, -5.0, -6.0, -8.0],
                        help="1/s, the ankle loop's double pole")
    parser.add_argument("--observer", type=float, nargs="+", default=[-10.0, -15.0, -20.0, -30.0, -40.0],
                        help="1/s, the theta_dot observer's pole")
    parser.add_argument("--omega-m", type=float, nargs="+", default=None,
                        help="rad/s, the cart's reference model (default: the file's)")
    args = parser.parse_args()
    base = load(args.params)
    omegas = args.omega_m or [base.omega_m]
    print("omega_m  pole  observer  tau noise rms (N m)  MIMO disk (dB, deg)  delay limit (friction 0)  "
          "slowest mode, gains held (1/s)")
    with tempfile.TemporaryDirectory() as tmp:
        for omega_m, pole, s_a in ((w, q, o) for w in omegas for q in args.poles for o in args.observer):
            if True:
                p = base.replace(ankle_poles=(pole, pole), ankle_observer_pole=s_a, omega_m=omega_m)
                try:
                    folder = generate_params([p], Path(tmp) / f"{omega_m}_{pole}_{s_a}", ("ankle-assist",))[0]
                except UserError as exc:
                    print(f"{omega_m:7.1f} {pole:5.1f} {s_a:8.1f}  refused: {exc}")
                    continue
                r = analyse(p, folder, Hardware.of(p).with_values(cart_coulomb=0.0))
                noise = noise_rms(p, folder)["tau"]
                d = r["mimo_disk_margin"]
                disk = f"{d['disk_gain_db']:6.2f} {d['disk_phase_deg']:6.1f}"
                print(f"{omega_m:7.1f} {pole:5.1f} {s_a:8.1f}  {noise:19.3f}  {disk}  "
                      f"{r['delay_steps_stable_up_to']!s:>24}  {r['slowest_mode_gains_held_per_s']:8.3f}")


if __name__ == "__main__":
    main()
