"""What a design is: one record that says which model, simplifications, loops and laws it
uses. Everything that builds or judges a design reads it from here (derive/designs/)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Model = Literal["paper", "derived"]
LoopKind = Literal["cart-tilt", "ankle"]
ReferenceModel = Literal["paper", "own"]
Adaptation = Literal["published", "robust"]

MRAC_STATE = ("x_m1", "x_m2", "k_x1", "k_x2", "k_r")


@dataclass(frozen=True)
class Loop:
    """The loop that holds theta: the block builders (derive/controller.py) and the program
    lines (derive/program.py) are chosen by its kind."""

    kind: LoopKind
    what: str
    state: tuple[str, ...]  # its own fields of balance_state_t, before the MRAC's
    cascade: bool           # Eq. 12's construction, so the cascade simulation applies


CART_TILT = Loop("cart-tilt", "first subsystem (y_ref from theta): Eq. 11-16 through the cart",
                 ("eta",), cascade=True)
ANKLE = Loop("ankle", "ankle (tau from theta), the cart integrating tau into y_ref",
             ("eta", "xi"), cascade=False)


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

    @property
    def state(self) -> tuple[str, ...]:
        """The fields of balance_state_t, in order; `started` is 0 until the observer has
        taken its first valid sample."""
        return (*self.loop.state, *MRAC_STATE, "started")

    @property
    def ankle(self) -> bool:
        return self.loop.kind == "ankle"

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
