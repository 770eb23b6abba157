"""`balance derive` and docs/derivation.md: the derivation, readable, straight from sympy.

`render` prints a model's equations for a terminal (sympy's pretty-print, never wrapped) or
as LaTeX; `derivation_markdown` writes the whole derivation as GitHub-rendered markdown
(`$$ ... $$` display math from sympy.latex).
"""

from __future__ import annotations

import sympy as sp

from derive import ankle, mrac, observer
from derive import published as pub
from derive.audit import audit
from derive.backstepping import eq5_form, equilibrium, first_subsystem
from derive.lagrange import MechanicalModel, derived_model, linearised
from derive.published import published_model
from derive.symbols import theta_d, theta_dd, y_d, y_dd

FRAME = """D, the stance foot, is the origin; x is horizontal toward the cart's side, z up.
The stance leg BD (length $L$) makes the angle $\\theta$ with the vertical, positive when
it leans toward the cart's side. $z_2$ runs along the leg, $y_2$ is perpendicular to it
through B and points to the cart's side. The cart $M$ sits at
$A = B + h\\,z_2 + y\\,y_2$ ($y$ is the cart's distance from B, on a rail at height $h$
above B), the body point mass $m$ at $C = B - y_m\\,y_2$ ($y_m$ is the body's distance from
B, on the other side). $u_c$ pushes the cart along $+y_2$, viscous friction $-b\\dot y$
acts on it, and the ankle torque $\\tau$ acts on the leg about D along $+\\theta$."""

GEOMETRY = """```
                 cart M            x_2 = y_2 direction -->
        C  o------B------[=]=A        (A = B + h z_2 + y y_2, C = B - y_m y_2)
         m        |  rail at h
                  |  z_2 (along the leg, theta from the vertical,
                  |       positive toward the cart's side)
                  |
                  D  (stance foot, origin; tau about D along +theta)
```"""


def model_named(name: str) -> MechanicalModel:
    return published_model() if name == "paper" else derived_model()


def sections(name: str) -> list[tuple[str, sp.Basic]]:
    model = model_named(name)
    fs = first_subsystem(model, paper_simplification=(name == "paper"))
    J5, torque5 = eq5_form(model)
    qdd = sp.Matrix([theta_dd, y_dd])
    out: list[tuple[str, sp.Basic]] = []
    if model.kinetic is not None:
        out += [("kinetic energy T", model.kinetic), ("potential energy V", model.potential)]
    out += [
        ("mass matrix M(q) (M(q) q_ddot = f)", model.mass),
        ("forcing f(q, q_dot, u_c)", model.forcing),
        ("equations of motion (= 0)", sp.Eq(model.mass * qdd - model.forcing, sp.zeros(2, 1))),
        ("Eq. 5 form: theta_ddot", sp.Eq(theta_dd, torque5 / J5)),
        ("Eq. 7 equilibrium y_eq", equilibrium(model)),
        ("delta", fs.delta),
        ("Eq. 10 v = alpha*(y - y_eq), alpha", fs.alpha),
        ("Eq. 11 X1 = theta - lambda*v, lambda", fs.lam),
        ("Eq. 11 a", fs.a),
        ("Eq. 11 b", fs.b),
    ]
    return out


def render(name: str, latex: bool = False, markdown: bool = False) -> str:
    if markdown:
        lines = [f"# model: {name}", ""]
        for title, expr in sections(name):
            lines += [f"**{title}**", "", _display(expr), ""]
        return "\n".join(lines)
    lines = [f"# model: {name}"]
    for title, expr in sections(name):
        body = sp.latex(expr) if latex else sp.pretty(expr, use_unicode=True, wrap_line=False)
        lines += [f"## {title}", body, ""]
    return "\n".join(lines)


NAMES = {theta_d: r"\dot\theta", y_d: r"\dot y", theta_dd: r"\ddot\theta", y_dd: r"\ddot y"}


def _latex(expr: sp.Basic) -> str:
    return sp.latex(expr, symbol_names=NAMES)


