"""The registry of designs: every module in this folder with a SPEC is one design.

Adding a design is adding a file here (see docs/guide.md, "Add a design"): the program, the
generated code, the simulator, the report and the tests all take the spec from REGISTRY.
"""

from __future__ import annotations

import importlib
import pkgutil
from pathlib import Path

from derive.designs.spec import DesignSpec

NOT_DESIGNS = {"spec", "loops"}
DEFAULT_DESIGN = "gyro-lqg"  # what the commands and `balance flash` use unless told


def _discover() -> dict[str, DesignSpec]:
    specs = []
    for info in pkgutil.iter_modules([str(Path(__file__).parent)]):
        if info.name not in NOT_DESIGNS:
            specs.append(importlib.import_module(f"{__name__}.{info.name}").SPEC)
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise ValueError(f"derive/designs/: two designs share a name: {sorted(names)}")
    return {s.name: s for s in sorted(specs, key=lambda s: (s.order, s.name))}


REGISTRY = _discover()
DESIGNS = tuple(REGISTRY)
# the designs with the robust law whose cart the MRAC drives (`balance noise-study`'s)
ADAPTIVE = tuple(n for n, s in REGISTRY.items() if s.robust_adaptation and not s.loop.drives_cart)


def spec(name: str) -> DesignSpec:
    try:
        return REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown design {name!r}; expected one of {DESIGNS}") from None
