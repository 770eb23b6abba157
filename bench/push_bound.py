"""The largest sideways push any controller could recover from (sim/study/push_bound.py):
prints the table, and with --record stores it in docs/records/push-bound.json for
`balance report` (about 7 minutes: ten bisections of IPOPT solves).

    .venv/bin/python bench/push_bound.py [--params params/scenario1.toml] [--record]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from balance.records import PUSH_RECORD, push_probe  # noqa: E402
from codegen.outputs import record_of  # noqa: E402
from codegen.paths import GENERATED_DIR  # noqa: E402
from derive.designs import DEFAULT_DESIGN  # noqa: E402
from derive.params import load  # noqa: E402
from sim.study import push_bound  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", type=Path, default=REPO / "params" / "scenario1.toml")
    ap.add_argument("--record", action="store_true", help=f"store the table in {PUSH_RECORD}")
    args = ap.parse_args()
    p = load(args.params)
    design = record_of(GENERATED_DIR / DEFAULT_DESIGN / args.params.stem)
    started = time.perf_counter()
    rows = push_bound.study(p, design)
    for row in rows:
        print(row["limits"], *(f"{k}: {row[k]['recoverable_Ns']:.3f} N s (none found at "
                                f"{row[k]['none_found_Ns']:.3f}: {row[k]['ipopt']})"
                                for k in ("toward_cart", "away_from_cart")), sep="\n  ")
    if args.record:
        record = {"probe_sha256": push_probe(), "params": args.params.name, "y_eq_m": design.y_eq,
                  "delay_steps": p.delay_steps, "cart_lag_s": p.cart_lag, "ankle_lag_s": p.ankle_lag,
                  "F_max_N": p.F_max, "rail_m": [p.y_min, p.y_max], "horizon_s": push_bound.HORIZON_S,
                  "resolution_Ns": push_bound.UPPER_NS / 2 ** push_bound.BISECTIONS, "rows": rows,
                  "seconds": round(time.perf_counter() - started, 1),
                  "command": "bench/push_bound.py --record"}
        (REPO / PUSH_RECORD).write_text(json.dumps(record, indent=1) + "\n")
        print(f"stored {PUSH_RECORD}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
