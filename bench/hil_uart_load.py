"""HIL over the emulated UART under load: one faulted run alone, then the same run beside
`--busy` processes that each keep a core busy (at the run's priority, or with `--nice` at a
lower one for the run), and whether their telemetry logs and outcomes are the same bytes.

    .venv/bin/python bench/hil_uart_load.py [--busy 2] [--nice 19] [--duration 3]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
FAULTS = ("drop@0.5", "servo-silent@0.7", "corrupt@1.2")
WHERE = ("wall_s", "log", "elf", "flight_elf")  # a run's time and its paths


def run(tmp: Path, name: str, duration: float, nice: int) -> tuple[float, bytes, dict]:
    log = tmp / f"{name}.csv"
    faults = [arg for f in FAULTS for arg in ("--fault", f)]
    command = [str(REPO / ".venv" / "bin" / "balance"), "hil", "--io", "uart", "--params",
               str(REPO / "params" / "scenario1.toml"), "--duration", str(duration), *faults,
               "--log", str(log), "--json"]
    start = time.perf_counter()
    done = subprocess.run(["nice", "-n", str(nice), *command], capture_output=True, text=True,
                          check=True, cwd=REPO)
    wall = time.perf_counter() - start
    out = {k: v for k, v in json.loads(done.stdout).items() if k not in WHERE}
    return wall, log.read_bytes(), out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--busy", type=int, default=2)
    parser.add_argument("--nice", type=int, default=0, help="the loaded run's nice value")
    parser.add_argument("--duration", type=float, default=3.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-hil-load-") as name:
        tmp = Path(name)
        wall_alone, log_alone, out_alone = run(tmp, "alone", args.duration, 0)
        busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
                for _ in range(args.busy)]
        try:
            wall_busy, log_busy, out_busy = run(tmp, "loaded", args.duration, args.nice)
        finally:
            for proc in busy:
                proc.kill()
                proc.wait()
    print(f"faults {', '.join(FAULTS)}; {args.duration} s of scenario 1, ankle-assist; "
          f"{os.cpu_count()} cores")
    for label, wall, log in (("alone", wall_alone, log_alone),
                             (f"beside {args.busy} busy, nice {args.nice}", wall_busy, log_busy)):
        print(f"{label:24} {wall:7.1f} s  log {len(log)} bytes sha256 {hashlib.sha256(log).hexdigest()[:16]}")
    c = out_alone["link_counters"]
    print(f"counted alone: frames_lost {c['frames_lost']}, frames_bad {c['frames_bad']}, "
          f"servo_missing {c['servo_missing']}, overruns {c['overruns']}")
    print(f"logs byte-identical: {log_alone == log_busy}; outcomes identical: {out_alone == out_busy}")


if __name__ == "__main__":
    main()
