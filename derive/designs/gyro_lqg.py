"""The derived model with the ankle torque, held by one LQG (derive/lqg.py) on the board's
tilt, the gyro's rate and the cart position: it commands the cart force and the ankle
torque itself (the cart's MRAC is not run) and hands the steady load to the cart."""

from derive.designs.loops.gyro_lqg import LOOP
from derive.designs.spec import DesignSpec

SPEC = DesignSpec(
    name="gyro-lqg", order=4, summary="an LQG on the gyro's rate drives the cart and the ankle",
    model="derived", paper_simplification=False, ignored_robot_keys=(),
    loop=LOOP, reference_model="own", adaptation="robust",
    # the float32 build on the back-to-back test's open-loop inputs: measured 2.3e-2 of each
    # output's scale (the modal basis' condition is 8.6e3, and open loop the torque's
    # integrator winds to the bounds, where one float32 rounding moves a clamp)
    float_rtol=3e-2,
    # the generated step runs in the estimator's Schur or modal basis, the reference in its
    # own; the torque's integrator accumulates the rounding (measured 1.9e-6)
    reference_rtol=2e-5,
    # on ideal hardware (no delay, no lags) the variant for the white-noise tilt falls at
    # 1.5 s, designed for one sample of delay; the float32 rounding grows with the fall
    # (measured 7.4e-4 rad before it)
    closed_loop_theta_atol=1e-3,
)
