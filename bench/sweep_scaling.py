"""The sweep's speed-up across processes (issue 22 section 5): the same RUNS runs of 10 s in
one process, in 2 worker processes (`balance sweep --workers 2`) and on a 2-worker Dask
LocalCluster (`--scheduler`), each checked identical to the serial run, and the time of one
chunk, from which 10^7 runs on a 64-core cluster is projected. Writes
docs/records/sweep-scaling.json, which `balance report` turns into a table. Run it on an
otherwise idle machine.

    .venv/bin/python bench/sweep_scaling.py [--runs 20000]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from balance.records import PROBES, SCALING_RECORD  # noqa: E402
from codegen.outputs import generated_folder  # noqa: E402
from codegen.paths import shipped_params  # noqa: E402
from derive.designs import DEFAULT_DESIGN  # noqa: E402
from derive.params import load  # noqa: E402
from sim.loop.simulate import Setup  # noqa: E402
from sim.study.sweep import CHUNK, chunk, sweep  # noqa: E402

CLUSTER = {"runs": 10_000_000, "cores": 64}


def _timed(setup: Setup, runs: int, **how: object) -> tuple[dict, float]:
    began = time.perf_counter()
    result = sweep(setup, runs, seed=0, **how)
    result.pop("peak_rss_bytes")
    return result, time.perf_counter() - began


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=20_000)
    args = ap.parse_args()
    path = shipped_params()[0]
    setup = Setup(params=load(path), generated=generated_folder(path, DEFAULT_DESIGN))
    began = time.perf_counter()
    chunk(setup, 0, 0, 0, CHUNK)
    per_chunk = time.perf_counter() - began
    serial, t1 = _timed(setup, args.runs)
    rows = [{"how": "one process", "runs": args.runs, "seconds": round(t1, 1), "speed_up": 1.0,
             "identical_to_serial": True}]
    workers, t2 = _timed(setup, args.runs, workers=2)
    rows.append({"how": "--workers 2", "runs": args.runs, "seconds": round(t2, 1),
                 "speed_up": round(t1 / t2, 2), "identical_to_serial": workers == serial})
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        dask, t3 = _timed(setup, args.runs, scheduler=cluster.scheduler_address)
    rows.append({"how": "--scheduler (Dask LocalCluster, 2 workers)", "runs": args.runs,
                 "seconds": round(t3, 1), "speed_up": round(t1 / t3, 2),
                 "identical_to_serial": dask == serial})
    chunks = math.ceil(CLUSTER["runs"] / CHUNK)
    hours = math.ceil(chunks / CLUSTER["cores"]) * per_chunk / 3600
    record = {"command": f"python bench/sweep_scaling.py --runs {args.runs}",
              "probe_sha256": PROBES[SCALING_RECORD](), "chunk": CHUNK,
              "duration_s": setup.duration, "seconds_per_chunk": round(per_chunk, 2), "rows": rows,
              "projection": {**CLUSTER, "chunks": chunks, "hours": round(hours, 2)}}
    out = REPO / SCALING_RECORD
    out.write_text(json.dumps(record, indent=2) + "\n")
    print(json.dumps(record, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
