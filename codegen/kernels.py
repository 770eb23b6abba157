"""sympy blocks -> CasADi SX functions (the numeric kernels, common-subexpression eliminated)."""

from __future__ import annotations

import re
from collections.abc import Callable

import casadi as ca
import sympy as sp

from derive.controller import Block


class UnsupportedExpression(TypeError):
    pass


def _binary_chain(op: Callable, args: list) -> ca.SX:
    out = args[0]
    for arg in args[1:]:
        out = op(out, arg)
    return out


def to_casadi(expr: sp.Basic, env: dict[str, ca.SX]) -> ca.SX:
    """Translate a sympy expression over real symbols into CasADi SX."""
    rec = lambda e: to_casadi(e, env)  # noqa: E731
    if isinstance(expr, sp.Symbol):
        return env[expr.name]
    if isinstance(expr, sp.Number):
        return ca.SX(float(expr))
    if isinstance(expr, sp.Add):
        return _binary_chain(lambda a, b: a + b, [rec(a) for a in expr.args])
    if isinstance(expr, sp.Mul):
        return _binary_chain(lambda a, b: a * b, [rec(a) for a in expr.args])
    if isinstance(expr, sp.Pow):
        base, exponent = expr.args
        if exponent == -1:
            return 1 / rec(base)
        if exponent == 2:
            return rec(base) ** 2
        return rec(base) ** rec(exponent)
    if isinstance(expr, sp.Min):
        return _binary_chain(ca.fmin, [rec(a) for a in expr.args])
    if isinstance(expr, sp.Max):
        return _binary_chain(ca.fmax, [rec(a) for a in expr.args])
    if isinstance(expr, sp.Abs):
        return ca.fabs(rec(expr.args[0]))
    if isinstance(expr, sp.Piecewise):
        (value, cond), (otherwise, always) = expr.args
        if always != sp.true:
            raise UnsupportedExpression(f"Piecewise needs a final True branch: {expr}")
        return ca.if_else(rec(cond), rec(value), rec(otherwise))
    if isinstance(expr, sp.And):
        return _binary_chain(ca.logic_and, [rec(a) for a in expr.args])
    if isinstance(expr, sp.Or):
        return _binary_chain(ca.logic_or, [rec(a) for a in expr.args])
    if isinstance(expr, sp.Not):
        return ca.logic_not(rec(expr.args[0]))
    if expr in (sp.true, sp.false):
        return ca.SX(1.0 if expr == sp.true else 0.0)
    relations = {sp.StrictGreaterThan: lambda a, b: a > b, sp.StrictLessThan: lambda a, b: a < b,
                 sp.GreaterThan: lambda a, b: a >= b, sp.LessThan: lambda a, b: a <= b,
                 sp.Unequality: lambda a, b: a != b}
    for kind, op in relations.items():
        if isinstance(expr, kind):
            return op(rec(expr.lhs), rec(expr.rhs))
    functions = {sp.sin: ca.sin, sp.cos: ca.cos, sp.exp: ca.exp, sp.sqrt: ca.sqrt}
    for kind, fn in functions.items():
        if isinstance(expr, kind):
            return fn(rec(expr.args[0]))
    raise UnsupportedExpression(f"no CasADi translation for {type(expr).__name__}: {expr}")


def block_function(block: Block, outputs: list[str] | None = None) -> ca.Function:
    """The block as one SX function; `outputs` keeps only the values used downstream."""
    env = {name: ca.SX.sym(name) for name in block.inputs}
    for name, expr in block.assignments:
        env[name] = to_casadi(expr, env)
    keep = list(block.outputs) if outputs is None else outputs
    name = "eq_" + "_".join(re.findall(r"[A-Za-z0-9]+", block.equation))
    return ca.Function(name, [env[n] for n in block.inputs], [env[n] for n in keep],
                       list(block.inputs), keep, {"cse": True})
