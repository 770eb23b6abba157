"""The paper's design, every number from its own definitions: Eq. 6 and 11 via the small
angle of Eq. 5, Eq. 12 with B = [0; b], Eq. 18 as printed (DC gain -b/M), Eq. 23, 31 and the
plain Eq. 37 law. The published model has no I_c or h."""

from derive.designs.loops.cart_tilt import LOOP
from derive.designs.spec import DesignSpec

SPEC = DesignSpec(
    name="paper", order=1, summary="the paper's method and model, as published",
    model="paper", paper_simplification=True, ignored_robot_keys=("I_c", "h"),
    loop=LOOP, reference_model="paper", adaptation="published",
    float_rtol=2e-3,  # the loop's gains reach 1e3, so float32 rounding is amplified
    closed_loop_theta_atol=4.5e-8,  # measured 8.6e-9 rad
)
