"""One identification (the report's robot A: a 60 s log of the experiment, ankle-assist,
scenario 1) with one BLAS thread and with BLAS's default, each alone and then two at once,
as the test workers and the report's processes run on two cores. Prints the core-seconds
and the wall time of each, and the largest relative difference between the estimates.

    .venv/bin/python bench/blas_threads.py
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

FIT = """
import json, sys, time
sys.path.insert(0, {repo!r})
from balance.report.identify import DEFAULT_DESIGN, _setup
from sim.ident.experiment import design, run
from sim.ident.identify import identify
from sim.ident.identify_study import SHOWCASE
from sim.ident.sources import on_robot
from sim.ident.log import log_of
setup = _setup()
truth = SHOWCASE["A"]
log = log_of(run(on_robot(setup, truth, seed=10), design(setup, DEFAULT_DESIGN, 60.0)))
cpu, wall = time.process_time(), time.perf_counter()
fit = identify(setup.params, log)
print(json.dumps({{"cpu": time.process_time() - cpu, "wall": time.perf_counter() - wall,
                  "estimate": fit.estimate}}))
"""


def _fits(threads: str | None, at_once: int) -> list[dict]:
    env = dict(os.environ)
    env.pop("OPENBLAS_NUM_THREADS", None)
    env.pop("OMP_NUM_THREADS", None)
    if threads is not None:
        env["OPENBLAS_NUM_THREADS"] = threads
    procs = [subprocess.Popen([sys.executable, "-c", FIT.format(repo=str(REPO))], env=env,
                              stdout=subprocess.PIPE, text=True) for _ in range(at_once)]
    return [json.loads(p.communicate()[0].splitlines()[-1]) for p in procs]


def main() -> int:
    began = time.perf_counter()
    rows = {}
    for label, threads in (("one BLAS thread", "1"), ("BLAS default", None)):
        for at_once in (1, 2):
            fits = _fits(threads, at_once)
            rows[(label, at_once)] = fits
            cpu = sum(f["cpu"] for f in fits) / at_once
            wall = max(f["wall"] for f in fits)
            print(f"{label:16s} {at_once} at once: {cpu:6.1f} core-s per fit, {wall:6.1f} s wall")
    one, default = rows[("one BLAS thread", 1)][0]["estimate"], rows[("BLAS default", 1)][0]["estimate"]
    worst = max(abs(one[k] - default[k]) / abs(default[k]) for k in one)
    print(f"largest relative difference between the estimates: {worst:.1e}")
    print(f"({time.perf_counter() - began:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
