"""Where the repository keeps its inputs and outputs, and how an output is written (whole)."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
PARAMS_DIR = REPO / "params"
GENERATED_DIR = REPO / "generated"
BUILD_DIR = REPO / "build"
BOARD_FILE = REPO / "board" / "hal_board.c"  # the user's HAL; never generated over


def whole(path: Path, write: Callable[[Path], object]) -> Path:
    """`path` written whole or not at all: `write` fills a sibling with the same suffix (a
    figure's writer reads its format from it), which then replaces `path`; the sibling is
    removed if `write` fails or is interrupted."""
    path.parent.mkdir(parents=True, exist_ok=True)
    part = path.with_name(f".{path.stem}.{os.getpid()}.part{path.suffix}")
    try:
        write(part)
        part.replace(path)
    finally:
        part.unlink(missing_ok=True)
    return path


def shipped_params() -> list[Path]:
    return sorted(PARAMS_DIR.glob("*.toml"))


def folder(stem: str, design_name: str) -> Path:
    """Where a design's output goes, relative to the output root."""
    return Path(design_name) / stem



def shipped_folders() -> list[Path]:
    """generated/<design>/<scenario>/ for every design and shipped parameter file: what the
    suite and the report cover. A user's own generated/<design>/<robot>/ is not theirs."""
    from derive.designs import DESIGNS

    return sorted(GENERATED_DIR / folder(p.stem, d) for d in DESIGNS for p in shipped_params())
