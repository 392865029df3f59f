"""Feedback linearization, section 3 of Lee, Kim & Sastry (2009) (SPEC section 3).

The decoupling matrix D and drift b of [x^(4), y^(4), z^(4)] = b + D [u1'', u2, u3] are derived
here with sympy from the design model (14)-(18) and compared with the compiled terms; the printed
law (23)-(24) is shown to differ (the errata are real); and the closed loop is shown to follow the
LQR error polynomial.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
import sympy as sp
from scipy.linalg import expm

import quadctl
from quadctl.control.feedback_linearization import (
    FL_INTERNALS,
    fl_step,
    fl_terms,
    fl_terms_literal,
    model_derivatives,
    solve3,
)
from quadctl.control.lqr import integrator_chain
from quadctl.control.params import FLParams
from quadctl.plant.model import small_angle_accelerations
from quadctl.plant.params import ModelParams

G = 9.81


@functools.cache
def derivation():
    """sympy: differentiate (14)-(16) twice with u1(t), phi(t), theta(t); phi'' = l u2,
    theta'' = l u3 (17)-(18). Returns lambdified (acc, jerk, D, b) and the symbolic D."""
    t = sp.symbols("t")
    l, g = sp.symbols("l g", positive=True)
    u2, u3, ddu1 = sp.symbols("u2 u3 ddu1")
    P, T, dP, dT, U1, dU1 = sp.symbols("phi theta dphi dtheta u1 du1")
    phi, th, u1 = (sp.Function(n)(t) for n in ("phi", "theta", "u1"))
    acc = sp.Matrix([u1 * sp.sin(th), -u1 * sp.sin(phi), u1 * sp.cos(phi) * sp.cos(th) - g])

    def to_symbols(expr):
        expr = expr.subs({sp.Derivative(u1, (t, 2)): ddu1, sp.Derivative(phi, (t, 2)): l * u2,
                          sp.Derivative(th, (t, 2)): l * u3})
        expr = expr.subs({sp.Derivative(u1, t): dU1, sp.Derivative(phi, t): dP,
                          sp.Derivative(th, t): dT})
        return expr.subs({u1: U1, phi: P, th: T})

    jerk = acc.diff(t).applyfunc(to_symbols)
    snap = acc.diff(t, 2).applyfunc(to_symbols)
    w = sp.Matrix([ddu1, u2, u3])
    D = snap.jacobian(w)
    b = sp.expand(snap - D * w)
    assert all(sp.diff(b, s) == sp.zeros(3, 1) for s in (ddu1, u2, u3))   # snap is affine in w
    args = (P, T, dP, dT, U1, dU1, l, g)
    acc_s = acc.applyfunc(to_symbols)
    lam = {name: sp.lambdify(args, expr, "numpy")
           for name, expr in (("acc", acc_s), ("jerk", jerk), ("D", D), ("b", b))}
    return lam, D, (P, T, U1, l)


def random_points(n, seed):
    rng = np.random.default_rng(seed)
    pts = np.column_stack([
        rng.uniform(-1.2, 1.2, n),      # phi
        rng.uniform(-1.2, 1.2, n),      # theta
        rng.uniform(-3, 3, n),          # dphi
        rng.uniform(-3, 3, n),          # dtheta
        rng.uniform(0.5, 25, n),        # u1
        rng.uniform(-20, 20, n),        # du1
        rng.uniform(0.2, 2.0, n),       # l
    ])
    return pts


def coded_terms(phi, theta, dphi, dtheta, u1, du1, l, literal=False):
    D = np.empty(9)
    b = np.empty(3)
    if literal:
        fl_terms_literal(phi, theta, dphi, dtheta, u1, du1, D, b)
    else:
        fl_terms(phi, theta, dphi, dtheta, u1, du1, l, D, b)
    return D.reshape(3, 3), b


def test_fl_terms_match_sympy_derivation():
    lam, _, _ = derivation()
    for phi, theta, dphi, dtheta, u1, du1, l in random_points(200, seed=1):
        D, b = coded_terms(phi, theta, dphi, dtheta, u1, du1, l)
        args = (phi, theta, dphi, dtheta, u1, du1, l, G)
        np.testing.assert_allclose(D, np.array(lam["D"](*args), float), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(b, np.array(lam["b"](*args), float).ravel(),
                                   rtol=1e-12, atol=1e-11)


def test_model_derivatives_match_sympy_and_design_model():
    """p'' from (14)-(16) and the jerk (20)-(22) with (22) corrected, against sympy."""
    lam, _, _ = derivation()
    acc = np.empty(3)
    jerk = np.empty(3)
    for phi, theta, dphi, dtheta, u1, du1, l in random_points(200, seed=2):
        g = G
        model_derivatives(phi, theta, dphi, dtheta, u1, du1, g, False, acc, jerk)
        args = (phi, theta, dphi, dtheta, u1, du1, l, g)
        np.testing.assert_allclose(acc, np.array(lam["acc"](*args), float).ravel(),
                                   rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(jerk, np.array(lam["jerk"](*args), float).ravel(),
                                   rtol=1e-12, atol=1e-11)
        x = np.zeros(12)
        x[3:5] = phi, theta
        np.testing.assert_allclose(acc, small_angle_accelerations(x, [u1, 0, 0, 0], g=g)[:3],
                                   rtol=1e-13, atol=1e-12)


def test_determinant_of_D():
    """det D = l^2 u1^2 (1 - sin^2 phi sin^2 theta) (SPEC section 3), symbolically."""
    _, D, (P, T, U1, l) = derivation()
    expected = l**2 * U1**2 * (1 - sp.sin(P) ** 2 * sp.sin(T) ** 2)
    assert sp.simplify(sp.expand(D.det() - expected)) == 0
    # and the compiled D has that determinant (via solve3's return value).
    out = np.empty(3)
    for phi, theta, dphi, dtheta, u1, du1, l in random_points(50, seed=3):
        Dc, _ = coded_terms(phi, theta, dphi, dtheta, u1, du1, l)
        det = solve3(Dc.ravel().copy(), np.ones(3), out)
        assert det == pytest.approx(
            l**2 * u1**2 * (1 - math.sin(phi) ** 2 * math.sin(theta) ** 2), rel=1e-11)


def test_solve3_against_numpy():
    rng = np.random.default_rng(4)
    out = np.empty(3)
    for _ in range(200):
        M = rng.normal(size=(3, 3))
        if abs(np.linalg.det(M)) < 1e-2:
            continue
        r = rng.normal(size=3)
        det = solve3(M.ravel().copy(), r, out)
        np.testing.assert_allclose(out, np.linalg.solve(M, r), rtol=1e-9, atol=1e-10)
        assert det == pytest.approx(np.linalg.det(M), rel=1e-10)


def test_printed_law_differs_from_the_derivation():
    """(23)-(24) as printed: D has the u2 and u3 columns swapped and no l; b uses dtheta for dphi
    in rows 2-3 and (dtheta^2 - dphi^2) in row 3; (22) ends in cos(phi) for sin(phi)."""
    lam, _, _ = derivation()
    for phi, theta, dphi, dtheta, u1, du1, _l in random_points(50, seed=5):
        l = 1.0      # the printed law has no l; compare where l = 1
        D_lit, b_lit = coded_terms(phi, theta, dphi, dtheta, u1, du1, l, literal=True)
        args = (phi, theta, dphi, dtheta, u1, du1, l, G)
        D = np.array(lam["D"](*args), float)
        b = np.array(lam["b"](*args), float).ravel()
        assert np.abs(D_lit - D).max() > 1e-3
        np.testing.assert_allclose(D_lit, D[:, [0, 2, 1]], rtol=1e-13, atol=1e-13)  # swapped
        assert b_lit[0] == pytest.approx(b[0], rel=1e-12, abs=1e-12)   # row 1 printed right
        assert abs(b_lit[1] - b[1]) > 1e-6 and abs(b_lit[2] - b[2]) > 1e-6
        acc, jerk, jerk_lit = np.empty(3), np.empty(3), np.empty(3)
        model_derivatives(phi, theta, dphi, dtheta, u1, du1, G, False, acc, jerk)
        model_derivatives(phi, theta, dphi, dtheta, u1, du1, G, True, acc, jerk_lit)
        np.testing.assert_array_equal(jerk_lit[:2], jerk[:2])
        assert jerk_lit[2] - jerk[2] == pytest.approx(
            -u1 * dphi * math.cos(theta) * (math.cos(phi) - math.sin(phi)), rel=1e-9, abs=1e-12)


# --- closed loop -----------------------------------------------------------------------------


def _design_rhs(x, u):
    xd = np.empty(12)
    xd[:6] = x[6:]
    xd[6:] = small_angle_accelerations(x, u, g=G, l=1.0)
    return xd


def _fl_on_design_model(T, tf):
    """The compiled FL step in closed loop with the design model (14)-(19) itself as the plant,
    a perfect sensor, u held over each control period, one RK4 step per period."""
    x = np.zeros(12)
    x[3:6] = (0.3, -0.2, 0.1)
    pd = np.array([0.5, -0.3, 0.2])
    params = FLParams()
    cp, cs = params.to_arrays(ModelParams(), T, x)
    r = np.zeros(18)
    r[0:3] = pd
    u = np.zeros(4)
    internals = np.zeros(len(FL_INTERNALS))
    work = np.zeros(32)
    n = int(round(tf / T))
    E = np.empty((n + 1, 3))
    for k in range(n + 1):
        E[k] = x[:3] - pd
        fl_step(cp, cs, k * T, x.copy(), r, u, internals, work)
        k1 = _design_rhs(x, u)
        k2 = _design_rhs(x + 0.5 * T * k1, u)
        k3 = _design_rhs(x + 0.5 * T * k2, u)
        k4 = _design_rhs(x + T * k3, u)
        x = x + T / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    # The LQR error polynomial from the initial errors [e, e', e'', e''']: e'' from the tilt.
    A, B = integrator_chain(4)
    Acl = A - B @ params.gain_vector()[None, :]
    u1 = G / (math.cos(0.3) * math.cos(-0.2))
    e0 = np.array([[-0.5, 0, u1 * math.sin(-0.2), 0],
                   [0.3, 0, -u1 * math.sin(0.3), 0],
                   [-0.2, 0, 0, 0]]).T
    Phi = expm(Acl * T)
    lin = np.empty((n + 1, 3))
    z = e0.copy()
    for k in range(n + 1):
        lin[k] = z[0]
        z = Phi @ z
    return E, lin


def test_closed_loop_error_follows_the_lqr_polynomial():
    """On the design model the error obeys e'''' + k4 e''' + k3 e'' + k2 e' + k1 e = 0 up to the
    sample-and-hold, whose effect is first order in the control period."""
    E1, L1 = _fl_on_design_model(2e-3, 3.0)
    E2, L2 = _fl_on_design_model(1e-3, 3.0)
    dev1 = np.abs(E1 - L1).max()
    dev2 = np.abs(E2 - L2).max()
    scale = np.abs(L2).max()
    assert scale > 0.5
    assert dev2 < 3e-3 * scale
    assert 1.8 < dev1 / dev2 < 2.2          # converges to the polynomial as T -> 0


def test_paper_fl_error_decays_at_the_slowest_lqr_pole():
    """paper-fl, perfect sensor, no ground effect: after the initial 30 deg transient the x and
    y errors decay like the slowest root of s^4 + 13.44 s^3 + 40.27 s^2 + 42.49 s + 10."""
    k = FLParams().gain_vector()
    slow = -max(np.roots([1.0, k[3], k[2], k[1], k[0]]).real)
    assert slow == pytest.approx(0.3247, abs=1e-3)
    r = quadctl.simulate(quadctl.load_scenario("paper-fl"))
    assert r.status == "completed"
    e = r.x[:, :3] - r.reference[:, :3]
    i10, i15 = np.searchsorted(r.t, [10.0, 15.0])
    for axis in (0, 1):
        rate = math.log(abs(e[i10, axis]) / abs(e[i15, axis])) / (r.t[i15] - r.t[i10])
        assert rate == pytest.approx(slow, rel=0.05), axis
    # z sees no model mismatch (16) = (7) without ground effect and starts with zero error:
    # only the sample-and-hold disturbs it.
    assert np.abs(e[:, 2]).max() < 2e-3
    assert np.abs(e[r.t > 30.0]).max() < 1e-3
    assert r.metrics["final_position_error_m"] < 0.05
