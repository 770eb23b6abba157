"""The report's number format, tables and the helpers its sections share."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from codegen.paths import GENERATED_DIR, REPO, whole
from derive.designs import DEFAULT_DESIGN, REGISTRY
from derive.errors import UserError


def _fmt(x: object, digits: int = 3) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int | np.integer):
        return str(int(x))
    if isinstance(x, float | np.floating):
        if not np.isfinite(x):
            return str(x)
        if 10**digits <= abs(x) < 1e7:
            return f"{x:.0f}"
        return f"{x:.{digits}g}"
    if isinstance(x, list | tuple):
        return "[" + ", ".join(_fmt(v, digits) for v in x) + "]"
    return str(x)


def _table(header: list[str], rows: list[list[object]], digits: int = 3) -> str:
    out = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    out += ["| " + " | ".join(_fmt(c, digits) for c in row) + " |" for row in rows]
    return "\n".join(out) + "\n"


def _folder(design: str, stem: str) -> Path:
    return GENERATED_DIR / design / stem


REPORT_DIR = Path("build") / "report"  # scratch files the report's commands read (gitignored)


def _report_board() -> Path:
    """A board file with every FILL IN marked done (it drives nothing): the gate's step 2."""
    from codegen.firmware import BOARD_START, FILL_IN

    path = REPO / REPORT_DIR / "hal_board.c"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(BOARD_START.read_text().replace(FILL_IN, "marked done for the report"))
    return path


def _run_cli(*argv: str) -> tuple[int, str, str]:
    """`balance ARGV` as a user runs it, from the repository."""
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-m", "balance", *argv], capture_output=True,
                          text=True, cwd=REPO)
    return done.returncode, done.stdout, done.stderr

DOCS = Path("docs")  # relative to the repository unless given absolute (--out)


def write(files: dict[str, str], root: Path) -> None:
    for rel, text in files.items():
        path = root / rel
        try:
            whole(path, lambda part, text=text: part.write_text(text))
        except OSError as exc:
            raise UserError(f"{path}: cannot write ({exc.strerror})") from None


# The designs a section covers, from the registry (derive/designs/): the default (the one that
# holds the derived robot), the paper's as published (the reproduction), the paper's loop on
# the derived model, and one design per loop kind on the derived model (each kind's table).
DEFAULT = DEFAULT_DESIGN
PUBLISHED = next(n for n, s in REGISTRY.items() if s.model == "paper" and s.adaptation == "published")
# the design whose ankle is placed by the [ankle] poles (the trade-off varies them)
POLE_PLACED_ANKLE = next(n for n, s in REGISTRY.items()
                         if s.model == "derived" and s.loop.poles_key == "ankle.poles")
PAPER_LOOP_DERIVED = next(n for n, s in REGISTRY.items()
                          if s.model == "derived" and s.loop is REGISTRY[PUBLISHED].loop)


def _one_per_loop() -> tuple[str, ...]:
    first = {REGISTRY[DEFAULT].loop.kind: DEFAULT}
    for name, s in REGISTRY.items():
        if s.model == "derived":
            first.setdefault(s.loop.kind, name)
    return tuple(first.values())


ONE_PER_LOOP = _one_per_loop()


@dataclass(frozen=True)
class Section:
    """One part of the report: the tables it writes (marker names, TITLES), the commands
    whose output it quotes, the designs it covers, and what makes the tables."""

    tables: tuple[str, ...]
    commands: tuple[str, ...]
    designs: tuple[str, ...]
    make: Callable[[Callable[[str], None]], dict[str, object]]

    def __call__(self, progress: Callable[[str], None]) -> dict[str, object]:
        return self.make(progress)
