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
INPUT_NAMES = ("L", "m", "M", "y_m", "b", "g", "I_c", "h", "mu1", "mu2", "s_o", "T_s",
               "q11", "q12", "q22")


def derivation_hash() -> str:
    """sha256 over derive/*.py: names the derivation in caches and generated banners."""
    digest = hashlib.sha256()
    for path in sorted(DERIVE_DIR.glob("*.py")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _lines(model: str) -> list[tuple[str, object]]:
    import sympy as sp

    from derive import mrac, observer
    from derive.backstepping import first_subsystem
    from derive.lagrange import derived_model, state_space
    from derive.published import published_model
    from derive.symbols import theta, theta_d, u_c, y, y_d

    mech = published_model() if model == "paper" else derived_model()
    fs = first_subsystem(mech, paper_simplification=(model == "paper"))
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
    K, K_e = observer.continuous_gains()
    add("k1", K[0])
    add("k2", K[1])
    add("K_e", K_e)
    Phi, Gamma = observer.discretisation()
    for (i, j), name in {(0, 0): "Phi_aa", (0, 1): "Phi_ab", (1, 0): "Phi_ba",
                         (1, 1): "Phi_bb"}.items():
        add(name, Phi[i, j])
    add("Gamma_a", Gamma[0])
    add("Gamma_b", Gamma[1])
    K_d, K_e_d = observer.discrete_gains(Phi, Gamma)
    add("k1_d", K_d[0])
    add("k2_d", K_d[1])
    add("K_e_d", K_e_d)
    _, loop = observer.algebraic_loop()
    k1, k2, ke = observer.k1, observer.k2, observer.K_e
    add("loop_c", loop)
    loop_d = loop.subs({k1: sp.Symbol("k1_d"), k2: sp.Symbol("k2_d"), ke: sp.Symbol("K_e_d")},
                       simultaneous=True)
    add("loop_d", loop_d)
    Ked = sp.Symbol("K_e_d")
    P_aa, P_ab, P_ba, P_bb, G_a, G_b = sp.symbols("Phi_aa Phi_ab Phi_ba Phi_bb Gamma_a Gamma_b")
    add("obs_x2", P_bb - Ked * P_ab)   # coefficients of observer.observer_update
    add("obs_x1", P_ba - Ked * P_aa)
    add("obs_v", G_b - Ked * G_a)
    K_x, K_r = mrac.matching_gains(mrac.A_m_paper, mrac.B_m_paper)
    add("Kx1", K_x[0])
    add("Kx2", K_x[1])
    add("Kr", K_r)
    P = mrac.lyapunov(mrac.A_m_paper)
    add("P11", P[0, 0])
    add("P12", P[0, 1])
    add("P22", P[1, 1])
    x, f = state_space(mech)
    at_eq = {theta: 0, theta_d: 0, y_d: 0, u_c: 0, y: fs.y_eq}
    A_lin = f.jacobian(x).subs(at_eq)
    B_lin = f.diff(u_c).subs(at_eq)
    for i in range(4):
        for j in range(4):
            add(f"A{i}{j}", sp.simplify(A_lin[i, j]))
        add(f"B{i}", sp.simplify(B_lin[i]))
    return lines


PLANT_INPUTS = ("L", "m", "M", "y_m", "b", "g", "I_c", "h",
                "theta", "theta_dot", "y", "y_dot", "u_c")


def _plant_source(model: str) -> str:
    """Mass matrix, forcing and (derived model) energies as numpy code, for the simulator."""
    import sympy as sp
    from sympy.printing.numpy import NumPyPrinter

    from derive.lagrange import derived_model
    from derive.published import eq9_model

    mech = eq9_model() if model == "paper" else derived_model()
    printer = NumPyPrinter({"fully_qualified_modules": True})
    entries = {"M11": mech.mass[0, 0], "M12": mech.mass[0, 1], "M21": mech.mass[1, 0],
               "M22": mech.mass[1, 1], "f1": mech.forcing[0], "f2": mech.forcing[1],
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


def _python_source(model: str) -> str:
    import sympy as sp

    body = [f"def evaluate_{model}({', '.join(INPUT_NAMES)}):"]
    names = []
    for name, expr in _lines(model):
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


def evaluator(model: str) -> Callable[..., dict[str, float]]:
    if model not in MODELS:
        raise ValueError(f"unknown model {model!r}; expected one of {MODELS}")
    namespace: dict[str, object] = {}
    source = _cached(f"program-{model}", lambda: "import math\n\n\n" + _python_source(model))
    exec(compile(source, f"<design program {model}>", "exec"), namespace)
    return namespace[f"evaluate_{model}"]  # type: ignore[return-value]
