"""CPU time of `balance check` with the derivation kept and cold, and of `balance generate`
(issue 33, section 6: at most 2 s, 4 s and 3 s). Each command runs in its own process,
`--repeat` times; the best is printed (user + system CPU of the process and its children,
and wall). Run it on an idle machine.

    .venv/bin/python bench/check_times.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
BALANCE = [sys.executable, "-m", "balance"]


def timed(args: list[str], env: dict[str, str]) -> tuple[float, float]:
    """(CPU s, wall s) of one command."""
    code = ("import resource, subprocess, sys, time; t = time.perf_counter(); "
            "subprocess.run(sys.argv[1:], check=True, capture_output=True); "
            "r = resource.getrusage(resource.RUSAGE_CHILDREN); "
            "print(r.ru_utime + r.ru_stime, time.perf_counter() - t)")
    out = subprocess.run([sys.executable, "-c", code, *args], cwd=REPO, env=env, check=True,
                         capture_output=True, text=True).stdout.split()
    return float(out[0]), float(out[1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    kept, cold = dict(os.environ), {**os.environ, "BALANCE_TOOL_CACHE": "off"}
    subprocess.run([*BALANCE, "check"], cwd=REPO, env=kept, check=True, capture_output=True)
    with tempfile.TemporaryDirectory(prefix="bench-generate-") as out:
        cases = {"check, derivation kept": ([*BALANCE, "check"], kept),
                 "check, cold (BALANCE_TOOL_CACHE=off)": ([*BALANCE, "check"], cold),
                 "generate, derivation kept": ([*BALANCE, "generate", "--out", out], kept)}
        rows = {}
        for name, (cmd, env) in cases.items():
            runs = [timed(cmd, env) for _ in range(args.repeat)]
            cpu, wall = min(runs)
            rows[name] = {"cpu_s": round(cpu, 2), "wall_s": round(wall, 2)}
    print(json.dumps({"repeat": args.repeat, "cpus": os.cpu_count(),
                      "load_1min": round(os.getloadavg()[0], 2), "times": rows}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
