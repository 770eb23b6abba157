"""The loop kinds: every module in this folder with a LOOP is one kind (derive/designs/spec.py
Loop). A design file names its kind's LOOP; a new kind of loop is one module here."""

from __future__ import annotations

import importlib
from pathlib import Path

from derive.designs.spec import Loop, discover

LOOPS: dict[str, Loop] = discover(Path(__file__).parent,
                                  lambda m: importlib.import_module(f"{__name__}.{m}").LOOP,
                                  lambda loop: loop.kind)
