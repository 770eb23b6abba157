"""A parameter file's generated controller: generated/<design>/<stem>/, checked fresh.

Light to import (no sympy, no CasADi). Every command that uses a generated controller
finds it here; a folder that was never generated, or was generated from another version of
the file or of the derivation program, templates and printer, is refused with one line
naming the command that fixes it (codegen/provenance.py). Nothing is generated on demand.
"""

from __future__ import annotations

from pathlib import Path

from codegen.paths import GENERATED_DIR
from codegen.provenance import fresh_folder


def generated_folder(params: Path, design: str, root: Path = GENERATED_DIR) -> Path:
    """The controller `balance generate --params params --design design` wrote, if still fresh."""
    return fresh_folder(params, design, root)
