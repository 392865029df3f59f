"""LQR gain design on the chain of four integrators (paper eq. (46), SPEC section 3)."""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_continuous_are


def integrator_chain(n: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the n-th order integrator chain with state [e, e', ..., e^(n-1)]."""
    A = np.eye(n, k=1)
    B = np.zeros((n, 1))
    B[-1, 0] = 1.0
    return A, B


def lqr(A, B, Q, R) -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time LQR: returns (K, P) with u = -K x and P the stabilising CARE solution."""
    A, B = np.atleast_2d(A), np.atleast_2d(B)
    Q, R = np.atleast_2d(Q), np.atleast_2d(R)
    P = solve_continuous_are(A, B, Q, R)
    K = np.linalg.solve(R, B.T @ P)
    return K, P


def fl_gains(q=(1.0, 10.0, 5.0, 1.0), r: float = 0.01) -> np.ndarray:
    """FL gains on (e, e', e'', e^(3)), eq. (46) with Q = diag(q), R = r.

    Returned in state order: ``k[0]`` multiplies e, ``k[3]`` multiplies e^(3). In the paper's
    naming of section 3 (v = p_d^(4) - k_1 e^(3) - k_2 e'' - k_3 e' - k_4 e) this is
    (k_4, k_3, k_2, k_1). The defaults give (10, 42.49, 40.27, 13.44).
    """
    A, B = integrator_chain(4)
    K, _ = lqr(A, B, np.diag(q), np.array([[r]]))
    return K[0].copy()
