"""The whole design as one straight-line symbolic program, derived once and cached.

Each line of the program is `name = expression` in the robot symbols, the design
symbols and the names defined before it. The program is printed to Python source
and cached, keyed by the hash of derive/'s sources, so `balance design` evaluates
numbers without redoing (or even importing) the symbolic work.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

DERIVE_DIR = Path(__file__).parent
MODELS = ("paper", "derived")
DESIGNS = ("paper", "corrected", "ankle-assist")
INPUT_NAMES = ("L", "m", "M", "y_m", "b", "g", "I_c", "h", "mu1", "mu2", "s_o", "T_s",
               "q11", "q12", "q22", "omega_m", "zeta_m", "mu_a1", "mu_a2", "s_a", "p_b", "w_foot",
               "cop_margin")


def derivation_hash() -> str:
    """sha256 over derive/*.py: names the derivation in caches and generated banners."""
    digest = hashlib.sha256()
    for path in sorted(DERIVE_DIR.glob("*.py")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _lines(design: str) -> list[tuple[str, object]]:
    """The program of one design: paper (published model, Eq. 18 as printed), corrected
    (the same method on the derived model) or ankle-assist (derived model with tau)."""
    import sympy as sp

    from derive import mrac, observer
    from derive.backstepping import first_subsystem
    from derive.lagrange import derived_model
    from derive.published import published_model

    mech = published_model() if design == "paper" else derived_model()
    fs = first_subsystem(mech, paper_simplification=(design == "paper"))
    a, b12, lam, omega = observer.a, observer.b, observer.lam, observer.omega
    lines: list[tuple[str, object]] = [
        ("y_eq", fs.y_eq), ("delta", fs.delta), ("alpha", fs.alpha), ("beta", fs.beta),
        ("c", fs.c), ("lam", fs.lam), ("a", fs.a), ("b12", fs.b),
    ]
    rename = {a: sp.Symbol("a"), b12: sp.Symbol("b12"), lam: sp.Symbol("lam"),
              omega: sp.Symbol("omega")}

    def add(name: str, expr: object) -> None:
        lines.append((name, sp.sympify(expr).subs(rename, simultaneous=True)))

    add("omega", sp.sqrt(-a))
    _pole_placement(add, "", {})
    _, loop = observer.algebraic_loop()
    k1, k2, ke = observer.k1, observer.k2, observer.K_e
    add("loop_c", loop)
    discrete = {k1: sp.Symbol("k1_d"), k2: sp.Symbol("k2_d"), ke: sp.Symbol("K_e_d")}
    add("loop_d", loop.subs(discrete, simultaneous=True))
    add("eta_start_d", observer.observer_start().subs(discrete, simultaneous=True))
    A_m, B_m = ((mrac.A_m_paper, mrac.B_m_paper) if design == "paper"
                else (mrac.A_m_own, mrac.B_m_own))
    K_x, K_r = mrac.matching_gains(A_m, B_m)
    P = mrac.lyapunov(A_m)
    for name, expr in (("Kx1", K_x[0]), ("Kx2", K_x[1]), ("Kr", K_r), ("P11", P[0, 0]),
                       ("P12", P[0, 1]), ("P22", P[1, 1]), ("Am10", A_m[1, 0]),
                       ("Am11", A_m[1, 1]), ("Bm1", B_m[1])):
        add(name, expr)
    if design == "ankle-assist":
        lines += _ankle_lines()
    else:
        lines += _linearisation(mech, fs.y_eq, with_tau=False)
    return lines


def _pole_placement(add: Callable[[str, object], None], suffix: str,
                    subs: dict) -> None:
    """Continuous gains, ZOH of Eq. 12, direct discrete gains, the observer coefficients;
    names carry `suffix` and `subs` maps Eq. 12's symbols onto another loop's."""
    import sympy as sp

    from derive import observer

    def put(name: str, expr: object) -> None:
        add(name + suffix, sp.sympify(expr).subs(subs, simultaneous=True))

    K, K_e = observer.continuous_gains()
    put("k1", K[0])
    put("k2", K[1])
    put("K_e", K_e)
    Phi, Gamma = observer.discretisation()
    for (i, j), name in {(0, 0): "Phi_aa", (0, 1): "Phi_ab", (1, 0): "Phi_ba",
                         (1, 1): "Phi_bb"}.items():
        put(name, Phi[i, j])
    put("Gamma_a", Gamma[0])
    put("Gamma_b", Gamma[1])
    K_d, K_e_d = observer.discrete_gains(Phi, Gamma)
    put("k1_d", K_d[0])
    put("k2_d", K_d[1])
    put("K_e_d", K_e_d)
    P_aa, P_ab, P_ba, P_bb, G_a, G_b, Ked = (sp.Symbol(n + suffix) for n in (
        "Phi_aa", "Phi_ab", "Phi_ba", "Phi_bb", "Gamma_a", "Gamma_b", "K_e_d"))
    add("obs_x2" + suffix, P_bb - Ked * P_ab)   # coefficients of observer.observer_update
    add("obs_x1" + suffix, P_ba - Ked * P_aa)
    add("obs_v" + suffix, G_b - Ked * G_a)


def _ankle_lines() -> list[tuple[str, object]]:
    import sympy as sp

    from derive import ankle, observer
    from derive.lagrange import derived_model
    from derive.symbols import mu1, mu2, s_o

    mech = derived_model(ankle=True)
    s = ankle.ankle_subsystem(mech)
    lines: list[tuple[str, object]] = [
        ("c_a", s.c), ("alpha_a", s.alpha), ("beta_a", s.beta), ("b_tau", s.b_tau), ("J0", s.J0),
        ("omega_a", sp.sqrt(sp.Symbol("c_a"))), ("tau_max", ankle.torque_limit()),
    ]
    subs = {observer.omega: sp.Symbol("omega_a"), observer.b: sp.Symbol("b_tau"),
            mu1: ankle.mu_a1, mu2: ankle.mu_a2, s_o: ankle.s_a,
            observer.a: -sp.Symbol("c_a")}
    _pole_placement(lambda n, e: lines.append((n, e)), "_a", subs)
    start = observer.observer_start().subs(
        {observer.lam: 0, observer.k1: sp.Symbol("k1_d_a"), observer.K_e: sp.Symbol("K_e_d_a")},
        simultaneous=True)
    lines.append(("eta_start_d_a", start))  # no algebraic loop in the ankle loop: lam = 0
    k_b = ankle.balance_gain(ankle.AnkleSubsystem(*(sp.Symbol(n) for n in (
        "c_a", "alpha_a", "beta_a", "b_tau", "y_eq", "J0"))), sp.Symbol("k1_a"))
    lines.append(("k_b", k_b))
    lines += _linearisation(mech, s.y_eq, with_tau=True)
    return lines


def _linearisation(mech: object, y_eq: object, with_tau: bool) -> list[tuple[str, object]]:
    """A (4x4), B (u_c) and, with the ankle, B_tau of the full model about its equilibrium."""
    import sympy as sp

    from derive.lagrange import state_space
    from derive.symbols import tau, theta, theta_d, u_c, y, y_d

    x, f = state_space(mech)
    at_eq = {theta: 0, theta_d: 0, y_d: 0, u_c: 0, tau: 0, y: y_eq}
    A_lin = f.jacobian(x).subs(at_eq)
    B_lin = f.diff(u_c).subs(at_eq)
    lines: list[tuple[str, object]] = []
    for i in range(4):
        for j in range(4):
            lines.append((f"A{i}{j}", sp.simplify(A_lin[i, j])))
        lines.append((f"B{i}", sp.simplify(B_lin[i])))
        if with_tau:
            lines.append((f"Bt{i}", sp.simplify(f.diff(tau).subs(at_eq)[i])))
    return lines


PLANT_INPUTS = ("L", "m", "M", "y_m", "b", "g", "I_c", "h",
                "theta", "theta_dot", "y", "y_dot", "u_c", "tau")


def _plant_source(model: str) -> str:
    """Mass matrix, forcing and (derived model) energies as numpy code, for the simulator.

    Both plants take the ankle torque tau: the derived model as a generalised force on
    theta, Eq. 9 (which has none) as tau/J added to its theta row."""
    import sympy as sp
    from sympy.printing.numpy import NumPyPrinter

    from derive.lagrange import derived_model
    from derive.published import delta, eq9_model
    from derive.symbols import tau

    mech = eq9_model() if model == "paper" else derived_model(ankle=True)
    f1 = mech.forcing[0] + (tau / delta if model == "paper" else 0)
    printer = NumPyPrinter({"fully_qualified_modules": True})
    entries = {"M11": mech.mass[0, 0], "M12": mech.mass[0, 1], "M21": mech.mass[1, 0],
               "M22": mech.mass[1, 1], "f1": f1, "f2": mech.forcing[1],
               "T": mech.kinetic if mech.kinetic is not None else sp.Integer(0),
               "V": mech.potential if mech.potential is not None else sp.Integer(0)}
    zero = "0.0 * theta"
    lines = [f"def plant_{model}({', '.join(PLANT_INPUTS)}):"]
    for name, expr in entries.items():
        code = printer.doprint(sp.sympify(expr))
        lines.append(f"    {name} = {code} + {zero}")
    lines.append("    return " + ", ".join(entries))
    return "import numpy\n\n\n" + "\n".join(lines) + "\n"


def plant(model: str) -> Callable[..., tuple]:
    """(M11, M12, M21, M22, f1, f2, T, V) of a plant: 'paper' is Eq. 9, 'derived' Euler-Lagrange."""
    if model not in MODELS:
        raise ValueError(f"unknown plant {model!r}; expected one of {MODELS}")
    namespace: dict[str, object] = {}
    source = _cached(f"plant-{model}", lambda: _plant_source(model))
    exec(compile(source, f"<plant {model}>", "exec"), namespace)
    return namespace[f"plant_{model}"]  # type: ignore[return-value]


def _python_source(design: str) -> str:
    import sympy as sp

    body = [f"def evaluate_{_identifier(design)}({', '.join(INPUT_NAMES)}):"]
    names = []
    for name, expr in _lines(design):
        body.append(f"    {name} = {sp.pycode(expr, fully_qualified_modules=True)}")
        names.append(name)
    body.append("    return {" + ", ".join(f"'{n}': {n}" for n in names) + "}")
    return "\n".join(body) + "\n"


def cache_dir() -> Path:
    base = os.environ.get("BALANCE_CACHE") or os.environ.get("XDG_CACHE_HOME")
    root = Path(base) if base else Path.home() / ".cache"
    return root / "uxa90-balance"


def _cached(name: str, build: Callable[[], str]) -> str:
    path = cache_dir() / f"{name}-{derivation_hash()[:16]}.py"
    if path.exists():
        return path.read_text()
    source = build()
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile("w", dir=path.parent, delete=False, suffix=".tmp") as tmp:
        tmp.write(source)
    os.replace(tmp.name, path)
    return source


def evaluator(design: str) -> Callable[..., dict[str, float]]:
    if design not in DESIGNS:
        raise ValueError(f"unknown design {design!r}; expected one of {DESIGNS}")
    namespace: dict[str, object] = {}
    source = _cached(f"program-{design}", lambda: "import math\n\n\n" + _python_source(design))
    exec(compile(source, f"<design program {design}>", "exec"), namespace)
    return namespace[f"evaluate_{_identifier(design)}"]  # type: ignore[return-value]


def _identifier(design: str) -> str:
    return design.replace("-", "_")
