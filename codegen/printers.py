"""Printers: a CasADi SX algorithm -> native C99 or numpy statements.

The algorithm is read into a typed expression graph whose nodes are real or boolean, and
three of CasADi's encodings are folded back into what a C programmer would write:
- a flag, if_else_zero(c, 1), is the boolean c itself;
- if_else(c, a, b), stored as if_else_zero(c, a) + if_else_zero(!c, b), is one select;
- fmin(fmax(x, lo), hi) with constant bounds is one inline clamp (no fminf/fmaxf call).
Conditions must be boolean and arithmetic must be real: a float used as a truth value, a
boolean used as a number or a float compared for equality is refused, so the C needs no
`!= 0.0f` tests. A short node used once is inlined into its consumer; the rest get a
temporary.

Both languages print min, max and clamp from the same comparisons, so they agree on every
input; a clamp maps NaN to its lower bound, as fmin(fmax(x, lo), hi) does.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

REAL, BOOL = "real", "bool"
INLINE_LIMIT = 100  # characters: a longer single-use expression gets its own temporary
_ARITHMETIC = {ca.OP_ADD: "add", ca.OP_SUB: "sub", ca.OP_MUL: "mul", ca.OP_DIV: "div",
               ca.OP_FMIN: "min", ca.OP_FMAX: "max"}
_UNARY = {ca.OP_NEG: "neg", ca.OP_FABS: "fabs", ca.OP_SQRT: "sqrt"}
_COMPARE = {ca.OP_LT: "lt", ca.OP_LE: "le"}
_LOGIC = {ca.OP_AND: "and", ca.OP_OR: "or"}


class PrinterError(TypeError):
    """The algorithm needs a construct the native printer refuses (see the module text)."""


@dataclass(frozen=True)
class Language:
    name: str
    literal: Callable[[float], str]
    true: str
    false: str
    forms: dict[str, str]  # node op -> format over {a}, {b}, {c}, {x}, {lo}, {hi}
    declare: str  # format over {type}, {lhs}, {rhs}
    assign: str  # format over {lhs}, {rhs}
    types: dict[str, str] = field(default_factory=dict)
    functions: dict[str, str] = field(default_factory=dict)  # node op -> the macro it uses


_SHARED = {"add": "({a} + {b})", "sub": "({a} - {b})", "mul": "({a} * {b})",
           "div": "({a} / {b})", "neg": "(-{a})", "lt": "({a} < {b})", "le": "({a} <= {b})"}


def float32_text(value: float) -> str:
    """The shortest decimal that reads back as the same float32, always with '.' or 'e'."""
    text = str(np.float32(value))
    if np.float32(text) != np.float32(value) or not any(ch in text for ch in ".e"):
        raise PrinterError(f"no float32 literal for {value!r}")
    return text


def _c_literal(value: float) -> str:
    return f"BALANCE_R({float32_text(value)}f, {float(value)!r})"


C99 = Language(
    name="c", literal=_c_literal, true="true", false="false",
    forms={**_SHARED, "fabs": "BALANCE_FABS({a})", "sqrt": "BALANCE_SQRT({a})",
           "and": "({a} && {b})", "or": "({a} || {b})", "not": "(!{a})",
           "select": "({c} ? {a} : {b})", "iez": "({c} ? {a} : {zero})",
           "min": "(({a} < {b}) ? {a} : {b})", "max": "(({a} > {b}) ? {a} : {b})",
           "clamp": "(({x} > {lo}) ? (({x} < {hi}) ? {x} : {hi}) : {lo})"},
    declare="const {type} {lhs} = {rhs};", assign="{lhs} = {rhs};",
    types={REAL: "balance_real_t", BOOL: "bool"},
    functions={"fabs": "BALANCE_FABS", "sqrt": "BALANCE_SQRT"},
)

PYTHON = Language(
    name="python", literal=lambda value: repr(float(value)), true="True", false="False",
    forms={**_SHARED, "fabs": "_fabs({a})", "sqrt": "_sqrt({a})",
           "and": "_and({a}, {b})", "or": "_or({a}, {b})", "not": "_not({a})",
           "select": "_where({c}, {a}, {b})", "iez": "_where({c}, {a}, {zero})",
           "min": "_where({a} < {b}, {a}, {b})", "max": "_where({a} > {b}, {a}, {b})",
           "clamp": "_where({x} > {lo}, _where({x} < {hi}, {x}, {hi}), {lo})"},
    declare="{lhs} = {rhs}", assign="{lhs} = {rhs}",
)


@dataclass(frozen=True)
class Node:
    op: str  # "input", "const", or a key of Language.forms
    args: tuple[int, ...] = ()
    kind: str = REAL
    value: float = 0.0
    name: str = ""


@dataclass
class Graph:
    """The algorithm as typed nodes; `outputs` are node ids in the function's output order."""

    nodes: list[Node]
    outputs: list[int]

    def add(self, node: Node) -> int:
        self.nodes.append(node)
        return len(self.nodes) - 1

    def is_const(self, k: int, value: float | None = None) -> bool:
        node = self.nodes[k]
        return node.op == "const" and (value is None or node.value == value)


