"""Feedback-linearization controller of section 3 of Lee, Kim & Sastry (2009), corrected.

Outputs x, y, z are linearised on the small-angle design model (14)-(16): differentiating twice
more gives

    [x^(4), y^(4), z^(4)] = b(phi, theta, dphi, dtheta, u1, du1) + D(phi, theta, u1) [ddu1, u2, u3]

and the law is [ddu1, u2, u3] = D^-1 (v - b), v = p_d^(4) - k1 e^(3) - k2 e'' - k3 e' - k4 e.
u1 and du1 are the dynamic extension, integrated exactly over each control period with ddu1 held
(zero-order hold); yaw is the PD law (25).

Errata fixed here (SPEC section 2): in (22) the last term of z^(3) is -u1 dphi cos(theta) sin(phi);
in (23) the columns of D for u2 and u3 are swapped and the factor l is missing; in (23)-(24) rows
2-3 use dtheta where dphi belongs, and row 3 of (24) reads (dtheta^2 - dphi^2) for
(dtheta^2 + dphi^2). The printed law is kept as `literal=True` so a user can watch it fail.

The law is written once, on tuples (`fl_law`), with its branches as selects: `fl_step` applies
it to one vehicle's arrays, `fl_step_lanes` to the columns of a lane group (`quadctl.sim.lanes`)
in a loop that LLVM vectorises. Both take libm's sines and cosines of the measured angles, the
lane step in a separate loop before the vectorised one, so that a run gives the same bits in a
lane as alone.
"""

from __future__ import annotations


from quadctl._jit import fixed_tuple, flat, hot, lane12
from quadctl._jit import lane as at
from quadctl._vecmath import sincos2, sincos2_lanes, vmax
from quadctl.reference.smoothstep import N_REF

# Controller parameter vector.
FL_K = 0            # k on e, e', e'', e^(3): cp[0:4]
FL_KPSI_D = 4       # k_psi1, derivative gain of (25)
FL_KPSI_P = 5       # k_psi2, proportional gain of (25)
FL_L = 6            # model arm length l
FL_G = 7            # model gravity g
FL_U1MIN = 8        # lower guard of u1 inside D (singularity guard)
FL_LITERAL = 9      # 1.0: the law as printed in (22)-(24)
FL_T = 10           # control period [s]
N_FL_PARAMS = 11
# Controller state: dynamic extension.
FL_S_U1 = 0
FL_S_DU1 = 1
N_FL_STATE = 2
FL_INTERNALS = ("u1_dot", "u1_ddot", "v1", "v2", "v3", "ex_ddot", "ex_dddot")


@hot
def _fl_D(cph, sph, cth, sth, u1, l):
    """D of the corrected (23), flat row-major, from the sines and cosines of phi and theta."""
    return (sth, 0.0, l * u1 * cth,
            -sph, -l * u1 * cph, 0.0,
            cph * cth, -l * u1 * sph * cth, -l * u1 * sth * cph)


@hot
def _fl_b(cph, sph, cth, sth, dphi, dtheta, u1, du1):
    """Drift b of the corrected (23), from the sines and cosines of phi and theta."""
    return (2.0 * du1 * dtheta * cth - u1 * dtheta * dtheta * sth,
            -2.0 * du1 * dphi * cph + u1 * dphi * dphi * sph,
            (-2.0 * du1 * dtheta * sth * cph - 2.0 * du1 * dphi * cth * sph
             + 2.0 * u1 * dtheta * dphi * sth * sph
             - u1 * (dtheta * dtheta + dphi * dphi) * cth * cph))


@hot
def _fl_D_literal(cph, sph, cth, sth, u1):
    """D of (23)-(24) as printed (u2, u3 columns swapped, no l)."""
    return (sth, u1 * cth, 0.0,
            -sph, 0.0, -u1 * cph,
            cth * cph, -u1 * sth * cph, -u1 * cth * sph)


@hot
def _fl_b_literal(cph, sph, cth, sth, dphi, dtheta, u1, du1):
    """b of (24) as printed (dtheta for dphi in rows 2-3, dtheta^2 - dphi^2 in row 3)."""
    # (24) is D^-1 [rhs + v]; with rhs = -b this is b as printed (sign flipped back).
    return (2.0 * du1 * dtheta * cth - u1 * dtheta * dtheta * sth,
            -2.0 * du1 * dtheta * cph + u1 * dtheta * dtheta * sph,
            (-2.0 * du1 * dtheta * sth * cph - 2.0 * du1 * dtheta * cth * sph
             + 2.0 * u1 * dtheta * dphi * sth * sph
             - u1 * (dtheta * dtheta - dphi * dphi) * cth * cph))


@hot
def _store(a, v):
    """a[:len(v)] = the tuple v."""
    for i in range(len(v)):
        a[i] = v[i]


