"""Interval coverage of `balance identify` (issue 22 section 3), too long for the tests:
TRIALS robots drawn within +-30 % of the file in every fitted parameter (a delay of 1 or 2
samples), each run through the experiment plan with its own noise stream, fitted, and
judged (sim/ident/identify_study.py); --workers runs the robots in parallel, the same trials;
--source mujoco-free makes the logs with MuJoCo's plant, the foot free (the second record).
Writes docs/records/identify-coverage.json, which
`balance report` turns into a table.

    .venv/bin/python bench/identify_coverage.py [--trials 50] [--seed 0] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from balance.records import COVERAGE_FREE_RECORD, COVERAGE_RECORD, COVERAGE_SOURCE, PROBES  # noqa: E402
from codegen.outputs import generated_folder  # noqa: E402
from codegen.paths import shipped_params  # noqa: E402
from derive.designs import DEFAULT_DESIGN  # noqa: E402
from derive.params import load  # noqa: E402
from sim.ident.experiment import design  # noqa: E402
from sim.ident.identify_study import judge, study  # noqa: E402
from sim.ident.sources import SOURCES  # noqa: E402
from sim.loop.simulate import Setup  # noqa: E402

RECORDS = {"simulator": COVERAGE_RECORD, COVERAGE_SOURCE: COVERAGE_FREE_RECORD}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--source", default="simulator", choices=list(RECORDS),
                    help="where the logs come from (sim/ident/sources.py)")
    ap.add_argument("--out", type=Path, help="default: the source's record in docs/records/")
    ap.add_argument("--workers", type=int, default=1, help="processes (the same trials)")
    args = ap.parse_args()
    path = shipped_params()[0]
    setup = Setup(params=load(path), generated=generated_folder(path, DEFAULT_DESIGN),
                  theta0_deg=0.5)
    began = time.perf_counter()
    plan = design(setup, DEFAULT_DESIGN, 60.0)
    trials, drawn = study(setup, plan, args.trials, args.seed, args.workers,
                          progress=lambda line: print(line, file=sys.stderr, flush=True),
                          source=args.source)
    record_path = RECORDS[args.source]
    out = args.out or REPO / record_path
    record = {"command": "python bench/identify_coverage.py "
                         f"--trials {args.trials} --seed {args.seed} --workers {args.workers}"
                         + (f" --source {args.source}" if args.source != "simulator" else ""),
              "probe_sha256": PROBES[record_path](), "source": args.source,
              "source_what": SOURCES[args.source].what,
              "params": path.name, "design": DEFAULT_DESIGN, "plan": plan.to_json(),
              "robots_drawn": drawn, "robots_safe": len(trials), "workers": args.workers,
              "summary": judge(trials), "trials": trials,
              "wall_seconds": round(time.perf_counter() - began, 1)}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(record, indent=2) + "\n")
    print(json.dumps(record["summary"], indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