def _display(expr: sp.Basic) -> str:
    return f"$$\n{_latex(expr)}\n$$"


def _eq(lhs: str, expr: sp.Basic) -> str:
    return f"$$\n{lhs} = {_latex(expr)}\n$$"


def _linearisation() -> tuple[sp.Matrix, sp.Matrix, sp.Matrix]:
    """A, B and B_tau of the full model about its equilibrium, each entry factored: the
    design's linearisation (derive/lagrange.py linearised) with det M written out."""
    det = sp.Symbol("det_M")
    det_M, A, B, B_tau = linearised(derived_model(ankle=True), equilibrium(derived_model()), det)
    return tuple(m.subs(det, det_M).applyfunc(sp.factor) for m in (A, B, B_tau))


def _gains() -> list[str]:
    K, K_e = observer.continuous_gains()
    Phi, Gamma = observer.discretisation()
    K_d, K_e_d = observer.discrete_gains(Phi, Gamma)
    _, loop = observer.algebraic_loop()
    return [
        "Eq. 12 as a state space, its zero-order hold at $T_s$ (with $\\omega = \\sqrt{-a}$):",
        _eq("A", observer.A12), _eq("B", observer.B12), _eq("\\Phi", Phi), _eq("\\Gamma", Gamma),
        "Pole placement at $\\mu_1, \\mu_2$ and Ogata's minimum-order observer at $s_o$ "
        "(Eq. 14-16), continuous:",
        _eq("K", K), _eq("K_e", K_e),
        "Direct discrete design: $\\mathrm{eig}(\\Phi - \\Gamma K_d) = e^{\\mu_i T_s}$ "
        "(Ackermann) and the observer pole at $e^{s_o T_s}$:",
        _eq("K_d", K_d.applyfunc(sp.simplify)), _eq("K_{e,d}", sp.simplify(K_e_d)),
        "The algebraic loop $X_1 = \\theta - \\lambda v$, $v = -K\\hat x$ is solvable where",
        _eq("1 - \\lambda (k_1 + k_2 K_e)", loop),
        "The bumpless start: at the first valid sample $\\eta = c_0\\,\\theta$, so "
        "$\\hat X_2 = 0$:",
        _eq("c_0", observer.observer_start()),
    ]


def _mrac() -> list[str]:
    out = []
    for label, (A_m, B_m) in (("Eq. 18 as printed", (mrac.A_m_paper, mrac.B_m_paper)),
                              ("the toolchain's own reference model (unit DC gain)",
                               (mrac.A_m_own, mrac.B_m_own))):
        K_x, K_r = mrac.matching_gains(A_m, B_m)
        P = mrac.lyapunov(A_m)
        out += [f"With {label}:", _eq("A_m", A_m), _eq("B_m", B_m),
                "the matching gains of Eq. 23 and $P$ of Eq. 31 are",
                _eq("K_x", K_x), _eq("K_r", K_r), _eq("P", P)]
    kx_dot, kr_dot, _ = mrac.adaptive_laws(mrac.lyapunov(mrac.A_m_own))
    out += ["The adaptive laws of Eq. 37 (own reference model):",
            _eq("\\dot{\\hat K}_x", kx_dot), _eq("\\dot{\\hat K}_r", kr_dot),
            "`tests/derive/test_mrac.py` checks that with them $\\dot V = -e^T Q e$ (Eq. 38) "
            "for both reference models, that $V$ needs $\\Lambda > 0$, and that the projection "
            "only makes $\\dot V$ more negative."]
    return out


