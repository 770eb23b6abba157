"""The derived model with the ankle torque (derive/ankle.py): the ankle loop holds theta,
the cart integrates the ankle torque into its reference, the MRAC drives the cart."""

from derive.designs.loops.ankle import LOOP
from derive.designs.spec import DesignSpec

SPEC = DesignSpec(
    name="ankle-assist", order=3, summary="ankle torque holds theta, the cart re-centres it",
    model="derived", paper_simplification=False, ignored_robot_keys=(),
    loop=LOOP, reference_model="own", adaptation="robust",
    float_rtol=5e-5,
    closed_loop_theta_atol=4e-7,  # measured 8.1e-8 rad
)
