"""The engine's RK4 step written on scalars (tuples in registers) instead of 12-element arrays,
with the same floating-point operations in the same order: is it bit-identical, and how fast?

Run: ``python benchmarks/rk4_scalar.py``. Compares 200 000 steps of `quadctl.sim.kernel.rk4_step`
(arrays k1..k4, xt) with `rk4_scalar` below on the paper's vehicle with ground effect. The array
version makes LLVM assume that x, xt and k1..k4 may alias, so every stage goes through memory;
the scalar version keeps the state in registers.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

import quadctl
from quadctl.plant.model import ground_effect
from quadctl.plant.params import (
    PP_A,
    PP_DX,
    PP_DY,
    PP_DZ,
    PP_G,
    PP_GE,
    PP_L,
    PP_S1,
    PP_S2,
    PP_S3,
    PP_S4,
    PP_Z0,
    PP_ZCG,
)
from quadctl.sim.kernel import rk4_step


@njit(inline="always")
def _vf(x, u, p):
    """Eqs. (5)-(10) on a 12-tuple, term for term as `quadctl.plant.model.vector_field`."""
    cph = math.cos(x[3])
    sph = math.sin(x[3])
    cth = math.cos(x[4])
    sth = math.sin(x[4])
    cps = math.cos(x[5])
    sps = math.sin(x[5])
    u1 = u[0] * p[PP_S1]
    gr = 0.0
    if p[PP_GE] != 0.0:
        gr = ground_effect(x[2], p[PP_A], p[PP_ZCG], p[PP_Z0])
    return (x[6], x[7], x[8], x[9], x[10], x[11],
            u1 * (cph * sth * cps + sph * sps) + p[PP_DX],
            u1 * (cph * sth * sps - sph * cps) + p[PP_DY],
            u1 * cph * cth - p[PP_G] + gr + p[PP_DZ],
            u[1] * p[PP_S2] * p[PP_L],
            u[2] * p[PP_S3] * p[PP_L],
            u[3] * p[PP_S4])


@njit(inline="always")
def _axpy(x, a, k):
    return (x[0] + a * k[0], x[1] + a * k[1], x[2] + a * k[2], x[3] + a * k[3],
            x[4] + a * k[4], x[5] + a * k[5], x[6] + a * k[6], x[7] + a * k[7],
            x[8] + a * k[8], x[9] + a * k[9], x[10] + a * k[10], x[11] + a * k[11])


@njit(inline="always")
def _comb(x, c, k1, k2, k3, k4):
    return (x[0] + c * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
            x[1] + c * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
            x[2] + c * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
            x[3] + c * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
            x[4] + c * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]),
            x[5] + c * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]),
            x[6] + c * (k1[6] + 2.0 * k2[6] + 2.0 * k3[6] + k4[6]),
            x[7] + c * (k1[7] + 2.0 * k2[7] + 2.0 * k3[7] + k4[7]),
            x[8] + c * (k1[8] + 2.0 * k2[8] + 2.0 * k3[8] + k4[8]),
            x[9] + c * (k1[9] + 2.0 * k2[9] + 2.0 * k3[9] + k4[9]),
            x[10] + c * (k1[10] + 2.0 * k2[10] + 2.0 * k3[10] + k4[10]),
            x[11] + c * (k1[11] + 2.0 * k2[11] + 2.0 * k3[11] + k4[11]))


@njit(inline="always")
def rk4_scalar(x, u, p, h):
    """One classic RK4 step on a 12-tuple, the operations of `rk4_step` in the same order."""
    k1 = _vf(x, u, p)
    k2 = _vf(_axpy(x, 0.5 * h, k1), u, p)
    k3 = _vf(_axpy(x, 0.5 * h, k2), u, p)
    k4 = _vf(_axpy(x, h, k3), u, p)
    return _comb(x, h / 6.0, k1, k2, k3, k4)


@njit(cache=True)
def loop_scalar(n, xa, u, p, h):
    x = (xa[0], xa[1], xa[2], xa[3], xa[4], xa[5], xa[6], xa[7], xa[8], xa[9], xa[10], xa[11])
    uu = (u[0], u[1], u[2], u[3])
    for _ in range(n):
        x = rk4_scalar(x, uu, p, h)
    out = np.empty(12)
    for i in range(12):
        out[i] = x[i]
    return out


@njit(cache=True)
def loop_array(n, xa, u, p, h):
    x = xa.copy()
    k1 = np.empty(12)
    k2 = np.empty(12)
    k3 = np.empty(12)
    k4 = np.empty(12)
    xt = np.empty(12)
    for k in range(n):
        rk4_step(k * h, x, u, p, h, k1, k2, k3, k4, xt)
    return x


def main():
    sc = quadctl.load_scenario("paper-asmc-noise")
    p = sc.plant.to_array(sc.model)
    x0 = np.zeros(12)
    x0[:3] = (1.0, 2.0, 1.5)         # inside the ground effect (z < z0 = 2)
    x0[3:6] = (0.3, -0.2, 0.5)
    x0[6:9] = (0.1, 0.2, -0.3)
    x0[9:] = (0.01, 0.02, 0.03)
    u = np.array([10.0, 0.1, -0.05, 0.02])
    a = loop_array(1000, x0, u, p, 1e-3)
    b = loop_scalar(1000, x0, u, p, 1e-3)
    print(f"after 1000 steps: bit-identical {np.array_equal(a, b)} "
          f"(max |difference| {np.abs(a - b).max():.3g})")
    for f in (loop_array, loop_scalar):
        best = np.inf
        for _ in range(7):
            t0 = time.perf_counter()
            f(200_000, x0, u, p, 1e-3)
            best = min(best, time.perf_counter() - t0)
        print(f"{f.__name__:12s} {best / 200_000 * 1e9:6.1f} ns per RK4 step")


if __name__ == "__main__":
    main()
