"""sim/export.py: the design as python-control objects agrees with the generated controller."""

from __future__ import annotations

import control
import numpy as np
import pytest

from codegen.outputs import generated_folder
from codegen.programs import design
from derive.contract import STATUS_BIT
from derive.designs import DESIGNS
from derive.params import load
from sim import export
from sim.controllers import python_controller

from ..conftest import PARAMS


@pytest.mark.parametrize("name", DESIGNS)
def test_the_exported_controller_is_the_generated_one_while_nothing_saturates(name):
    """Small tilts at rest on the equilibrium: the generated Python module's command (v, or
    tau for the ankle loop) equals the exported StateSpace driven from the bumpless start."""
    d = design(load(PARAMS[0]), name)
    ctrl = python_controller(generated_folder(PARAMS[0], name))
    ctrl.reset()
    rng = np.random.default_rng(3)
    theta = 1e-4 * np.cumsum(rng.normal(size=200))
    column = 4 if (d.spec.loop.kind == "ankle") else 2   # OUTPUTS: u_c, y_ref, v, status, tau
    out = np.array([ctrl.step(float(t), d.first.y_eq, 0.0) for t in theta])
    saturated = (out[:, 3].astype(int) & (STATUS_BIT["Y_REF_SATURATED"] | STATUS_BIT["TAU_SATURATED"])) != 0
    n = int(np.argmax(saturated)) if saturated.any() else len(theta)
    assert n >= 50, "the tilts should be small enough to stay linear for 0.5 s"
    eta0 = d.held_loop.eta_start_d * theta[0]
    exported = control.forced_response(export.controller(d), U=theta, X0=[eta0]).outputs
    generated = out[:, column]
    np.testing.assert_allclose(generated[:n], exported[:n], rtol=1e-9,
                               atol=1e-12 * np.abs(generated[:n]).max())


@pytest.mark.parametrize("name", DESIGNS)
def test_the_exported_plant_is_the_linearisation(name):
    d = design(load(PARAMS[0]), name)
    plant = export.plant(d)
    A, B = d.linear()
    np.testing.assert_array_equal(plant.A, A)
    np.testing.assert_array_equal(plant.B[:, :1], B)
    assert plant.ninputs == (2 if (d.spec.loop.kind == "ankle") else 1) and plant.isctime()