@hot
def fl_terms(phi, theta, dphi, dtheta, u1, du1, l, D, b):
    """D (flat, row-major) and drift b of [x^(4), y^(4), z^(4)]: the corrected (23)."""
    sph, cph, sth, cth = sincos2(phi, theta)
    _store(D, _fl_D(cph, sph, cth, sth, u1, l))
    _store(b, _fl_b(cph, sph, cth, sth, dphi, dtheta, u1, du1))


@hot
def fl_terms_literal(phi, theta, dphi, dtheta, u1, du1, D, b):
    """D and b of the law (24) exactly as printed, errors included (erratum demonstration).

    (23) also prints u1 where u1' belongs in its drift vector; the law (24), which is what a
    reader implements, has u1' there, so this follows (24).
    """
    sph, cph, sth, cth = sincos2(phi, theta)
    _store(D, _fl_D_literal(cph, sph, cth, sth, u1))
    _store(b, _fl_b_literal(cph, sph, cth, sth, dphi, dtheta, u1, du1))


@hot
def solve3_values(D, r):
    """(D^-1 r, det D) for a flat row-major 3x3 D and a 3-vector r (tuples or arrays), by the
    adjugate."""
    a, bb, c = D[0], D[1], D[2]
    d, e, f = D[3], D[4], D[5]
    g, h, i = D[6], D[7], D[8]
    A = e * i - f * h
    B = -(d * i - f * g)
    C = d * h - e * g
    det = a * A + bb * B + c * C
    inv = 1.0 / det
    out = ((A * r[0] + (c * h - bb * i) * r[1] + (bb * f - c * e) * r[2]) * inv,
           (B * r[0] + (a * i - c * g) * r[1] + (c * d - a * f) * r[2]) * inv,
           (C * r[0] + (bb * g - a * h) * r[1] + (a * e - bb * d) * r[2]) * inv)
    return out, det


@hot
def solve3(D, r, out):
    """out = D^-1 r for a flat row-major 3x3 D, by the adjugate; returns det D."""
    w, det = solve3_values(D, r)
    _store(out, w)
    return det


@hot
def _model_derivatives(cph, sph, cth, sth, dphi, dtheta, u1, du1, g, literal):
    """(p'', p^(3)) of (14)-(16) and (20)-(22) as tuples, from the sines and cosines; (22)
    corrected unless `literal`."""
    acc = (u1 * sth, -u1 * sph, u1 * cph * cth - g)
    j2_fixed = du1 * cth * cph - u1 * dtheta * sth * cph - u1 * dphi * cth * sph    # (22) fixed
    j2_printed = du1 * cth * cph - u1 * dtheta * sth * cph - u1 * dphi * cth * cph  # (22) printed
    jerk = (du1 * sth + u1 * dtheta * cth,                                            # (20)
            -du1 * sph - u1 * dphi * cph,                                             # (21)
            j2_printed if literal else j2_fixed)
    return acc, jerk


@hot
def model_derivatives(phi, theta, dphi, dtheta, u1, du1, g, literal, acc, jerk):
    """p'' from (14)-(16) and p^(3) from (20)-(22), from the model (not by differentiation)."""
    sph, cph, sth, cth = sincos2(phi, theta)
    a, j = _model_derivatives(cph, sph, cth, sth, dphi, dtheta, u1, du1, g, literal)
    _store(acc, a)
    _store(jerk, j)


