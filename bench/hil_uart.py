"""HIL over the emulated UART: wall time of 1000 control steps (10 s of scenario 1) per
design, and what the link carried. The issue's goal: under 30 s for 1000 steps.

    .venv/bin/python bench/hil_uart.py
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from derive.params import load  # noqa: E402
from sim.board.hil import hil  # noqa: E402
from sim.loop.simulate import Setup  # noqa: E402


def main() -> None:
    print("design        steps  fell   wall (s)  exchanges/s  theta diff  frames bad/lost")
    for design in ("ankle-assist", "corrected", "paper"):
        setup = Setup(params=load(REPO / "params" / "scenario1.toml"),
                      generated=REPO / "generated" / design / "scenario1", duration=10.0)
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            r = hil(setup, Path(tmp), io="uart")
            total = time.perf_counter() - start
        c = r["link_counters"]
        exchanges = r["steps"] + r["arming_samples"]
        print(f"{design:13} {r['steps']:5}  {str(r['fell']):5}  {r['wall_s']:8.2f}  "
              f"{exchanges / r['wall_s']:11.0f}  {r['max_abs_diff_vs_sim']:10.3g}  "
              f"{c['frames_bad']}/{c['frames_lost']}   (with build and host run {total:.1f} s)")


if __name__ == "__main__":
    main()
