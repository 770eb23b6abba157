"""Fuzz the generated C under AddressSanitizer and UndefinedBehaviorSanitizer.

hypothesis draws input sequences (plausible motion, NaN, +-Inf, huge, tiny and
out-of-range values, mixed); fuzz_harness.c checks the invariants after every step.
`make test` runs a CI-sized batch; `python -m tests.codegen.fuzz --examples 5000` a long one.
"""

from __future__ import annotations

import argparse
import math
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from codegen.outputs import record_of

HARNESS = Path(__file__).with_name("fuzz_harness.c")
SANITIZE = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer"]
CFLAGS = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-Wdouble-promotion",
          "-Wconversion", "-g", "-O1"]


def build(generated: Path, out_dir: Path) -> Path:
    gcc = shutil.which("gcc")
    if gcc is None:
        raise RuntimeError("gcc not found")
    exe = out_dir / "fuzz_harness"
    c_dir = generated / "c"
    subprocess.run([gcc, *CFLAGS, *SANITIZE, "-I", str(c_dir), str(HARNESS),
                    str(c_dir / "balance.c"), "-o", str(exe), "-lm"],
                   check=True, capture_output=True, text=True)
    return exe


SPECIAL = [math.nan, math.inf, -math.inf, 3.4e38, -3.4e38, 1e-45, -1e-45, 0.0, -0.0, 1e30, -1e30,
           1.5707964, -1.5707964, 0.17, -0.02, 10.0, -10.0, 10.5]


def samples(y_eq: float) -> st.SearchStrategy[list[tuple[float, float, float, float]]]:
    plausible = st.tuples(st.floats(-0.2, 0.2), st.floats(y_eq - 0.1, y_eq + 0.1),
                          st.floats(-1.0, 1.0), st.floats(-2.0, 2.0))
    anything = st.floats(width=32, allow_nan=True, allow_infinity=True)
    special = st.sampled_from(SPECIAL)
    value = st.one_of(anything, special)
    wild = st.tuples(value, value, value, value)
    one_bad = plausible.flatmap(lambda row: st.tuples(st.integers(0, 3), special).map(
        lambda hit: tuple(hit[1] if i == hit[0] else x for i, x in enumerate(row))))
    return st.lists(st.one_of(plausible, plausible, wild, one_bad), min_size=1, max_size=400)


def run(exe: Path, rows: list[tuple[float, float, float, float]]) -> subprocess.CompletedProcess:
    data = np.asarray(rows, dtype=np.float32).reshape(-1, 4).tobytes()
    return subprocess.run([str(exe)], input=data, capture_output=True, timeout=60)


def fuzz(generated: Path, y_eq: float, examples: int, seed: int | None = None) -> int:
    """Run `examples` hypothesis examples; raises AssertionError with the harness's report."""
    with tempfile.TemporaryDirectory(prefix="balance-fuzz-") as tmp:
        exe = build(generated, Path(tmp))
        count = {"n": 0}

        @settings(max_examples=examples, deadline=None, database=None, derandomize=seed is not None,
                  suppress_health_check=list(HealthCheck))
        @given(samples(y_eq))
        def one(rows: list[tuple[float, float, float]]) -> None:
            done = run(exe, rows)
            count["n"] += 1
            assert done.returncode == 0, done.stderr.decode(errors="replace")[-2000:]

        one()
        return count["n"]


def main(argv: list[str] | None = None) -> int:

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--generated", type=Path, nargs="+", required=True,
                        help="generated controller folders (with design.json)")
    parser.add_argument("--examples", type=int, default=5000)
    args = parser.parse_args(argv)
    for folder in args.generated:
        y_eq = record_of(folder).y_eq
        n = fuzz(folder, y_eq, args.examples)
        print(f"{folder}: {n} sequences, no sanitizer report, every invariant held")
    return 0


if __name__ == "__main__":
    sys.exit(main())
