"""The live parameter table (balance_params_t): generated from the design's tunables, the
same in the C and the Python module, bounded, and kept through a STATE_RESET."""

import math

import numpy as np
import pytest

from codegen.outputs import record_of
from derive.designs import DESIGNS
from sim.loop.controllers import CController, load_python_module

from ..conftest import REPO


def _folder(design: str):
    return REPO / "generated" / design / "scenario1"


@pytest.mark.parametrize("design", DESIGNS)
def test_the_table_is_the_designs_tunables_in_c_and_python(design):
    rows = record_of(_folder(design)).tunables
    module = load_python_module(_folder(design))
    assert list(module.PARAMS) == [r["name"] for r in rows]
    c = CController(_folder(design), double=True)
    for r in rows:
        assert module.PARAMS[r["name"]] == (r["default"], r["lo"], r["hi"])
        assert getattr(c.state.params, r["name"]) == r["default"]
        assert r["lo"] <= r["default"] <= r["hi"]


@pytest.mark.parametrize("design", DESIGNS)
def test_a_value_outside_its_bounds_or_nan_changes_nothing(design):
    module = load_python_module(_folder(design))
    c = CController(_folder(design), double=True)
    py = module.BalanceController()
    name, (default, lo, hi) = next(iter(module.PARAMS.items()))
    for bad in (hi * 1.01 + 1.0, lo - 1.0, math.nan):
        assert not c.set_param(name, bad) and not py.set_param(name, bad)
    assert getattr(c.state.params, name) == default and py.params[name] == default
    assert c.set_param(name, lo) and py.set_param(name, lo)
    assert getattr(c.state.params, name) == lo and py.params[name] == lo


MRAC_ROWS = ("F_max", "Gamma_x11", "Gamma_x22", "Gamma_r")


def _gain(design: str) -> str:
    """The loop kind's first live parameter: the table's first row that is not the MRAC's."""
    return next(t["name"] for t in record_of(_folder(design)).tunables if t["name"] not in MRAC_ROWS)


@pytest.mark.parametrize("design", DESIGNS)
def test_a_changed_gain_changes_c_and_python_alike(design):
    """The double C build and the Python module step on the same retuned table."""
    module = load_python_module(_folder(design))
    name = _gain(design)
    default, lo, hi = module.PARAMS[name]
    value = lo if default - lo > hi - default else hi  # the bound farthest from the default
    y_eq = record_of(_folder(design)).y_eq
    runs = {}
    for tuned in (False, True):
        c, py = CController(_folder(design), double=True), module.BalanceController()
        if tuned:
            assert c.set_param(name, value) and py.set_param(name, value)
        rows = []
        for k in range(200):
            theta, y = 0.02 * math.cos(0.05 * k), y_eq + 0.01 * math.sin(0.03 * k)
            rows.append((c.step(theta, y, 0.0, 0.0), py.step(theta, y, 0.0, 0.0)))
        runs[tuned] = rows
        for out_c, out_py in rows:
            assert np.allclose([out_c[0], out_c[4]], [out_py[0], out_py[4]], rtol=1e-9, atol=1e-12)
    changed = [abs(a[0][4] - b[0][4]) + abs(a[0][0] - b[0][0]) for a, b in zip(runs[True], runs[False],
                                                                          strict=True)]
    assert max(changed) > 1e-3  # the gain is live: the commands move with it


def test_a_state_reset_keeps_the_table():
    c = CController(_folder("ankle-assist"), double=True)
    assert c.set_param("k1_a", 70.0)
    c.state.started, c.state.eta = 1.0, math.inf
    status = c.step(0.01, 0.1, 0.0, 0.0)[3]
    assert status & 0x10  # STATE_RESET
    assert c.state.eta == 0.0 and c.state.params.k1_a == 70.0
