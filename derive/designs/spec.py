"""What a design is: one record that says which model, simplifications, loops and laws it
uses. Everything that builds or judges a design reads it from here (derive/designs/)."""

from __future__ import annotations

import pkgutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

Model = Literal["paper", "derived"]
ReferenceModel = Literal["paper", "own"]
Adaptation = Literal["published", "robust"]

MRAC_STATE = ("x_m1", "x_m2", "k_x1", "k_x2", "k_r")


@dataclass(frozen=True)
class Loop:
    """A loop kind: what holds theta. Each kind is a plug-in, one module in
    derive/designs/loops/ that subclasses this and says everything the kind means: its
    program lines, its typed group, its checks, its blocks, its live parameters, its part
    of the record and its held loop for the sensitivity and the export. Nothing outside the
    plug-ins asks which kind a design has. The methods take the design (derive/design.py
    Design) or its parts; the heavy modules are imported inside them."""

    kind: str
    what: str
    state: tuple[str, ...]  # its own fields of balance_state_t, before the MRAC's
    cascade: bool           # Eq. 12's construction, so the cascade simulation applies
    group: str | None = None  # the program group it adds to the common ones, if any
    suffix: str = ""        # its group's names carry it in the program; the group drops it
    symbols: tuple[str, ...] = ()  # its own controller symbols: locals and live parameters
    poles_key: str = "design.poles"  # the parameter key a non-finite group of its own blames
    held_output: str = "v"  # what its held loop commands from theta (an OUTPUTS name)
    drives_cart: bool = False  # it commands u_c itself: the cart's MRAC blocks are left out

    def lines(self, mech: Any, y_eq: Any) -> list[tuple[str, str, Any]]:  # noqa: ANN401
        """The program lines after the MRAC's, the full model's linearisation included
        (derive/program.py linearisation)."""
        raise NotImplementedError

    def own(self, p: Any, numbers: dict[str, float] | None,  # noqa: ANN401
            groups: dict[str, dict[str, float]] | None = None) -> Any:
        """Its group, typed (None without one); `p` the parameter file, `groups` every
        group of the evaluated program (the linearisation among them)."""
        return None

    def state_of(self, d: Any) -> tuple[str, ...]:  # noqa: ANN401
        """Its own fields of balance_state_t for the design `d` (a kind whose state depends
        on the file, a model's order or its delay, says so here)."""
        return self.state

    def initial(self, d: Any) -> dict[str, float]:  # noqa: ANN401
        """Its own state's initial values (derive/controller.py initial_state has the
        common kinds')."""
        return {}

    def check(self, p: Any, groups: dict[str, dict[str, float]]) -> None:  # noqa: ANN401
        """Refuse a design its numbers make unsafe (ParamError naming the key)."""

    def blocks(self, d: Any) -> list[Any]:  # noqa: ANN401
        """The controller's blocks before the MRAC's (derive/controller.py Block)."""
        raise NotImplementedError

    def tunables(self, d: Any) -> list[Any]:  # noqa: ANN401
        """Its live parameters, after the MRAC's (derive/controller.py Tunable)."""
        return []

    def gains(self, d: Any) -> tuple[str, dict[str, Any]]:  # noqa: ANN401
        """Its part of the record: what the gains are, and the gains, poles and constants."""
        raise NotImplementedError

    def tau_max(self, d: Any) -> float:  # noqa: ANN401
        """N m: the bound on the ankle torque it commands (0: none)."""
        return 0.0

    def held_loop(self, d: Any) -> tuple[Any, float]:  # noqa: ANN401
        """The loop of Eq. 12's form that holds theta (a HeldLoop group) and its lambda."""
        raise NotImplementedError

    def sensitivity(self, d: Any) -> dict[str, Any]:  # noqa: ANN401
        """The output sensitivity of the loop that holds theta (derive/sensitivity.py)."""
        raise NotImplementedError


@dataclass(frozen=True)
class DesignSpec:
    name: str                        # the CLI's --design and the folder under generated/
    order: int                       # where it stands in tables and in `--design` choices
    summary: str
    model: Model                     # "paper": Eq. 1-11 as printed; "derived": Euler-Lagrange
    paper_simplification: bool       # Eq. 5-6's small angle and y^2 << L^2 before Eq. 7-12
    ignored_robot_keys: tuple[str, ...]  # robot keys the model has no term for (set to 0)
    loop: Loop
    reference_model: ReferenceModel  # "paper": Eq. 18 as printed; "own": unit DC gain
    adaptation: Adaptation           # "published": plain Eq. 37; "robust": projection, dead zone, freezing
    float_rtol: float                # float32 build against the double, relative to each output's scale
    closed_loop_theta_atol: float = 1e-7  # rad: the float32 C against the Python module closing
    # the loop, 3 s from 2 degrees on ideal hardware, max |theta_C - theta_Py| before a fall
    reference_rtol: float = 1e-11  # the generated Python against tests/codegen/reference.py (both
    # double), relative to each output's scale, on the back-to-back test's inputs

    @property
    def cascade(self) -> bool:
        return self.loop.cascade

    @property
    def robust_adaptation(self) -> bool:
        return self.adaptation == "robust"

    @property
    def module(self) -> str:
        """Its program's module name under generated/program/."""
        return "design_" + self.name.replace("-", "_")


def discover(folder: str | Path, load: Callable[[str], Any], name_of: Callable[[Any], str],
             skip: frozenset[str] = frozenset()) -> dict[str, Any]:
    """Every module in `folder` (but `skip`) as a plug-in, `load(module name)`, by its name;
    two plug-ins of one name are an error. The package imports its own modules in `load`, so
    the import stays where tests/test_layers.py reads it."""
    found: dict[str, Any] = {}
    for info in pkgutil.iter_modules([str(folder)]):
        if info.name in skip:
            continue
        plugin = load(info.name)
        name = name_of(plugin)
        if name in found:
            raise ValueError(f"{Path(folder).relative_to(Path(folder).parents[1])}/: two plug-ins "
                             f"are named {name!r}")
        found[name] = plugin
    return found
