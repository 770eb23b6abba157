"""The parts of a step that depend on the live parameter table alone, hoisted out of it.

balance_param_set and balance_default_params compute them once, when a value changes; the
step reads the result (issue 34: the live table's cost won back). A hoisted value is a
maximal subexpression whose free symbols are all tunables, or the numbers and tunables among
one sum's or product's terms: T_s*Gamma_x11 in -T_s*Gamma_x11*ePB*y, 1/(1 - a*k1 - b*k2)
in the algebraic loop of Eq. 11/16. A value is stored with its sign taken out, so e and -e
are one value and a bare -k1 is not one: a negation in the step costs the compiler
nothing, two values a load each and the common subexpressions it would have found. The
generated Python computes the same values, from the same expressions, at the start of its
kernel."""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from derive.controller import Block

PREFIX = "derived_"


@dataclass(frozen=True)
class Hoisted:
    derived: Block  # derived_0, derived_1, ... from the tunables
    blocks: list[Block]  # the step's blocks, reading them


def hoist(blocks: list[Block], tunables: tuple[str, ...]) -> Hoisted:
    table: dict[sp.Expr, sp.Symbol] = {}
    live = frozenset(tunables)

    def tunables_only(e: sp.Basic) -> bool:
        return (isinstance(e, sp.Expr) and bool(e.free_symbols)
                and all(s.name in live for s in e.free_symbols))

    def named(e: sp.Expr) -> sp.Expr:
        if isinstance(e, sp.Symbol):
            return e
        if e.could_extract_minus_sign():  # one value for +-e: the compiler folds the sign
            return -named(-e)
        if e not in table:
            table[e] = sp.Symbol(f"{PREFIX}{len(table)}", real=True)
        return table[e]

    def walk(e: sp.Basic) -> sp.Basic:
        if tunables_only(e):
            return named(e)
        if not e.args:
            return e
        if isinstance(e, sp.Add | sp.Mul):
            fixed = [a for a in e.args if a.is_Number or tunables_only(a)]
            if len(fixed) >= 2 and not all(a.is_Number for a in fixed):
                rest = [walk(a) for a in e.args if a not in fixed]
                return e.func(named(e.func(*fixed)), *rest)
        return e.func(*(walk(a) for a in e.args))

    def trial(e: sp.Basic) -> tuple[sp.Basic, dict[sp.Expr, sp.Symbol]]:
        """walk(e) and the values it would add to the table, the table left as it was."""
        before = dict(table)
        out = walk(e)
        added = {k: v for k, v in table.items() if k not in before}
        table.clear()
        table.update(before)
        return out, added

    def cheaper(e: sp.Basic) -> sp.Basic:
        """e with its table-only parts hoisted, distributed over the other symbols first when
        that leaves the step fewer operations (a*(b*x + c*y) -> (a*b)*x + (a*c)*y)."""
        plain = trial(e)
        if isinstance(e, sp.Expr) and any(s.name in live for s in e.free_symbols):
            others = sorted((s for s in e.free_symbols if s.name not in live), key=str)
            spread = trial(sp.collect(sp.expand(e), others))
            if sp.count_ops(spread[0]) < sp.count_ops(plain[0]):
                plain = spread
        table.update(plain[1])
        return plain[0]

    step = [Block(b.equation, b.title, tuple((name, cheaper(expr)) for name, expr in b.assignments))
            for b in blocks]
    derived = Block("live table", "the step's parts that depend on the parameter table alone",
                    tuple((symbol.name, expr) for expr, symbol in table.items()))
    return Hoisted(derived, step)
