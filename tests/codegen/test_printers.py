"""The native printer: what it folds, what it refuses, and that its Python agrees with
CasADi's own evaluation of the same function."""

import casadi as ca
import numpy as np
import pytest

from codegen.printers import BOOL, C99, PYTHON, PrinterError, float32_text, print_function

X, Y = ca.SX.sym("x"), ca.SX.sym("y")


def _fn(*outputs: ca.SX) -> ca.Function:
    return ca.Function("f", [X, Y], list(outputs), {"cse": True})


def _evaluate(fn: ca.Function, x: np.ndarray, y: np.ndarray) -> list[np.ndarray]:
    names = [f"out{i}" for i in range(fn.n_out())]
    printed = print_function(fn, PYTHON, ["x", "y"], names)
    scope = {"_fabs": np.fabs, "_sqrt": np.sqrt, "_where": np.where, "_and": np.logical_and,
             "_or": np.logical_or, "_not": np.logical_not, "x": x, "y": y}
    with np.errstate(all="ignore"):
        exec("\n".join(printed.statements), scope)  # noqa: S102
    return [np.broadcast_to(scope[n], x.shape).astype(float) for n in names]


def _casadi(fn: ca.Function, x: np.ndarray, y: np.ndarray) -> list[np.ndarray]:
    out = fn.map(len(x))(x, y)
    return [np.asarray(o).ravel() for o in (out if isinstance(out, tuple) else (out,))]


def test_select_and_flag_are_native():
    fn = _fn(ca.if_else(X < Y, 2 * X, X * Y), ca.if_else(X > 1, 1, 0))
    c = print_function(fn, C99, ["x", "y"], ["a", "flag"], {"flag": BOOL})
    text = "\n".join(c.statements)
    assert "?" in text and "!= 0" not in text and "1.0f, 1.0) :" not in text
    assert c.output_kinds[1] == BOOL
    assert c.statements[-1] == "flag = (BALANCE_R(1.0f, 1.0) < x);"


def test_clamp_is_inline_and_matches_fmin_fmax_everywhere():
    fn = _fn(ca.fmin(ca.fmax(X, -1.5), 2.0))
    text = "\n".join(print_function(fn, C99, ["x", "y"], ["c"]).statements)
    assert "fmin" not in text and "fmax" not in text
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.normal(0, 3, 500), [np.nan, np.inf, -np.inf, -1.5, 2.0, -0.0]])
    got = _evaluate(fn, x, np.zeros_like(x))[0]
    np.testing.assert_array_equal(got, np.fmin(np.fmax(x, -1.5), 2.0))


def test_printed_python_equals_casadi_on_random_inputs():
    fn = _fn(ca.if_else(ca.logic_and(X > 0, Y < 1), X * Y - 3, ca.fabs(Y) / (1 + X * X)),
             ca.fmin(ca.fmax(X + Y, -1), 1), ca.logic_or(X < -2, Y > 2))
    rng = np.random.default_rng(1)
    x, y = rng.normal(0, 2, 2000), rng.normal(0, 2, 2000)
    for got, want in zip(_evaluate(fn, x, y), _casadi(fn, x, y), strict=True):
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("expr", [X == Y, ca.if_else(X, Y, 0), ca.logic_and(X, Y > 0)],
                         ids=["float-equality", "float-condition", "float-operand-of-and"])
def test_refuses_floats_used_as_truth_values(expr):
    with pytest.raises(PrinterError):
        print_function(_fn(expr), C99, ["x", "y"], ["out"])


def test_refuses_a_float_output_where_a_boolean_is_declared():
    with pytest.raises(PrinterError, match="must be bool"):
        print_function(_fn(X + Y), C99, ["x", "y"], ["out"], {"out": BOOL})


def _digits(text: str) -> int:
    mantissa = text.split("e")[0].replace("-", "").replace(".", "").lstrip("0")
    return max(len(mantissa.rstrip("0")), 1)


def _fewest_digits(value: float) -> int:
    return next(n for n in range(1, 10) if np.float32(f"{np.float32(value):.{n - 1}e}")
                == np.float32(value))


def test_float32_literals_are_shortest_and_round_trip():
    rng = np.random.default_rng(2)
    for value in [*rng.normal(0, 1e3, 300), *10.0 ** rng.uniform(-12, 12, 300), 0.1, 1.0, 128.0]:
        text = float32_text(value)
        assert np.float32(text) == np.float32(value)
        assert _digits(text) == _fewest_digits(value)
    assert float32_text(-12.815718590553253) == "-12.815719"
    assert float32_text(1.0) == "1.0" and float32_text(1e-10) == "1e-10"