def graph(fn: ca.Function, inputs: list[str], kinds: dict[str, str]) -> Graph:
    """Read fn's instructions into a Graph; `kinds` gives the boolean inputs."""
    g = Graph([], [-1] * fn.n_out())
    work: dict[int, int] = {}
    for k in range(fn.n_instructions()):
        op, args, out = fn.instruction_id(k), fn.instruction_input(k), fn.instruction_output(k)
        if op == ca.OP_OUTPUT:
            g.outputs[out[0]] = work[args[0]]
        elif op == ca.OP_INPUT:
            name = inputs[args[0]]
            work[out[0]] = g.add(Node("input", kind=kinds.get(name, REAL), name=name))
        elif op == ca.OP_CONST:
            work[out[0]] = g.add(Node("const", value=float(fn.instruction_constant(k))))
        else:
            work[out[0]] = _fold(g, op, [work[i] for i in args])
    return g


def _fold(g: Graph, op: int, a: list[int]) -> int:
    kinds = [g.nodes[i].kind for i in a]
    if op == ca.OP_ASSIGN:
        return a[0]
    if op == ca.OP_SQ:
        return _real(g, "mul", [a[0], a[0]], kinds[:1])
    if op == ca.OP_TWICE:
        return _real(g, "add", [a[0], a[0]], kinds[:1])
    if op == ca.OP_INV:
        return _real(g, "div", [g.add(Node("const", value=1.0)), a[0]], kinds)
    if op in _COMPARE:
        _require(kinds, REAL, _COMPARE[op])
        return g.add(Node(_COMPARE[op], tuple(a), BOOL))
    if op in (ca.OP_EQ, ca.OP_NE):
        raise PrinterError("equality test on floats: compare against the bounds instead")
    if op in _LOGIC or op == ca.OP_NOT:
        name = _LOGIC.get(op, "not")
        _require(kinds, BOOL, name)
        return g.add(Node(name, tuple(a), BOOL))
    if op == ca.OP_IF_ELSE_ZERO:
        return _if_else_zero(g, a[0], a[1])
    if op == ca.OP_ADD:
        select = _select(g, a[0], a[1])
        if select is not None:
            return select
    if op == ca.OP_FMIN:
        clamp = _clamp(g, a)
        if clamp is not None:
            return clamp
    if op in _ARITHMETIC:
        return _real(g, _ARITHMETIC[op], a, kinds)
    if op in _UNARY:
        return _real(g, _UNARY[op], a, kinds)
    raise PrinterError(f"CasADi operation {op} is not supported")


def _require(kinds: list[str], kind: str, what: str) -> None:
    if any(k != kind for k in kinds):
        raise PrinterError(f"{what} needs {kind} operands, got {kinds}")


def _real(g: Graph, name: str, a: list[int], kinds: list[str]) -> int:
    _require(kinds, REAL, name)
    return g.add(Node(name, tuple(a)))


def _if_else_zero(g: Graph, cond: int, value: int) -> int:
    if g.nodes[cond].kind != BOOL:
        raise PrinterError("if_else condition is a float: derive it as a relation")
    if g.is_const(value, 1.0):
        return cond  # a flag: the condition itself
    _require([g.nodes[value].kind], REAL, "if_else value")
    return g.add(Node("iez", (cond, value)))


def _select(g: Graph, x: int, y: int) -> int | None:
    """if_else_zero(c, a) + if_else_zero(!c, b) -> select(c, a, b)."""
    nx, ny = g.nodes[x], g.nodes[y]
    if nx.op != "iez" or ny.op != "iez":
        return None
    for first, second in ((nx, ny), (ny, nx)):
        negated = g.nodes[second.args[0]]
        if negated.op == "not" and negated.args[0] == first.args[0]:
            return g.add(Node("select", (first.args[0], first.args[1], second.args[1])))
    return None


