"""The symbolic derivation's cost (numbers printed, never asserted): the wall time of
program.sources() and the operation count of every committed or fresh design program.

    .venv/bin/python bench/derivation.py            # the committed generated/program/
    .venv/bin/python bench/derivation.py --fresh    # derive now, and time it
"""

from __future__ import annotations

import argparse
import ast
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))


def operations(source: str) -> int:
    """Arithmetic operations and calls in the module's assignments (what evaluating it costs)."""
    tree = ast.parse(source)
    kinds = (ast.BinOp, ast.UnaryOp, ast.Call)
    return sum(isinstance(node, kinds) for node in ast.walk(tree))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fresh", action="store_true", help="derive now instead of reading "
                        "generated/program/")
    args = parser.parse_args()
    if args.fresh:
        from codegen import programs as program

        start, cpu = time.perf_counter(), time.process_time()
        sources = program.sources()
        print(f"program.sources(): {time.perf_counter() - start:.2f} s wall, "
              f"{time.process_time() - cpu:.2f} s CPU")
    else:
        folder = REPO / "generated" / "program"
        sources = {p.name: p.read_text() for p in sorted(folder.glob("*.py"))}
    total = 0
    for name, text in sorted(sources.items()):
        if name == "__init__.py":
            continue
        ops = operations(text)
        total += ops
        print(f"{name:28s} {ops:6d} operations")
    print(f"{'total':28s} {total:6d} operations")


if __name__ == "__main__":
    main()