@hot
def fl_law(cp, cs, y, r, trig):
    """One control step of the FL law (section 3) on values: `cs` the dynamic extension
    (u1, u1'), `y` the measurement's first 12 and `r` the reference (N_R) as tuples, `trig` =
    `quadctl._vecmath.sincos2` of the measured phi, theta (sin phi, cos phi, sin theta,
    cos theta). Returns (u, internals, next state) as tuples.

    [u1'', u2, u3] = D^-1 (v - b) with the errata-corrected D, b of (23) (or the printed
    (22)-(24) if `literal`), v = p_d^(4) - k1 e^(3) - k2 e'' - k3 e' - k4 e with e'', e^(3) from
    the model (14)-(16), (20)-(22); u4 is the yaw PD law (25); (u1, u1') advance exactly over
    the period with u1'' held. Written without branches (the literal law and the singularity
    guard are selects), so that `fl_step_lanes` vectorises it; `fl_step` and `fl_step_lanes`
    are this law on arrays, for one vehicle and for the lanes of a group: the same bits.
    """
    l = cp[FL_L]
    literal = cp[FL_LITERAL] != 0.0
    u1 = cs[FL_S_U1]
    du1 = cs[FL_S_DU1]
    sph, cph, sth, cth = trig
    dphi = y[9]
    dtheta = y[10]
    acc, jerk = _model_derivatives(cph, sph, cth, sth, dphi, dtheta, u1, du1, cp[FL_G],
                                   literal)
    # Singularity guard of u1, inside D only (det D = l^2 u1^2 (...)): the drift b keeps the
    # dynamic extension's own u1.
    u1g = vmax(u1, cp[FL_U1MIN])
    Dc = _fl_D(cph, sph, cth, sth, u1g, l)
    bc = _fl_b(cph, sph, cth, sth, dphi, dtheta, u1, du1)
    Dp = _fl_D_literal(cph, sph, cth, sth, u1g)
    bp = _fl_b_literal(cph, sph, cth, sth, dphi, dtheta, u1, du1)
    D = Dp if literal else Dc
    b = bp if literal else bc
    # Gains on e, e', e'', e^(3) (state order: the paper's k4, k3, k2, k1).
    ke0 = cp[FL_K]
    ke1 = cp[FL_K + 1]
    ke2 = cp[FL_K + 2]
    ke3 = cp[FL_K + 3]
    # v on x, y, z, with e'', e^(3) of x logged.
    e2x = acc[0] - r[6]
    e3x = jerk[0] - r[9]
    vx = r[12] - ke3 * e3x - ke2 * e2x - ke1 * (y[6] - r[3]) - ke0 * (y[0] - r[0])
    vy = (r[13] - ke3 * (jerk[1] - r[10]) - ke2 * (acc[1] - r[7]) - ke1 * (y[7] - r[4])
          - ke0 * (y[1] - r[1]))
    vz = (r[14] - ke3 * (jerk[2] - r[11]) - ke2 * (acc[2] - r[8]) - ke1 * (y[8] - r[5])
          - ke0 * (y[2] - r[2]))
    w, _ = solve3_values(D, (vx - b[0], vy - b[1], vz - b[2]))
    ddu1 = w[0]
    u4 = r[17] + cp[FL_KPSI_D] * (r[16] - y[11]) + cp[FL_KPSI_P] * (r[15] - y[5])   # (25)
    T = cp[FL_T]
    state = (u1 + du1 * T + 0.5 * ddu1 * T * T, du1 + ddu1 * T)
    return (u1, w[1], w[2], u4), (du1, ddu1, vx, vy, vz, e2x, e3x), state


@hot
def fl_step(cp, cs, t, y, r, u, internals, work):
    """One control step of the FL law. y: measurement [q (6), qdot (6)]; r: reference vector.

    Writes the input u = [u1, u2, u3, u4] to hold over the next control period and advances the
    dynamic extension (u1, du1) in `cs` exactly over that period: `fl_law` on the arrays of one
    vehicle, with `quadctl._vecmath.sincos2`'s sines and cosines of the measured angles.
    `work` is unused.
    """
    yt = (y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7], y[8], y[9], y[10], y[11])
    rt = fixed_tuple(r, N_REF)
    uu, it, st = fl_law(cp, (cs[0], cs[1]), yt, rt, sincos2(y[3], y[4]))
    _store(u, uu)
    _store(internals, it)
    _store(cs, st)


@hot
def fl_step_lanes(cp, CS, t, Y, r, U, INT, W, n):
    """`fl_step` for lanes 0..n-1 of a lane group (`quadctl.control.interface`): column l of
    CS, Y, U, INT, W is lane l's.

    One loop over the lanes, `fl_law` with the branch-free sines and cosines
    (`quadctl._vecmath.sincos2_lanes`), which LLVM vectorises. Every lane gets `fl_step`'s
    bits; a lane whose measured phi or theta is beyond SINCOS_MAX comes out NaN and takes the
    engine's scalar fall-back, `fl_step` itself (so does a lane that diverges, which gives the
    same non-finite u as `fl_step`). Until 0.6 the sines and cosines were libm's, 4 calls per
    lane in a loop of their own that LLVM could not vectorise. The parameters are read from a
    tuple, as in `smc_step_lanes` (a clip between two of them is a gather otherwise)."""
    pt = fixed_tuple(cp, N_FL_PARAMS)
    rt = fixed_tuple(r, N_REF)
    ys = flat(Y)
    ss = flat(CS)
    us = flat(U)
    it = flat(INT)
    for i in range(n):
        yt = lane12(ys, i)
        trig = sincos2_lanes(yt[3], yt[4])
        uu, iv, st = fl_law(pt, (ss[at(0, i)], ss[at(1, i)]), yt, rt, trig)
        us[at(0, i)] = uu[0]
        us[at(1, i)] = uu[1]
        us[at(2, i)] = uu[2]
        us[at(3, i)] = uu[3]
        ss[at(0, i)] = st[0]
        ss[at(1, i)] = st[1]
        it[at(0, i)] = iv[0]
        it[at(1, i)] = iv[1]
        it[at(2, i)] = iv[2]
        it[at(3, i)] = iv[3]
        it[at(4, i)] = iv[4]
        it[at(5, i)] = iv[5]
        it[at(6, i)] = iv[6]
