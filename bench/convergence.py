"""Convergence of the simulator's RK4 substeps (numbers printed, never asserted).

    .venv/bin/python bench/convergence.py

For each substep count, the largest |theta| difference over a 10 s coupled run from
2 degrees against a reference at 64 substeps, per design, on ideal hardware (so no noise
or lag hides the integration error) and on the default hardware.
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from derive.params import load  # noqa: E402
from sim.loop import simulate as sim  # noqa: E402
from sim.loop.hardware import Hardware  # noqa: E402

COUNTS = (1, 2, 4, 10)
REFERENCE = 64


def run(setup: sim.Setup, substeps: int) -> tuple[np.ndarray, float]:
    sim.SUBSTEPS = substeps
    start = time.perf_counter()
    theta = sim.loop.simulate(setup).theta[:, 0]
    return theta, time.perf_counter() - start


def main() -> None:
    p = load(REPO / "params" / "scenario1.toml")
    print("design        hardware  substeps  max|dtheta| vs 64 (rad)  wall (s)")
    for design in ("paper", "corrected", "ankle-assist"):
        for label, hw in (("ideal", Hardware.ideal()), ("default", None)):
            setup = sim.Setup(params=p, generated=REPO / "generated" / design / "scenario1",
                              hardware=hw)
            setup = replace(setup, duration=10.0 if design == "ankle-assist" else 0.6)
            reference, _ = run(setup, REFERENCE)
            for n in COUNTS:
                theta, wall = run(setup, n)
                print(f"{design:13s} {label:8s}  {n:8d}  {np.abs(theta - reference).max():23.2e}"
                      f"  {wall:8.2f}")


if __name__ == "__main__":
    main()
