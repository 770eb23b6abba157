"""Where the repository keeps its inputs and outputs, and where a design's output lives."""

from __future__ import annotations

import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
PARAMS_DIR = REPO / "params"
GENERATED_DIR = REPO / "generated"
BUILD_DIR = REPO / "build"


def shipped_params() -> list[Path]:
    return sorted(PARAMS_DIR.glob("*.toml"))


def generated_folder(params: Path, design: str = "paper", out: Path | None = None) -> Path:
    """The generated controller of a parameter file and design: the committed one for a file
    in params/, else generated into `out` (a new temporary folder by default)."""
    from codegen.generate import folder, generate
    from derive.params import load

    p = load(params)
    committed = GENERATED_DIR / folder(p.stem, design)
    if params.resolve().parent == PARAMS_DIR.resolve() and committed.exists():
        return committed
    out = out or Path(tempfile.mkdtemp(prefix="balance-gen-"))
    return generate([params], out, (design,))[0]
