"""A parameter file's generated controller: the committed one, or one generated on demand.

Light to import (no sympy, no CasADi): the code generator loads only when a parameter file
outside params/ needs it, so `balance design`, `simulate` and the rest start quickly."""

from __future__ import annotations

import tempfile
from pathlib import Path

from codegen.paths import GENERATED_DIR, PARAMS_DIR, folder
from derive.params import load


def generated_folder(params: Path, design: str = "paper", out: Path | None = None) -> Path:
    """The committed controller for a file in params/, else generated into `out` (a new
    temporary folder by default)."""
    p = load(params)
    committed = GENERATED_DIR / folder(p.stem, design)
    if params.resolve().parent == PARAMS_DIR.resolve() and committed.exists():
        return committed
    from codegen.generate import generate

    out = out or Path(tempfile.mkdtemp(prefix="balance-gen-"))
    return generate([params], out, (design,))[0]