def _ankle() -> list[str]:
    s = ankle.ankle_subsystem(derived_model(ankle=True))
    return [
        "The ankle loop $\\ddot\\theta = c\\,\\theta + \\alpha (y - y_{eq}) + \\beta \\ddot y + "
        "b_\\tau \\tau$ about $y_{eq}$, with",
        _eq("c", s.c), _eq("b_\\tau", s.b_tau), _eq("J_0", s.J0),
        "is Eq. 12 with $X_1 = \\theta$, $v = \\tau$ and $\\lambda = 0$: the same pole placement "
        "and observer at `ankle.poles` and `ankle.observer_pole`. The cart integrates the "
        "torque, $\\dot\\xi = k_b \\tau$, $y_{ref} = y_{eq} + \\xi$, with",
        _eq("k_b", ankle.balance_gain(s, sp.Symbol("k_1")).subs(s.J0, sp.Symbol("J_0"))),
        "so that the quasi-static torque decays as $e^{p_b t}$; $|\\tau|$ is clamped to",
        _eq("\\tau_{max}", ankle.torque_limit()),
    ]


def _audit() -> list[str]:
    out = ["| equation | term | as printed | derived |", "| --- | --- | --- | --- |"]
    for entry in audit(derived_model()):
        if entry.agrees:
            out.append(f"| Eq. {entry.equation} ({entry.title}) | all terms | agrees | agrees |")
        for d in entry.differences:
            printed = _latex(sp.sympify(d["published"]))
            derived = _latex(sp.sympify(d["derived"]))
            out.append(f"| Eq. {entry.equation} | `{d['term']}` | ${printed}$ | ${derived}$ |")
    return ["\n".join(out)]


def derivation_markdown() -> str:
    model = derived_model()
    fs = first_subsystem(model, paper_simplification=False)
    A, B, B_tau = _linearisation()
    parts = [
        "# The derivation", "",
        "Written by `balance report` from `sympy.latex`; do not edit. The source is derive/.", "",
        "## Frame and coordinates", "", FRAME, "", GEOMETRY, "",
        "## Energies and the Euler-Lagrange equations", "",
        "$q = (\\theta, y)$; $\\frac{d}{dt}\\frac{\\partial T}{\\partial \\dot q} - "
        "\\frac{\\partial T}{\\partial q} + \\frac{\\partial V}{\\partial q} = Q_q$ with "
        "$Q_\\theta = \\tau$, $Q_y = u_c - b\\dot y$.", "",
        _eq("T", model.kinetic), _eq("V", model.potential),
        "In the form $M(q)\\,\\ddot q = f(q, \\dot q, u_c)$:", "",
        _eq("M(q)", model.mass), _eq("f", model.forcing), "",
        "## The linearisation", "",
        "About $\\theta = \\dot\\theta = \\dot y = 0$, $y = y_{eq}$, state "
        "$x = (\\theta, \\dot\\theta, y, \\dot y)$, inputs $u_c$ and $\\tau$:", "",
        _eq("y_{eq}", equilibrium(model)), _eq("A", A), _eq("B", B), _eq("B_\\tau", B_tau), "",
        "## Eq. 10-12: the backstepping transformation", "",
        "$\\ddot\\theta = c\\,\\theta + \\alpha (y - y_{eq}) + \\beta\\ddot y$ about $y_{eq}$, "
        "$v = \\alpha (y - y_{eq})$, $X_1 = \\theta - \\lambda v$ with $\\lambda$ removing "
        "$\\ddot v$, so that $\\ddot X_1 = -a X_1 + b v$ (Eq. 12):", "",
        _eq("c", fs.c), _eq("\\alpha", fs.alpha), _eq("\\beta", fs.beta), _eq("\\lambda", fs.lam),
        _eq("a", fs.a), _eq("b", fs.b),
        "As printed (Eq. 11):", "", _eq("\\lambda", pub.eq11_lambda), _eq("a", pub.eq11_a),
        _eq("b", pub.eq11_b), "",
        "## The gains in closed form", "", *_gains(), "",
        "## The MRAC", "", *_mrac(), "",
        "## The ankle loop (ankle-assist)", "", *_ankle(), "",
        "## The audit, side by side", "",
        "Each printed equation against the derived term, in the paper's convention "
        "(`balance audit`):", "", *_audit(), "",
    ]
    return "\n".join(parts)
