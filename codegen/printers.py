"""Printers: a CasADi SX algorithm -> C99 or Python statements.

CasADi's own C generator prints unsuffixed double literals and double math calls
(sqrt, fmin, fabs) even with casadi_real=float, so the controller is printed here
from the same instruction list: literals go through BALANCE_R() (f-suffixed in the
float build) and math through BALANCE_F*() macros (fminf/fmaxf/fabsf in the float build).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca

STRUCTURAL = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST}


@dataclass(frozen=True)
class Language:
    name: str
    literal: Callable[[float], str]
    binary: dict[int, str]
    unary: dict[int, str]
    comparison: str  # format with {a} {op} {b}; result 1 or 0
    if_else_zero: str
    assign: str  # format with {lhs} {rhs}


def _c_literal(value: float) -> str:
    text = repr(float(value))
    return f"BALANCE_R({text})"


def _py_literal(value: float) -> str:
    return repr(float(value))


_COMPARE = {ca.OP_LT: "<", ca.OP_LE: "<=", ca.OP_EQ: "==", ca.OP_NE: "!="}

C99 = Language(
    name="c",
    literal=_c_literal,
    binary={ca.OP_ADD: "({a} + {b})", ca.OP_SUB: "({a} - {b})", ca.OP_MUL: "({a} * {b})",
            ca.OP_DIV: "({a} / {b})", ca.OP_FMIN: "BALANCE_FMIN({a}, {b})",
            ca.OP_FMAX: "BALANCE_FMAX({a}, {b})", ca.OP_AND: "(({a} != 0 && {b} != 0) ? "
            "BALANCE_R(1.0) : BALANCE_R(0.0))", ca.OP_OR: "(({a} != 0 || {b} != 0) ? "
            "BALANCE_R(1.0) : BALANCE_R(0.0))"},
    unary={ca.OP_NEG: "(-{a})", ca.OP_SQ: "({a} * {a})", ca.OP_TWICE: "({a} + {a})",
           ca.OP_FABS: "BALANCE_FABS({a})", ca.OP_SQRT: "BALANCE_SQRT({a})",
           ca.OP_INV: "(BALANCE_R(1.0) / {a})", ca.OP_ASSIGN: "{a}",
           ca.OP_NOT: "(({a} == 0) ? BALANCE_R(1.0) : BALANCE_R(0.0))"},
    comparison="(({a} {op} {b}) ? BALANCE_R(1.0) : BALANCE_R(0.0))",
    if_else_zero="(({a} != 0) ? {b} : BALANCE_R(0.0))",
    assign="{lhs} = {rhs};",
)

PYTHON = Language(
    name="python",
    literal=_py_literal,
    binary={ca.OP_ADD: "({a} + {b})", ca.OP_SUB: "({a} - {b})", ca.OP_MUL: "({a} * {b})",
            ca.OP_DIV: "({a} / {b})", ca.OP_FMIN: "_fmin({a}, {b})", ca.OP_FMAX: "_fmax({a}, {b})",
            ca.OP_AND: "_where(({a} != 0) & ({b} != 0), 1.0, 0.0)",
            ca.OP_OR: "_where(({a} != 0) | ({b} != 0), 1.0, 0.0)"},
    unary={ca.OP_NEG: "(-{a})", ca.OP_SQ: "({a} * {a})", ca.OP_TWICE: "({a} + {a})",
           ca.OP_FABS: "_fabs({a})", ca.OP_SQRT: "_sqrt({a})", ca.OP_INV: "(1.0 / {a})",
           ca.OP_ASSIGN: "{a}", ca.OP_NOT: "_where({a} == 0, 1.0, 0.0)"},
    comparison="_where({a} {op} {b}, 1.0, 0.0)",
    if_else_zero="_where({a} != 0, {b}, 0.0)",
    assign="{lhs} = {rhs}",
)


@dataclass(frozen=True)
class Printed:
    statements: list[str]
    temporaries: list[str]
    operations: int


def operation_count(fn: ca.Function) -> int:
    return sum(1 for k in range(fn.n_instructions()) if fn.instruction_id(k) not in STRUCTURAL)


def print_function(fn: ca.Function, lang: Language, inputs: list[str], outputs: list[str],
                   prefix: str = "w") -> Printed:
    """Statements computing `outputs` (names) from `inputs` (names) through fn's algorithm."""
    text: dict[int, str] = {}
    statements: list[str] = []
    temporaries: set[str] = set()
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        args = fn.instruction_input(k)
        out = fn.instruction_output(k)
        if op == ca.OP_INPUT:
            text[out[0]] = inputs[args[0]]
        elif op == ca.OP_CONST:
            text[out[0]] = lang.literal(fn.instruction_constant(k))
        elif op == ca.OP_OUTPUT:
            statements.append(lang.assign.format(lhs=outputs[out[0]], rhs=text[args[0]]))
        else:
            rhs = _expression(lang, op, [text[i] for i in args])
            name = f"{prefix}{out[0]}"
            statements.append(lang.assign.format(lhs=name, rhs=rhs))
            temporaries.add(name)
            text[out[0]] = name
    return Printed(statements, sorted(temporaries, key=lambda s: int(s[len(prefix):])),
                   operation_count(fn))


def _expression(lang: Language, op: int, a: list[str]) -> str:
    if op in lang.binary:
        return lang.binary[op].format(a=a[0], b=a[1])
    if op in lang.unary:
        return lang.unary[op].format(a=a[0])
    if op in _COMPARE:
        return lang.comparison.format(a=a[0], op=_COMPARE[op], b=a[1])
    if op == ca.OP_IF_ELSE_ZERO:
        return lang.if_else_zero.format(a=a[0], b=a[1])
    raise NotImplementedError(f"{lang.name} printer: CasADi operation {op} is not supported")
