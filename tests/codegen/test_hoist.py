"""codegen/hoist.py: the step's table-only parts computed once per change, the same values
in the step, and the C and Python builds agreeing on every row of the table."""

import math
import random

import numpy as np
import pytest
import sympy as sp

from codegen.generate import Programs
from codegen.hoist import PREFIX, hoist
from codegen.kernels import block_function
from codegen.outputs import record_of
from codegen.programs import design as make
from derive.controller import Block, blocks, tunable_names
from derive.designs import DESIGNS
from derive.params import load
from sim.loop.controllers import CController, load_python_module

from ..conftest import REPO

G, K1, K2, X, Y = sp.symbols("Gamma k1 k2 x y", real=True)


def _one(expr: sp.Expr, tunables=("Gamma", "k1", "k2")):
    out = hoist([Block("1", "test", (("out", expr),))], tunables)
    return dict(out.derived.assignments), out.blocks[0].assignments[0][1]


def test_the_numbers_and_tunables_of_a_product_become_one_value_with_the_sign_outside():
    derived, step = _one(-sp.Float(0.01) * G * X * Y)
    assert list(derived.values()) == [sp.Float(0.01) * G]
    assert step == -sp.Symbol(f"{PREFIX}0", real=True) * X * Y


def test_e_and_minus_e_are_one_value_and_a_bare_negation_none():
    out = hoist([Block("1", "t", (("a", 2 * G * X), ("b", -2 * G * Y), ("c", -K1 * X)))], ("Gamma", "k1"))
    assert [e for _, e in out.derived.assignments] == [2 * G]
    assert out.blocks[0].assignments[2][1] == -K1 * X


def test_a_quotient_of_the_table_is_distributed_when_the_step_gets_cheaper():
    derived, step = _one((K1 * X + K2 * Y) / (1 - K1 - K2))
    assert step.free_symbols == {X, Y, *(sp.Symbol(n, real=True) for n in derived)}
    assert sp.count_ops(step) == 3  # two products and a sum: no division left in the step


def test_a_sum_of_step_values_times_one_tunable_stays_as_it_is():
    derived, step = _one(G * (X + Y))
    assert derived == {} and step == G * (X + Y)


@pytest.mark.parametrize("design", DESIGNS)
def test_every_designs_step_with_its_derived_values_is_the_step_it_replaced(design, scenario1):
    d = make(load(scenario1), design, Programs.committed().modules)
    original = blocks(d)
    out = hoist(original, tunable_names(d))
    rng = random.Random(7)
    derive = block_function(out.derived)
    for _ in range(5):
        point = {n: rng.uniform(0.5, 2.0) for b in original for n in b.inputs}
        derived = dict(zip(out.derived.outputs,
                           (float(v) for v in derive(*(point[n] for n in out.derived.inputs))),
                           strict=True))
        point |= derived
        for before, after in zip(original, out.blocks, strict=True):
            a = block_function(before)(*(point[n] for n in before.inputs))
            b = block_function(after)(*(point[n] for n in after.inputs))
            a, b = ([float(v) for v in (x if isinstance(x, (list, tuple)) else [x])] for x in (a, b))
            assert np.allclose(a, b, rtol=1e-12, atol=1e-12), before.equation
            point |= dict(zip(before.outputs, a, strict=True))


def _folder(design: str):
    return REPO / "generated" / design / "scenario1"


@pytest.mark.parametrize("design", DESIGNS)
def test_every_row_set_in_c_recomputes_what_the_python_kernel_computes(design):
    """balance_param_set's derive_params against the Python kernel's own, row by row, at the
    bound farthest from the default: the double C build and Python step alike."""
    module = load_python_module(_folder(design))
    y_eq = record_of(_folder(design)).y_eq
    for name, (default, lo, hi) in module.PARAMS.items():
        value = lo if default - lo > hi - default else hi
        c, py = CController(_folder(design), double=True), module.BalanceController()
        assert c.set_param(name, value) and py.set_param(name, value)
        for k in range(60):
            theta, y = 0.02 * math.cos(0.05 * k), y_eq + 0.01 * math.sin(0.03 * k)
            out_c, out_py = c.step(theta, y, 0.0, 0.0), py.step(theta, y, 0.0, 0.0)
            assert np.allclose([out_c[0], out_c[4]], [out_py[0], out_py[4]], rtol=1e-9, atol=1e-12), name
