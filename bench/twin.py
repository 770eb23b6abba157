"""The register-level twin's speed, and its lockstep under load: the filled-in STM32F405
board's 10 s closed loop (the default design, scenario 1) alone, then beside `--busy` and
more spinning processes; the ticks per second of each, and the sha256 of the telemetry and
of the plant's trajectory, which must not change.

    .venv/bin/python bench/twin.py [--busy 2] [--duration 10]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import multiprocessing
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))


def _spin() -> None:
    while True:
        pass


def run(image, duration: float) -> tuple[float, int, str, str]:  # noqa: ANN001
    from derive.designs import DEFAULT_DESIGN
    from derive.params import load
    from derive.safety import safety_constants
    from sim.board.twin.link import TwinLink
    from sim.loop.simulate import Setup, simulate

    params = load(REPO / "params" / "scenario1.toml")
    setup = Setup(params=params, generated=REPO / "generated" / DEFAULT_DESIGN / "scenario1",
                  duration=duration, theta0_deg=2.0)
    link = TwinLink(image, params.Ts, arm_samples=int(safety_constants(params)["arm_samples"]))
    start = time.perf_counter()
    result = simulate(replace(setup, runs=1, external=link))
    wall = time.perf_counter() - start
    frames = hashlib.sha256(json.dumps(link.telemetry, sort_keys=True, default=str).encode())
    plant = hashlib.sha256(result.theta.tobytes() + result.y.tobytes())
    return wall, link.periods, frames.hexdigest()[:16], plant.hexdigest()[:16]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--busy", type=int, default=2, help="most spinning processes beside it")
    parser.add_argument("--duration", type=float, default=10.0, help="s of robot time")
    args = parser.parse_args()
    from codegen.firmware import build
    from derive.designs import DEFAULT_DESIGN
    from sim.board.twin.boards import write_board

    with tempfile.TemporaryDirectory() as tmp:
        board = write_board(Path(tmp) / "board")
        image = build(REPO / "generated" / DEFAULT_DESIGN / "scenario1", Path(tmp) / "build",
                      "flight", board=board)
        hashes = set()
        for busy in range(args.busy + 1):
            spinners = [multiprocessing.Process(target=_spin, daemon=True) for _ in range(busy)]
            for p in spinners:
                p.start()
            try:
                wall, periods, frames, plant = run(image, args.duration)
            finally:
                for p in spinners:
                    p.terminate()
            hashes.add((frames, plant))
            print(f"busy {busy}: {args.duration:g} s of robot time ({periods} ticks, arming "
                  f"included) in {wall:.2f} s wall: {periods / wall:.0f} ticks/s; telemetry "
                  f"sha256 {frames}, plant {plant}")
        print(f"lockstep: {'the same bytes in every run' if len(hashes) == 1 else 'RUNS DIFFER'}")


if __name__ == "__main__":
    main()
