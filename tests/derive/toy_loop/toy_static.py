"""A toy design: the toy static-feedback loop on the derived model, the robust MRAC."""
# ruff: noqa: I001 (its loop module exists only in the copy the test makes)

from derive.designs.loops.static_feedback import LOOP
from derive.designs.spec import DesignSpec

SPEC = DesignSpec(
    name="toy-static", order=4, summary="static feedback on theta and y (a toy)",
    model="derived", paper_simplification=False, ignored_robot_keys=(),
    loop=LOOP, reference_model="own", adaptation="robust", float_rtol=5e-5,
)
