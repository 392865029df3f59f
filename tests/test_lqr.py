"""LQR gain design on the chain of four integrators (eq. 46; SPEC section 3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadctl.control import fl_gains, integrator_chain, lqr
from quadctl.control.params import FLParams

Q_DEFAULT = (1.0, 10.0, 5.0, 1.0)
R_DEFAULT = 0.01


def test_integrator_chain():
    A, B = integrator_chain(4)
    x = np.array([1.0, 2.0, 3.0, 4.0])
    np.testing.assert_array_equal(A @ x, [2.0, 3.0, 4.0, 0.0])   # d/dt [e, e', e'', e'''] shift
    np.testing.assert_array_equal(B.ravel(), [0, 0, 0, 1])


@pytest.mark.parametrize("q,r", [(Q_DEFAULT, R_DEFAULT), ((1.0, 5.0, 10.0, 1.0), 0.01),
                                 ((3.0, 0.5, 2.0, 0.1), 0.2)])
def test_lqr_solves_the_riccati_equation(q, r):
    A, B = integrator_chain(4)
    Q, R = np.diag(q), np.array([[r]])
    K, P = lqr(A, B, Q, R)
    residual = A.T @ P + P @ A - P @ B @ np.linalg.solve(R, B.T) @ P + Q
    assert np.abs(residual).max() < 1e-8 * max(1.0, np.abs(P).max())
    np.testing.assert_allclose(P, P.T, atol=1e-10)
    assert np.all(np.linalg.eigvalsh(P) > 0)                      # stabilising solution
    np.testing.assert_allclose(K, np.linalg.solve(R, B.T @ P), rtol=1e-12)
    poles = np.linalg.eigvals(A - B @ K)
    assert np.all(poles.real < 0)
    # fl_gains returns the same row, in state order.
    np.testing.assert_allclose(fl_gains(q, r), K[0], rtol=1e-12)


def test_default_gains():
    """k on (e, e', e'', e''') = (10, 42.49, 40.27, 13.44); the paper's k_x4 ... k_x1."""
    k = fl_gains()
    np.testing.assert_allclose(k, [10.0, 42.49, 40.27, 13.44], atol=0.005)
    np.testing.assert_array_equal(FLParams().gain_vector(), k)
    # Closed form for the chain of integrators: the gain on e is sqrt(q_e / R).
    assert k[0] == pytest.approx(math.sqrt(Q_DEFAULT[0] / R_DEFAULT), rel=1e-9)


def test_gain_ordering_is_the_state_order():
    """k[i] multiplies the i-th derivative of e: the closed-loop characteristic polynomial of
    A - B K is s^4 + k[3] s^3 + k[2] s^2 + k[1] s + k[0]."""
    A, B = integrator_chain(4)
    k = fl_gains()
    charpoly = np.poly(A - B @ k[None, :])
    np.testing.assert_allclose(charpoly, [1.0, k[3], k[2], k[1], k[0]], rtol=1e-9)
    assert np.all(np.roots(charpoly).real < 0)


def test_reversed_q_ordering_gives_different_gains():
    """Q = diag(1, 5, 10, 1) (the ordering reversed on the derivatives) is stable but different."""
    k = fl_gains()
    k_rev = fl_gains((1.0, 5.0, 10.0, 1.0))
    assert np.abs(k - k_rev).max() > 1.0
    np.testing.assert_allclose(k_rev, [10.0, 37.37, 44.82, 13.77], atol=0.01)
    A, B = integrator_chain(4)
    assert np.all(np.linalg.eigvals(A - B @ k_rev[None, :]).real < 0)
    # FLParams passes its Q through in order.
    np.testing.assert_array_equal(FLParams(Q=(1.0, 5.0, 10.0, 1.0)).gain_vector(), k_rev)

