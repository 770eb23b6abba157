"""Where the repository keeps its inputs and outputs."""

from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
PARAMS_DIR = REPO / "params"
GENERATED_DIR = REPO / "generated"
BUILD_DIR = REPO / "build"
BOARD_FILE = REPO / "board" / "hal_board.c"  # the user's HAL; never generated over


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
