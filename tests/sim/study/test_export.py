"""sim/study/export.py: the plant and the controller as python-control objects close the loop
`balance margins` analyses (sim/study/linear.py), to the last digits."""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest

from codegen.outputs import record_of
from derive.designs import DESIGNS
from derive.params import load
from sim.loop.hardware import Hardware
from sim.study import export
from sim.study.linear import analyse, controller_matrices, frequencies, open_loops

from ...conftest import PARAMS, REPO


def _folder(name: str) -> str:
    return str(REPO / "generated" / name / PARAMS[0].stem)  # a string: the API takes either


@pytest.mark.parametrize("name", DESIGNS)
def test_control_feedback_closes_the_loop_balance_margins_analyses(name):
    """The closed loop's poles are the analysed loop's; the cart-force loop, broken with the
    ankle's closed, has the peak |S| and the disk margin `balance margins` prints."""
    p, folder = load(PARAMS[0]), _folder(name)
    hw = Hardware.of(p)
    plant, ctrl = export.plant(str(PARAMS[0]), folder), export.controller(folder)
    closed = control.feedback(plant, ctrl, sign=1)
    rec = record_of(folder)
    broken = open_loops(rec.linear, hw, controller_matrices(folder, rec.y_eq), p.Ts)["commands"]
    np.testing.assert_allclose(np.sort_complex(closed.poles()),  # the commands fed back
                               np.sort_complex(np.linalg.eigvals(broken.A + broken.B @ broken.C)),
                               atol=1e-9)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # python-control's note on its own sub-system ordering
        tau_closed = control.feedback(ctrl * plant, control.ss([], [], [], [[0, 0], [0, 1]], p.Ts),
                                      sign=1)
    L = -tau_closed[0, 0]
    S = 1.0 / (1.0 + L.frequency_response(frequencies(p.Ts)).complex.ravel())
    margins = analyse(p, folder, hw)["loops"]["u_c"]
    # python-control's chain of two systems against ours: measured to 2.4e-9 (gyro-lqg's
    # 37-state loop)
    assert np.abs(S).max() == pytest.approx(margins["peak_S"], rel=1e-8)
    assert 1.0 / np.abs(S - 0.5).max() == pytest.approx(margins["disk_alpha"], rel=1e-8)


@pytest.mark.parametrize("name", DESIGNS)
def test_the_continuous_plant_is_the_records_linearisation(name):
    plant = export.continuous_plant(_folder(name))
    A, B = record_of(_folder(name)).linear.matrices()
    np.testing.assert_array_equal(plant.A, A)
    np.testing.assert_array_equal(plant.B, B)
    assert plant.input_labels == ["u_c", "tau"] and plant.isctime()
