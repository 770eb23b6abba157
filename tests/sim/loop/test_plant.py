"""Physical checks of the plants that no gain can tune."""

import numpy as np
import pytest
from scipy.linalg import expm

from codegen.programs import design
from derive.params import load
from sim.loop.plant import ROBOT_KEYS, Plant, rk4

from ...conftest import PARAMS


def _robot(params, **override):
    robot = {k: getattr(params, k) for k in ROBOT_KEYS}
    robot.update(override)
    return robot


def test_derived_plant_conserves_energy_without_friction_or_force():
    p = load(PARAMS[0])
    plant = Plant("derived", _robot(p, b=0.0, I_c=0.02, h=0.05))
    x = np.array([[0.05, 0.3, 0.08, -0.2]])
    e0 = plant.energy(x)
    for _ in range(2000):  # 2 s at 1 ms
        x = rk4(lambda s: plant.coupled(s, np.zeros(1)), x, 1e-3)
    assert abs(plant.energy(x)[0] - e0[0]) < 1e-8 * max(1.0, abs(e0[0]))


@pytest.mark.parametrize("name", ["paper", "derived"])
def test_equilibrium_of_eq7_stays_put(name):
    p = load(PARAMS[0])
    plant = Plant(name, _robot(p))
    x = np.array([[0.0, 0.0, p.m * p.y_m / p.M, 0.0]])
    for _ in range(1000):  # 1 s: the equilibrium is unstable, so round-off grows as exp(4.8 t)
        x = rk4(lambda s: plant.coupled(s, np.zeros(1)), x, 1e-3)
    assert np.abs(x[0] - [0.0, 0.0, p.m * p.y_m / p.M, 0.0]).max() < 1e-12


@pytest.mark.parametrize("name", ["derived"])
def test_linearised_and_nonlinear_agree_for_small_tilts(name):
    """(The paper plant is Eq. 9, already linear; its `linear` block linearises Eq. 3.)"""
    p = load(PARAMS[1])
    d = design(p, "corrected")
    A, B = d.linear()
    plant = Plant(name, _robot(p) if name == "derived" else _robot(p, I_c=0.0, h=0.0))
    y_eq = d.first.y_eq
    dx0 = np.array([1e-4, 0.0, 0.0, 0.0])
    x = (np.array([0.0, 0.0, y_eq, 0.0]) + dx0)[None, :]
    for _ in range(300):
        x = rk4(lambda s: plant.coupled(s, np.zeros(1)), x, 1e-3)
    linear = expm(A * 0.3) @ dx0
    nonlinear = x[0] - [0.0, 0.0, y_eq, 0.0]
    assert np.abs(nonlinear - linear).max() < 1e-3 * np.abs(linear).max()
