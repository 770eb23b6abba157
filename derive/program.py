"""The whole design as one straight-line symbolic program.

Each line of a design program is `name = expression` in the robot symbols, the design
symbols and the names defined before it. codegen/programs.py prints the programs (and the
simulator's plants, `plant_expressions`) into generated/program/ and loads them; the
symbolic work runs only in generate, check and the tests that check it. A program is
called with keyword arguments (INPUT_NAMES).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache

from derive.designs.spec import DesignSpec
from derive.params import ROBOT_KEYS

MODELS = ("paper", "derived")  # the plants derived here: Eq. 9 as printed, and Euler-Lagrange
INPUT_NAMES = (*ROBOT_KEYS, "mu1", "mu2", "s_o", "T_s", "q11", "q12", "q22", "omega_m",
               "zeta_m", "mu_a1", "mu_a2", "s_a", "p_b", "w_foot", "cop_margin", "r_imu")


Line = tuple[str, str, object]  # (group, name in the program, sympy expression)


def lines(design: DesignSpec) -> list[Line]:
    """The program of one design, as its spec (derive/designs/) says: the model and its
    simplification, the first subsystem's pole placement and the reference model; then its
    loop kind's lines (derive/designs/loops/), the full model's linearisation among them."""
    import sympy as sp

    from derive import mrac, observer
    from derive.backstepping import first_subsystem
    from derive.lagrange import derived_model
    from derive.published import published_model

    mech = published_model() if design.model == "paper" else derived_model()
    fs = first_subsystem(mech, paper_simplification=design.paper_simplification)
    a, b12, lam, omega = observer.a, observer.b, observer.lam, observer.omega
    lines: list[Line] = [("first_subsystem", name, expr) for name, expr in (
        ("y_eq", fs.y_eq), ("delta", fs.delta), ("alpha", fs.alpha), ("beta", fs.beta),
        ("c", fs.c), ("lam", fs.lam), ("a", fs.a), ("b12", fs.b))]
    rename = {a: sp.Symbol("a"), b12: sp.Symbol("b12"), lam: sp.Symbol("lam"),
              omega: sp.Symbol("omega")}

    def add(group: str, name: str, expr: object) -> None:
        lines.append((group, name, sp.sympify(expr).subs(rename, simultaneous=True)))

    add("first_subsystem", "omega", sp.sqrt(-a))
    pole_placement(lambda n, e: add("tilt_loop", n, e), "", {})
    _, loop = observer.algebraic_loop()
    k1, k2, ke = observer.k1, observer.k2, observer.K_e
    add("tilt_loop", "loop_c", loop)
    discrete = {k1: sp.Symbol("k1_d"), k2: sp.Symbol("k2_d"), ke: sp.Symbol("K_e_d")}
    add("tilt_loop", "loop_d", loop.subs(discrete, simultaneous=True))
    add("tilt_loop", "eta_start_d", observer.observer_start().subs(discrete, simultaneous=True))
    A_m, B_m = ((mrac.A_m_paper, mrac.B_m_paper) if design.reference_model == "paper"
                else (mrac.A_m_own, mrac.B_m_own))
    K_x, K_r = mrac.matching_gains(A_m, B_m)
    P = mrac.lyapunov(A_m)
    for name, expr in (("Kx1", K_x[0]), ("Kx2", K_x[1]), ("Kr", K_r), ("P11", P[0, 0]),
                       ("P12", P[0, 1]), ("P22", P[1, 1]), ("Am10", A_m[1, 0]),
                       ("Am11", A_m[1, 1]), ("Bm1", B_m[1])):
        add("mrac", name, expr)
    return lines + design.loop.lines(mech, fs.y_eq)


def pole_placement(add: Callable[[str, object], None], suffix: str,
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
    names = {sp.Symbol(n): sp.Symbol(n + suffix) for n in ZOH_NAMES}
    K_d, K_e_d = _discrete_gains_of_names()
    put("k1_d", K_d[0].subs(names, simultaneous=True))
    put("k2_d", K_d[1].subs(names, simultaneous=True))
    put("K_e_d", K_e_d.subs(names, simultaneous=True))
    P_aa, P_ab, P_ba, P_bb, G_a, G_b, Ked = (sp.Symbol(n + suffix) for n in (*ZOH_NAMES, "K_e_d"))
    add("obs_x2" + suffix, P_bb - Ked * P_ab)   # coefficients of observer.observer_update
    add("obs_x1" + suffix, P_ba - Ked * P_aa)
    add("obs_v" + suffix, G_b - Ked * G_a)


ZOH_NAMES = ("Phi_aa", "Phi_ab", "Phi_ba", "Phi_bb", "Gamma_a", "Gamma_b")


@cache
def _discrete_gains_of_names() -> tuple[object, object]:
    """The direct discrete gains written in the names of the zero-order hold's entries,
    which the program has already computed: far smaller than in omega and T_s."""
    import sympy as sp

    from derive import observer

    P_aa, P_ab, P_ba, P_bb, G_a, G_b = (sp.Symbol(n) for n in ZOH_NAMES)
    K_d, K_e_d = observer.discrete_gains(sp.ImmutableMatrix([[P_aa, P_ab], [P_ba, P_bb]]),
                                         sp.ImmutableMatrix([G_a, G_b]))
    return sp.ImmutableMatrix([sp.factor(k) for k in K_d]), K_e_d


def linearisation(mech: object, y_eq: object, with_tau: bool) -> list[Line]:
    """A (4x4), B (u_c) and, with the ankle, B_tau of the full model about its equilibrium."""
    import sympy as sp

    from derive.lagrange import linearised

    det_M, A, B, B_tau = linearised(mech, y_eq, sp.Symbol("det_M"))
    lines: list[Line] = [("linearisation", "det_M", det_M)]
    for i in range(4):
        lines += [("linearisation", f"A{i}{j}", A[i, j]) for j in range(4)]
        lines.append(("linearisation", f"B{i}", B[i]))
        if with_tau:
            lines.append(("linearisation", f"Bt{i}", B_tau[i]))
    return lines


RESULT_NAMES = {"b12": "b"}  # b is the friction in the program; its group names Eq. 11's b


def result_key(design: DesignSpec, group: str, name: str) -> str:
    """A program name as its group returns it: the loop kind's own group drops its suffix
    (the ankle loop's k1_a is ankle_loop['k1'])."""
    loop = design.loop
    if group == loop.group and loop.suffix and name.endswith(loop.suffix):
        return name[: -len(loop.suffix)]
    return RESULT_NAMES.get(name, name)


ROBOT_INPUTS = ROBOT_KEYS  # the plants' robot[] in their C
DYNAMICS_INPUTS = ("theta", "theta_dot", "y", "y_dot", "u_c", "tau")
ENERGY_INPUTS = ("theta", "theta_dot", "y", "y_dot")


def plant_expressions(model: str) -> tuple[dict[str, object], dict[str, object]]:
    """The plant of the simulator, symbolically: M(q) q_dd = f as (M11, M12, M21, M22, f1,
    f2) in the state and inputs, and the energies (T, V). Both plants take the ankle torque
    tau: the derived model as a generalised force on theta, Eq. 9 (which has none) as tau/J
    added to its theta row."""
    import sympy as sp

    from derive.lagrange import derived_model
    from derive.published import delta, eq9_model
    from derive.symbols import tau

    mech = eq9_model() if model == "paper" else derived_model(ankle=True)
    f1 = mech.forcing[0] + (tau / delta if model == "paper" else 0)
    dynamics = {"M11": mech.mass[0, 0], "M12": mech.mass[0, 1], "M21": mech.mass[1, 0],
                "M22": mech.mass[1, 1], "f1": f1, "f2": mech.forcing[1]}
    energy = {"T": mech.kinetic if mech.kinetic is not None else sp.Integer(0),
              "V": mech.potential if mech.potential is not None else sp.Integer(0)}
    return dynamics, energy
