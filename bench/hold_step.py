"""The simulator's hold step compiled (sim/loop/hold.py) against the numpy hold_step it replaces:
the wall time of one coupled run of 10 s, ankle-assist on scenario 1 with the default
hardware, at 1, 50 and 2000 runs in a batch, and the largest difference in theta between
the two (numbers printed, never asserted).

    .venv/bin/python bench/hold_step.py
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from derive.params import load  # noqa: E402
from sim.loop import hold  # noqa: E402
from sim.loop.simulate import Setup, simulate  # noqa: E402

REPEATS = 3


def _timed(setup: Setup, mode: str) -> tuple[float, np.ndarray]:
    os.environ["BALANCE_HOLD"] = mode
    hold.library.cache_clear()
    simulate(setup)  # the library built and loaded, the controller imported
    best, theta = np.inf, None
    for _ in range(REPEATS):
        start = time.perf_counter()
        theta = simulate(setup).theta
        best = min(best, time.perf_counter() - start)
    return best, theta


def main() -> None:
    p = load(REPO / "params" / "scenario1.toml")
    print("runs  numpy (s)  compiled (s)  speed-up  max|dtheta| (rad)")
    for runs in (1, 50, 2000):
        setup = Setup(p, REPO / "generated" / "ankle-assist" / "scenario1", runs=runs,
                      theta0=np.deg2rad(np.linspace(1.0, 3.0, runs)))
        slow, a = _timed(setup, "numpy")
        fast, b = _timed(setup, "compiled")
        print(f"{runs:>4}  {slow:9.3f}  {fast:12.3f}  {slow / fast:7.2f}x  {np.nanmax(np.abs(a - b)):.2g}")


if __name__ == "__main__":
    main()
