"""The library's derived closed forms equal the paper's printed expressions.

Eqs. (50), (51), (70), (72), (75), (81), (83), (85), (87): each difference must
simplify to zero.  The paper's expressions are typed in here from the text; they
share no code with the derivation.
"""

import pytest
import sympy as sp

from ukdyn.robots import unicycle_tracking


@pytest.fixture(scope="module")
def tr():
    return unicycle_tracking()


@pytest.fixture(scope="module")
def sym(tr):
    s = tr.system
    x, y, th = s.coords.q
    xd, yd, thd = s.coords.qd
    xdd, ydd, thdd = s.coords.qdd
    p = {k.name: k for k in s.parameters}
    t = s.coords.t
    xi_dd = sp.Derivative(sp.Function("xi")(t), (t, 2))
    phi_dd = sp.Derivative(sp.Function("phi")(t), (t, 2))
    return dict(x=x, y=y, th=th, xd=xd, yd=yd, thd=thd, xdd=xdd, ydd=ydd, thdd=thdd, t=t,
                xi_dd=xi_dd, phi_dd=phi_dd, **p)


def is_zero(expr) -> bool:
    return sp.simplify(sp.trigsimp(sp.expand(expr))) == 0


def assert_matrix_equal(a, b):
    a, b = sp.Matrix(a), sp.Matrix(b)
    assert a.shape == b.shape
    for i, (u, v) in enumerate(zip(a, b)):
        assert is_zero(u - v), f"entry {i}: {sp.simplify(u - v)}"


def test_eq50_rolling_constraint_matrices(tr, sym):
    form = tr.system.index_one
    s, c = sp.sin(sym["th"]), sp.cos(sym["th"])
    assert_matrix_equal(form.A, [[-s, c, 0]])
    assert_matrix_equal(form.b, [c * sym["thd"] * sym["xd"] + s * sym["thd"] * sym["yd"]])


def test_eq51_rolling_force(tr, sym):
    s, c = sp.sin(sym["th"]), sp.cos(sym["th"])
    m, thd, xd, yd = sym["m"], sym["thd"], sym["xd"], sym["yd"]
    w = c * xd + s * yd
    assert_matrix_equal(tr.law.physical_constraint_force, [-m * s * thd * w, m * c * thd * w, 0])


def test_eq72_null_space(tr, sym):
    assert_matrix_equal(tr.law.kernel, [-sp.tan(sym["th"]), 1, 0])


def _Qb(sym):
    s, c = sp.sin(sym["th"]), sp.cos(sym["th"])
    m, sg, thd, xd, yd = sym["m"], sym["sigma"], sym["thd"], sym["xd"], sym["yd"]
    w = c * xd + s * yd
    return sp.Matrix([-sg * xd - m * s * thd * w, -sg * yd + m * c * thd * w, 0])  # Eq. (69)


def test_eq69_total_force(tr, sym):
    assert_matrix_equal(tr.law.total_force, _Qb(sym))


def test_eq75_underactuation_constraint(tr, sym):
    s, c, tn = sp.sin(sym["th"]), sp.cos(sym["th"]), sp.tan(sym["th"])
    m, sg, thd, xd, yd = sym["m"], sym["sigma"], sym["thd"], sym["xd"], sym["yd"]
    h = (-tn * m * sym["xdd"] + m * sym["ydd"] + m * thd * (-tn * s - c) * (xd * c + yd * s)
         - tn * sg * xd + sg * yd)
    assert_matrix_equal(tr.law.underactuation.exprs, [h])


def test_eq70_ratio_form(tr, sym):
    s, c = sp.sin(sym["th"]), sp.cos(sym["th"])
    m, sg, R, thd, xd, yd = sym["m"], sym["sigma"], sym["R"], sym["thd"], sym["xd"], sym["yd"]
    w = c * xd + s * yd
    h70 = (R / c * m * sym["xdd"] - R / s * m * sym["ydd"] - R / c * (-sg * xd - m * s * thd * w)
           + R / s * (-sg * yd + m * c * thd * w))
    assert_matrix_equal(tr.ratio_form, [h70])
    # Eq. (70) and Eq. (75) describe the same constraint: proportional by -R/(m... ) factor
    ratio = sp.simplify(tr.ratio_form[0] / tr.law.underactuation.exprs[0])
    assert not (ratio.free_symbols & {sym["xdd"], sym["ydd"], sym["xd"], sym["yd"], sym["thd"]})


def test_eq79_eq80_tracking_constraints(tr, sym):
    f = tr.law.index_one
    tn = sp.tan(sym["th"])
    m = sym["m"]
    # Eq. (79) scaled: the library uses the null-space row of Eq. (75), the paper the ratio row of Eq. (70)
    assert_matrix_equal(f.A, [[-m * tn, m, 0], [1, 0, 0], [0, 0, 1]])
    assert_matrix_equal(f.b[1:, :], [sym["xi_dd"], sym["phi_dd"]])
    Qb = _Qb(sym)
    assert is_zero(f.b[0] - (-tn * Qb[0] + Qb[1]))


def _a1(sym):
    s, c = sp.sin(sym["th"]), sp.cos(sym["th"])
    m, sg, thd, xd, yd = sym["m"], sym["sigma"], sym["thd"], sym["xd"], sym["yd"]
    return sg * xd + m * s * thd * (c * xd + s * yd) + m * sym["xi_dd"]  # Eq. (83)


def test_eq81_eq83_control_force(tr, sym):
    a1, a2 = _a1(sym), sym["I_zz"] * sym["phi_dd"]
    Qt = tr.law.control_force
    assert_matrix_equal(Qt, [a1, sp.tan(sym["th"]) * a1, a2])
    assert is_zero(Qt[0] - a1) and is_zero(Qt[2] - a2)


def test_eq85_eq87_inputs(tr, sym):
    a1, a2 = _a1(sym), sym["I_zz"] * sym["phi_dd"]
    R, L, c = sym["R"], sym["L"], sp.cos(sym["th"])
    assert_matrix_equal(tr.v_inputs, [R / c * a1, R / L * a2])  # Eq. (85)/(86)
    assert_matrix_equal(tr.law.inputs, [R / (2 * c) * a1 + R / (2 * L) * a2,
                                        R / (2 * c) * a1 - R / (2 * L) * a2])  # Eq. (87)/(88)


def test_eq64_transformed_input_matrix(tr, sym):
    R, L, th = sym["R"], sym["L"], sym["th"]
    assert_matrix_equal(tr.B_v, [[sp.cos(th) / R, 0], [sp.sin(th) / R, 0], [0, L / R]])


def test_closed_forms_listing_and_cli(capsys):
    from ukdyn.cli import main

    assert main(["closed-forms", "--latex"]) == 0
    out = capsys.readouterr().out
    for label in ("Q_r (51)", "N_u (72)", "A_t (79)", "Q_t (81)", "a_1t, a_2t (83)", "u_t (87)", "v_t (85)"):
        assert label in out
    assert "\\tan" in out