def _clamp(g: Graph, a: list[int]) -> int | None:
    """fmin(fmax(x, lo), hi) with constant bounds, in either operand order -> clamp."""
    for hi, inner in ((a[0], a[1]), (a[1], a[0])):
        node = g.nodes[inner]
        if not g.is_const(hi) or node.op != "max":
            continue
        for lo, x in ((node.args[0], node.args[1]), (node.args[1], node.args[0])):
            if g.is_const(lo) and not g.is_const(x) and g.nodes[lo].value <= g.nodes[hi].value:
                return g.add(Node("clamp", (x, lo, hi)))
    return None


@dataclass(frozen=True)
class Printed:
    statements: list[str]
    operations: int
    output_kinds: list[str]
    functions: frozenset[str]  # the math macros the statements use


def print_function(fn: ca.Function, lang: Language, inputs: list[str], outputs: list[str],
                   kinds: dict[str, str] | None = None, prefix: str = "w") -> Printed:
    """Statements computing `outputs` (names) from `inputs` (names) through fn's algorithm.
    `kinds` names the boolean inputs and the outputs that must be boolean (a constant
    output there prints as true/false)."""
    kinds = kinds or {}
    g = graph(fn, inputs, kinds)
    live = _live(g)
    uses = _uses(g, live)
    text: dict[int, str] = {}
    statements: list[str] = []
    outputs_only = {k for k in g.outputs if uses[k] == 1}
    for k in sorted(live):
        node = g.nodes[k]
        if node.op == "input":
            text[k] = node.name
        elif node.op == "const":
            text[k] = lang.literal(node.value)
        else:
            rhs = _form(lang, node, text)
            if uses[k] > 1 or (len(rhs) > INLINE_LIMIT and k not in outputs_only):
                name = f"{prefix}{k}"
                statements.append(lang.declare.format(type=lang.types.get(node.kind, ""),
                                                      lhs=name, rhs=rhs))
                rhs = name
            text[k] = rhs
    out_kinds = []
    for name, k in zip(outputs, g.outputs, strict=True):
        kind, node = kinds.get(name, g.nodes[k].kind), g.nodes[k]
        if node.op == "const":
            text[k] = print_constant(lang, node.value, kind)
        elif node.kind != kind:
            raise PrinterError(f"{name} must be {kind}, is {node.kind}")
        statements.append(lang.assign.format(lhs=name, rhs=text[k]))
        out_kinds.append(kind)
    ops = [g.nodes[k].op for k in live if g.nodes[k].op not in ("input", "const")]
    return Printed(statements, len(ops), out_kinds,
                   frozenset(lang.functions[op] for op in ops if op in lang.functions))


def print_constant(lang: Language, value: float, kind: str) -> str:
    if kind == BOOL:
        return lang.true if value else lang.false
    return lang.literal(value)


def _live(g: Graph) -> set[int]:
    live: set[int] = set()
    stack = list(g.outputs)
    while stack:
        k = stack.pop()
        if k not in live:
            live.add(k)
            stack.extend(g.nodes[k].args)
    return live


def _uses(g: Graph, live: set[int]) -> dict[int, int]:
    """How many times each node's text would appear: a clamp names x three times."""
    uses = dict.fromkeys(live, 0)
    for k in live:
        node = g.nodes[k]
        weights = {"clamp": (3, 2, 2), "min": (2, 2), "max": (2, 2)}.get(node.op)
        for i, arg in enumerate(node.args):
            uses[arg] += weights[i] if weights else 1
    for k in g.outputs:
        uses[k] += 1
    return uses


def _form(lang: Language, node: Node, text: dict[int, str]) -> str:
    a = [text[i] for i in node.args]
    if node.op == "clamp":
        return lang.forms["clamp"].format(x=a[0], lo=a[1], hi=a[2])
    if node.op == "select":
        return lang.forms["select"].format(c=a[0], a=a[1], b=a[2])
    if node.op == "iez":
        return lang.forms["iez"].format(c=a[0], a=a[1], zero=lang.literal(0.0))
    return lang.forms[node.op].format(a=a[0], b=a[1] if len(a) > 1 else "")
