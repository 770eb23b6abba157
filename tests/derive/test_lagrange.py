import sympy as sp
from sympy.physics.mechanics import LagrangesMethod, dynamicsymbols

from derive.lagrange import derived_model, energies
from derive.symbols import I_c, L, M, b, g, h, m, t, tau, theta_f, to_plain, u_c, y_f, y_m


def test_mass_matrix_matches_sympy_mechanics():
    """An independent route through sympy.physics.mechanics gives the same equations."""
    q1, q2 = dynamicsymbols("q1 q2")
    kinetic, potential = energies()
    swap = {theta_f: q1, y_f: q2}
    lagrangian = (kinetic - potential).subs(swap)
    lm = LagrangesMethod(lagrangian, [q1, q2],
                         forcelist=None)
    lm.form_lagranges_equations()
    back = {q1: theta_f, q2: y_f}
    mass = lm.mass_matrix.subs(back)
    forcing = lm.forcing.subs(back) + sp.Matrix([0, u_c - b * y_f.diff(t)])
    model = derived_model()
    assert sp.simplify(to_plain(mass) - model.mass) == sp.zeros(2, 2)
    assert sp.simplify(to_plain(forcing) - model.forcing) == sp.zeros(2, 1)


def test_mass_matrix_is_symmetric_positive_definite():
    mass = derived_model().mass
    assert sp.simplify(mass - mass.T) == sp.zeros(2, 2)
    values = {L: 0.42, m: 4.1, M: 2.0, y_m: 0.049, I_c: 0.01, h: 0.05, g: 9.81,
              sp.Symbol("y", real=True): 0.1}
    numeric = sp.Matrix(mass.subs(values)).evalf()
    assert numeric.det() > 0 and numeric[0, 0] > 0


def test_cart_force_is_the_y_generalised_force():
    forcing = derived_model().forcing
    assert forcing[0].diff(u_c) == 0
    assert forcing[1].diff(u_c) == 1


def test_ankle_torque_is_the_theta_generalised_force():
    """The ankle variant adds tau to the theta row only and equals the point-foot model at 0."""
    plain, ankle = derived_model(), derived_model(ankle=True)
    assert ankle.mass == plain.mass
    assert sp.simplify(ankle.forcing - plain.forcing - sp.Matrix([tau, 0])) == sp.zeros(2, 1)
