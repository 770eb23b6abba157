import pytest
import sympy as sp

from derive.audit import audit, monomials
from derive.backstepping import equilibrium, first_subsystem
from derive.lagrange import derived_model
from derive.published import eq11_a, eq11_b, eq11_lambda, published_model
from derive.symbols import M, m, theta, y, y_dd, y_m


def test_published_model_agrees_with_its_own_printed_steps():
    """The audit run on the paper's Eq. 3 + Eq. 8 reproduces Eq. 1-11 as printed: it can agree."""
    entries = audit(published_model())
    assert [e.equation for e in entries if not e.agrees] == []


@pytest.mark.slow
def test_derived_model_differs_where_the_paper_signs_disagree():
    by_eq = {e.equation: e for e in audit(derived_model())}
    assert by_eq["7"].agrees
    terms_1 = {d["term"] for d in by_eq["1"].differences}
    # In the paper's convention the static terms agree; the cart's reaction on the rail
    # (-M (L+h) y_ddot) has the opposite sign, and the Coriolis term is missing.
    assert {"y_ddot", "theta_dot*y*y_dot"} <= terms_1
    assert not {"cos(theta)", "cos(theta)*y"} & terms_1
    terms_8 = {d["term"] for d in by_eq["8"].differences}
    assert {"theta_ddot", "sin(theta)"} <= terms_8
    assert {d["term"] for d in by_eq["11"].differences} >= {"b", "lambda"}


def test_each_reported_difference_is_numerically_real():
    values = {sp.Symbol("L", positive=True): 0.42, sp.Symbol("m", positive=True): 4.1,
              sp.Symbol("M", positive=True): 2.0, sp.Symbol("y_m", positive=True): 0.049,
              sp.Symbol("g", positive=True): 9.81, sp.Symbol("b", positive=True): 4.0,
              sp.Symbol("I_c", nonnegative=True): 0.0, sp.Symbol("h", nonnegative=True): 0.0}
    for entry in audit(derived_model()):
        for d in entry.differences:
            if not d["persists_with_I_c_h_zero"]:
                continue
            pub = sp.sympify(d["published"], locals={str(k): k for k in values}).subs(values)
            der = sp.sympify(d["derived"], locals={str(k): k for k in values}).subs(values)
            assert abs(float(pub) - float(der)) > 1e-9, (entry.equation, d["term"])


def test_paper_transformation_reproduces_eq11():
    fs = first_subsystem(published_model(), paper_simplification=True)
    assert sp.simplify(fs.a - eq11_a) == 0
    assert sp.simplify(fs.b - eq11_b) == 0
    assert sp.simplify(fs.lam - eq11_lambda) == 0


def test_equilibrium_is_eq7_for_both_models():
    for model in (published_model(), derived_model()):
        assert sp.simplify(equilibrium(model) - m * y_m / M) == 0


def test_monomials_split_terms():
    terms = monomials(3 * theta + 2 * y * sp.cos(theta) + y_dd)
    assert terms == {"theta": 3, "cos(theta)*y": 2, "y_ddot": 1}
