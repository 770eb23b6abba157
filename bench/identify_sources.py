"""`balance identify` on logs its own code did not make (issue 36): one 60 s log of the
experiment plan from each source of sim/board/sources.py (the flight image in HIL among
them), fitted from scenario 1's values and judged against the robot that made it: the error
and whether the interval holds the truth per parameter, the delay, the warnings and the
fit's time. The robot is the first of SHOWCASE's A, B, C the plan is safe on with that source. Writes
docs/records/identify-sources.json, which `balance report` turns into a table.

    .venv/bin/python bench/identify_sources.py [--sources mujoco-free,hidden-robot]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from balance.records import PROBES, SOURCES_RECORD, setup  # noqa: E402
from derive.designs import DEFAULT_DESIGN  # noqa: E402
from sim.board.sources import SOURCES  # noqa: E402
from sim.ident.experiment import design  # noqa: E402
from sim.ident.identify_study import SHOWCASE, trial  # noqa: E402

DURATION_S = 60.0


def one(name: str, robot, plan) -> dict[str, object]:  # noqa: ANN001
    source = SOURCES[name]
    for which, truth in SHOWCASE.items():
        began = time.perf_counter()
        log, failed, truth = source.log(robot, plan, dict(truth), 20)
        made = time.perf_counter() - began
        if not failed:
            found = trial(robot, truth, log, 20, judged=source.judged)
            found["delay_steps"]["judged"] = source.delay_judged
            return {"source": name, "what": source.what, "robot": which, "truth": truth,
                    "log_seconds": round(made, 1), **found}
        print(f"{name}: the plan is not safe on robot {which}", file=sys.stderr)
    return {"source": name, "what": source.what, "robot": None}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sources", default=",".join(SOURCES))
    ap.add_argument("--out", type=Path, default=REPO / SOURCES_RECORD)
    args = ap.parse_args()
    names = [n for n in args.sources.split(",") if n]
    unknown = [n for n in names if n not in SOURCES]
    if unknown:
        print(f"--sources: no source {', '.join(unknown)} (of {', '.join(SOURCES)})", file=sys.stderr)
        return 2
    robot = setup(theta0_deg=0.5)
    plan = design(robot, DEFAULT_DESIGN, DURATION_S)
    rows = []
    for name in names:
        print(f"identify-sources: {name}", file=sys.stderr, flush=True)
        rows.append(one(name, robot, plan))
        print(json.dumps({k: rows[-1].get(k) for k in ("source", "robot", "delay_steps", "seconds")}),
              file=sys.stderr, flush=True)
    record = {"command": f"python bench/identify_sources.py --sources {','.join(names)}",
              "probe_sha256": PROBES[SOURCES_RECORD](), "design": DEFAULT_DESIGN,
              "duration_s": DURATION_S, "rows": rows}
    args.out.write_text(json.dumps(record, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
