"""The paper's method on the Euler-Lagrange model linearised about its equilibrium, with a
unit-DC-gain reference model and the robust adaptive law."""

from derive.designs.loops.cart_tilt import LOOP
from derive.designs.spec import DesignSpec

SPEC = DesignSpec(
    name="corrected", order=2, summary="the paper's method on the derived model",
    model="derived", paper_simplification=False, ignored_robot_keys=(),
    loop=LOOP, reference_model="own", adaptation="robust",
    float_rtol=5e-5,
    closed_loop_theta_atol=1.3e-8,  # measured 2.6e-9 rad
)
