"""The loop kinds: every module in this folder with a LOOP is one kind (derive/designs/spec.py
Loop). A design file names its kind's LOOP; a new kind of loop is one module here."""

from __future__ import annotations

import importlib
import pkgutil
from pathlib import Path

from derive.designs.spec import Loop


def _discover() -> dict[str, Loop]:
    kinds: dict[str, Loop] = {}
    for info in pkgutil.iter_modules([str(Path(__file__).parent)]):
        loop = importlib.import_module(f"{__name__}.{info.name}").LOOP
        if loop.kind in kinds:
            raise ValueError(f"derive/designs/loops/: two loop kinds are named {loop.kind!r}")
        kinds[loop.kind] = loop
    return kinds


LOOPS = _discover()
