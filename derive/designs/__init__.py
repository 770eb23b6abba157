"""The registry of designs: every module in this folder with a SPEC is one design.

Adding a design is adding a file here (see docs/guide.md, "Add a design"): the program, the
generated code, the simulator, the report and the tests all take the spec from REGISTRY.
"""

from __future__ import annotations

import importlib
from pathlib import Path

from derive.designs.spec import DesignSpec, discover

NOT_DESIGNS = frozenset({"spec", "loops"})
DEFAULT_DESIGN = "gyro-lqg"  # what the commands and `balance flash` use unless told


def _discover() -> dict[str, DesignSpec]:
    specs = discover(Path(__file__).parent, lambda m: importlib.import_module(f"{__name__}.{m}").SPEC,
                     lambda spec: spec.name, NOT_DESIGNS)
    return {s.name: s for s in sorted(specs.values(), key=lambda s: (s.order, s.name))}


REGISTRY = _discover()
DESIGNS = tuple(REGISTRY)
# the designs with the robust law whose cart the MRAC drives (`balance noise-study`'s)
ADAPTIVE = tuple(n for n, s in REGISTRY.items() if s.robust_adaptation and not s.loop.drives_cart)


def spec(name: str) -> DesignSpec:
    try:
        return REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown design {name!r}; expected one of {DESIGNS}") from None
