"""One identification of a 60 s log of the experiment (a source of sim/board/sources.py, on
the first of SHOWCASE's robots the plan is safe on, as bench/identify_sources.py) with the
hold on one thread and shared among the cores (sim/loop/hold.py threads, OMP_NUM_THREADS),
each alone and then two at once, as the test workers and the report's processes run. BLAS
is on one thread in both (sim/ident/identify.py identify). Prints the core-seconds and the
wall time of each, and whether the estimates are the same bits (the runs of a call are
independent, so they must be). `--repeat N` runs the table N times over, one way and the
other in turn: on a machine whose host steals time, only runs made back to back compare.

    .venv/bin/python bench/identify_threads.py [--source hidden-robot] [--repeat 2]
"""

from __future__ import annotations

import argparse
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
from balance.records import setup
from derive.designs import DEFAULT_DESIGN
from sim.board.sources import SOURCES
from sim.ident.experiment import design
from sim.ident.identify import identify
from sim.ident.identify_study import SHOWCASE
robot = setup(theta0_deg=0.5)
plan = design(robot, DEFAULT_DESIGN, 60.0)
for truth in SHOWCASE.values():  # the first robot the plan is safe on, as identify_sources.py
    log, failed, truth = SOURCES[{source!r}].log(robot, plan, dict(truth), 20)
    if not failed:
        break
cpu, wall = time.process_time(), time.perf_counter()
fit = identify(robot.params, log)
print(json.dumps({{"cpu": time.process_time() - cpu, "wall": time.perf_counter() - wall,
                  "estimate": {{k: v.hex() for k, v in fit.estimate.items()}}}}))
"""


def _fits(source: str, threads: str | None, at_once: int) -> list[dict]:
    env = dict(os.environ)
    env.pop("OMP_NUM_THREADS", None)
    if threads is not None:
        env["OMP_NUM_THREADS"] = threads
    procs = [subprocess.Popen([sys.executable, "-c", FIT.format(repo=str(REPO), source=source)],
                              env=env, stdout=subprocess.PIPE, text=True) for _ in range(at_once)]
    return [json.loads(p.communicate()[0].splitlines()[-1]) for p in procs]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--source", default="simulator", help="a source of sim/board/sources.py")
    ap.add_argument("--repeat", type=int, default=1, help="times over (default 1)")
    args = ap.parse_args()
    if args.repeat < 1:
        print("--repeat: at least 1", file=sys.stderr)
        return 2
    began = time.perf_counter()
    fitted = []
    for _ in range(args.repeat):
        for at_once in (1, 2):
            for label, threads in (("hold on one thread", "1"), ("hold on every core", None)):
                fits = _fits(args.source, threads, at_once)
                fitted += fits
                cpu = sum(f["cpu"] for f in fits) / at_once
                wall = max(f["wall"] for f in fits)
                print(f"{label:18s} {at_once} at once: {cpu:6.1f} core-s per fit, {wall:6.1f} s wall",
                      flush=True)
    estimates = {json.dumps(f["estimate"], sort_keys=True) for f in fitted}
    print("the estimates: " + ("the same bits in every run" if len(estimates) == 1 else
                               f"{len(estimates)} different sets"))
    print(f"({time.perf_counter() - began:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
