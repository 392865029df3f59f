"""The plant of Lee, Kim & Sastry (2009): eqs. (1)-(10), ground effect (3), mixer (4), and the
small-angle design model (14)-(19), checked against closed forms and an independently built
rotation matrix (eq. 1 with the corrected R e3, SPEC section 2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import quadctl
from quadctl.plant import (
    PlantParams,
    f,
    forces_to_inputs,
    ground_effect,
    inputs_to_forces,
    small_angle_accelerations,
)
from quadctl.plant.params import ModelParams, input_scales
from quadctl.sim.kernel import rk4_step

G = 9.81


def plant_vector(**kw) -> np.ndarray:
    return PlantParams(**kw).to_array()


def rotation_zyx(phi, theta, psi) -> np.ndarray:
    """Body-to-inertial rotation R = Rz(psi) Ry(theta) Rx(phi), built from elementary rotations."""
    cx, sx = math.cos(phi), math.sin(phi)
    cy, sy = math.cos(theta), math.sin(theta)
    cz, sz = math.cos(psi), math.sin(psi)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def integrate_rk4(x0, u, p, h, n):
    """n steps of the engine's own RK4 step with u held; returns the trajectory (n + 1, 12)."""
    x = np.array(x0, dtype=float)
    u = np.asarray(u, dtype=float)
    out = np.empty((n + 1, 12))
    out[0] = x
    for i in range(n):
        x = np.array(rk4_step(i * h, x, u, p, h))
        out[i + 1] = x
    return out


# --- hover and closed-form vertical motion -------------------------------------------------


@pytest.mark.parametrize("psi", [0.0, 0.7, -2.0])
def test_hover_is_an_equilibrium_above_ground_effect(psi):
    """u1 = g, level attitude, z > z0 with the ground effect on: every acceleration vanishes."""
    p = plant_vector(ground_effect=True)
    x = np.zeros(12)
    x[0:3] = (3.0, -4.0, 5.0)    # z = 5 m > z0 = 2 m
    x[5] = psi
    xdot = f(0.0, x, [G, 0.0, 0.0, 0.0], p)
    np.testing.assert_array_equal(xdot, np.zeros(12))


def test_hover_inside_ground_effect_needs_less_thrust():
    """In ground effect the hover thrust is g - g_r(z) (eq. 7); u1 = g then climbs at g_r."""
    pp = PlantParams(ground_effect=True)
    p = pp.to_array()
    z = 0.7
    gr = ground_effect(z, pp.A, pp.z_cg, pp.z0)
    x = np.zeros(12)
    x[2] = z
    assert f(0.0, x, [G - gr, 0, 0, 0], p)[8] == pytest.approx(0.0, abs=1e-15)
    assert f(0.0, x, [G, 0, 0, 0], p)[8] == pytest.approx(gr, rel=1e-14)


def test_free_fall_matches_closed_form():
    """u = 0: z(t) = z0 + v0 t - g t^2 / 2, x and y move uniformly, attitude untouched."""
    p = plant_vector(ground_effect=False)
    x0 = np.zeros(12)
    x0[0:3] = (1.0, -2.0, 50.0)
    x0[6:9] = (0.3, -0.4, 2.5)
    h, n = 1e-3, 2000
    traj = integrate_rk4(x0, [0, 0, 0, 0], p, h, n)
    t = np.arange(n + 1) * h
    np.testing.assert_allclose(traj[:, 2], 50.0 + 2.5 * t - 0.5 * G * t**2, rtol=0, atol=1e-9)
    np.testing.assert_allclose(traj[:, 8], 2.5 - G * t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(traj[:, 0], 1.0 + 0.3 * t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(traj[:, 1], -2.0 - 0.4 * t, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(traj[:, 3:6], 0.0)


@pytest.mark.parametrize("ge_on", [False, True])
def test_constant_thrust_climb_matches_closed_form(ge_on):
    """Level attitude, u1 = 12 m/s^2 from z = 3 m > z0: z'' = u1 - g (ground effect irrelevant)."""
    p = plant_vector(ground_effect=ge_on)
    x0 = np.zeros(12)
    x0[2] = 3.0
    x0[8] = -0.5
    u1 = 12.0
    a = u1 - G
    h, n = 1e-3, 2000
    traj = integrate_rk4(x0, [u1, 0, 0, 0], p, h, n)
    t = np.arange(n + 1) * h
    assert traj[:, 2].min() > 2.0   # stays above z0, so g_r = 0 throughout
    np.testing.assert_allclose(traj[:, 2], 3.0 - 0.5 * t + 0.5 * a * t**2, rtol=0, atol=1e-9)
    np.testing.assert_allclose(traj[:, 8], -0.5 + a * t, rtol=0, atol=1e-9)


def test_constant_tilt_gives_constant_acceleration_along_R_e3():
    """Fixed attitude (rates 0, u2 = u3 = u4 = 0): the acceleration is the constant u1 R e3 - g e3,
    so the position is an exact parabola."""
    p = plant_vector()
    phi, theta, psi = 0.2, -0.3, 0.9
    x0 = np.zeros(12)
    x0[2] = 100.0
    x0[3:6] = (phi, theta, psi)
    u1 = 11.0
    acc = u1 * rotation_zyx(phi, theta, psi)[:, 2] - np.array([0, 0, G])
    h, n = 1e-3, 1500
    traj = integrate_rk4(x0, [u1, 0, 0, 0], p, h, n)
    t = np.arange(n + 1)[:, None] * h
    np.testing.assert_allclose(traj[:, 0:3], x0[0:3] + 0.5 * acc * t**2, rtol=0, atol=1e-9)
    np.testing.assert_allclose(traj[:, 3:6], np.tile([phi, theta, psi], (n + 1, 1)), atol=0)


# --- ground effect, eq. (3) -----------------------------------------------------------------


def test_ground_effect_matches_eq3_by_hand():
    A, z_cg, z0 = 0.4668, 0.5, 2.0
    for z in np.linspace(0.01, 2.0, 37):
        expected = A / (z + z_cg) ** 2 - A / (z0 + z_cg) ** 2
        assert ground_effect(z, A, z_cg, z0) == pytest.approx(expected, rel=1e-13, abs=1e-15)
    # Other parameters too.
    assert ground_effect(0.3, 1.2, 0.2, 1.5) == pytest.approx(1.2 / 0.25 - 1.2 / 1.7**2, rel=1e-13)


def test_ground_effect_support_and_continuity():
    A, z_cg, z0 = 0.4668, 0.5, 2.0
    for z in (2.0 + 1e-12, 2.5, 10.0, 1e6, 0.0, -1e-12, -0.3, -10.0):
        assert ground_effect(z, A, z_cg, z0) == 0.0
    # Continuous at z0 (the formula vanishes there), positive and decreasing inside.
    assert ground_effect(z0, A, z_cg, z0) == pytest.approx(0.0, abs=1e-15)
    zs = np.linspace(1e-6, z0, 200)
    gr = np.array([ground_effect(z, A, z_cg, z0) for z in zs])
    assert np.all(gr[:-1] > 0) and np.all(np.diff(gr) < 0)


def test_ground_effect_array_has_the_bits_of_the_scalar_function():
    """The numpy form (Result.derived's g_r) is the compiled function's IEEE operations."""
    from quadctl.plant.model import ground_effect_array

    A, z_cg, z0 = 1.7, 0.13, 1.2
    rng = np.random.default_rng(3)
    zs = np.concatenate([rng.uniform(-0.5, 2.0, 2000), [0.0, -0.0, 1e-300, z0, np.nextafter(z0, 2),
                                                      np.nan, np.inf, -np.inf]])
    got = ground_effect_array(zs, A, z_cg, z0)
    want = np.array([ground_effect(z, A, z_cg, z0) for z in zs])
    assert got.tobytes() == want.tobytes()


def test_ground_effect_at_the_ground_with_defaults():
    """SPEC section 1: z_cg = 0.5 gives g_r(0+) = 1.79 m/s^2 (about 0.18 g)."""
    pp = PlantParams()
    gr0 = ground_effect(1e-12, pp.A, pp.z_cg, pp.z0)
    assert gr0 == pytest.approx(1.79, abs=0.005)
    assert gr0 / pp.g == pytest.approx(0.18, abs=0.005)
    # And the absurd alternative the SPEC rules out.
    assert ground_effect(1e-12, pp.A, 0.1, pp.z0) == pytest.approx(46.6, abs=0.05)


def test_ground_effect_enters_eq7_only_when_enabled():
    pp_on, pp_off = PlantParams(ground_effect=True), PlantParams(ground_effect=False)
    x = np.zeros(12)
    x[2] = 0.4
    u = [G, 0, 0, 0]
    gr = ground_effect(0.4, pp_on.A, pp_on.z_cg, pp_on.z0)
    d_on = f(0.0, x, u, pp_on.to_array())
    d_off = f(0.0, x, u, pp_off.to_array())
    assert d_on[8] - d_off[8] == pytest.approx(gr, rel=1e-14)
    np.testing.assert_array_equal(np.delete(d_on, 8), np.delete(d_off, 8))


# --- the full vector field against eq. (1) ---------------------------------------------------


def test_vector_field_matches_eq1_with_independent_rotation():
    """Translational rows of f equal u1 R e3 - g e3 + g_r e3 (eq. 1, R e3 corrected), attitude
    rows equal (l u2, l u3, u4) (eqs. 8-10), kinematic rows equal the velocities."""
    rng = np.random.default_rng(7)
    for l, ge_on in ((1.0, True), (0.37, True), (1.4, False)):
        pp = PlantParams(l=l, ground_effect=ge_on)
        p = pp.to_array()
        for _ in range(50):
            x = rng.normal(size=12)
            x[2] = rng.uniform(-0.5, 3.0)
            x[3:5] = rng.uniform(-1.5, 1.5, size=2)
            x[5] = rng.uniform(-math.pi, math.pi)
            u = rng.normal(size=4) * (5.0, 2.0, 2.0, 1.0) + (G, 0, 0, 0)
            R = rotation_zyx(*x[3:6])
            gr = ground_effect(x[2], pp.A, pp.z_cg, pp.z0) if ge_on else 0.0
            e3 = np.array([0.0, 0.0, 1.0])
            acc = u[0] * R @ e3 - G * e3 + gr * e3
            xdot = f(0.0, x, u, p)
            np.testing.assert_allclose(xdot[0:6], x[6:12], rtol=0, atol=0)
            np.testing.assert_allclose(xdot[6:9], acc, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(xdot[9:12], [l * u[1], l * u[2], u[3]], rtol=1e-14)


def test_rotation_matrix_is_the_papers():
    """The independent R equals the matrix printed under eq. (2) and is a proper rotation."""
    phi, theta, psi = 0.3, -0.4, 1.1
    c, s = math.cos, math.sin
    printed = np.array([
        [c(theta) * c(psi), s(phi) * s(theta) * c(psi) - c(phi) * s(psi),
         c(phi) * s(theta) * c(psi) + s(phi) * s(psi)],
        [c(theta) * s(psi), s(phi) * s(theta) * s(psi) + c(phi) * c(psi),
         c(phi) * s(theta) * s(psi) - s(phi) * c(psi)],
        [-s(theta), s(phi) * c(theta), c(phi) * c(theta)],
    ])
    R = rotation_zyx(phi, theta, psi)
    np.testing.assert_allclose(R, printed, atol=1e-15)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-15)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)


# --- mixer, eq. (4) ---------------------------------------------------------------------------


def test_mixer_matches_eq4_by_hand():
    pp = PlantParams()
    F = np.array([1.0, 2.0, 3.0, 4.0])
    u = forces_to_inputs(F, pp)
    expected = [
        F.sum() / pp.mass,
        (F[1] - F[3]) / pp.J1,
        (-F[0] + F[2]) / pp.J2,
        pp.rho * (F[0] - F[1] + F[2] - F[3]) / pp.J3,
    ]
    np.testing.assert_allclose(u, expected, rtol=1e-14)


def test_mixer_inverts_eq4():
    rng = np.random.default_rng(3)
    for pp in (PlantParams(), PlantParams(mass=1.3, J1=0.4, J2=0.7, J3=1.9, rho=0.11)):
        u = rng.normal(size=(100, 4)) * (10, 3, 3, 1)
        np.testing.assert_allclose(forces_to_inputs(inputs_to_forces(u, pp), pp), u,
                                   rtol=1e-12, atol=1e-12)
        F = rng.uniform(0, 20, size=(100, 4))
        np.testing.assert_allclose(inputs_to_forces(forces_to_inputs(F, pp), pp), F,
                                   rtol=1e-12, atol=1e-12)


def test_hover_forces_are_a_quarter_of_the_weight():
    pp = PlantParams()
    F = inputs_to_forces([pp.g, 0.0, 0.0, 0.0], pp)
    np.testing.assert_allclose(F, np.full(4, pp.mass * pp.g / 4), rtol=1e-13)
    assert F.sum() == pytest.approx(2.5 * 9.81, rel=1e-13)


def test_input_scales_are_the_mixer_through_a_wrong_model():
    """A controller with a nominal model computes F with its mixer; the true vehicle then sees
    the inputs forces_to_inputs(F, true) = scales * u (the PP_S1..S4 factors of the plant)."""
    plant = PlantParams(mass=2.8, J1=2.2, J2=1.7, J3=3.3)
    model = ModelParams()     # the paper's nominal values
    u = np.array([10.3, 0.4, -0.7, 0.2])
    F = inputs_to_forces(u, PlantParams(**model.model_dump()))
    u_true = forces_to_inputs(F, plant)
    np.testing.assert_allclose(u_true, input_scales(plant, model) * u, rtol=1e-12)
    # And the vector field applies exactly those scales.
    x = np.zeros(12)
    x[2] = 10.0
    xdot = f(0.0, x, u, plant.to_array(model))
    np.testing.assert_allclose(xdot[8], u_true[0] - plant.g, rtol=1e-12)
    np.testing.assert_allclose(xdot[9:12], [plant.l * u_true[1], plant.l * u_true[2], u_true[3]],
                               rtol=1e-12)


# --- design model (14)-(19) -------------------------------------------------------------------


def test_design_model_agrees_with_plant_to_second_order():
    """With psi = 0 and no ground effect the small-angle model differs from (5)-(10) only in
    x'' = u1 sin(theta) (1 - cos(phi)) ~ u1 theta phi^2 / 2: third order in the angles."""
    p = plant_vector(ground_effect=False)
    rng = np.random.default_rng(11)
    dirs = rng.uniform(-1, 1, size=(20, 2))
    u = np.array([10.5, 0.3, -0.2, 0.1])
    for d in dirs:
        errs = []
        for eps in (0.08, 0.04, 0.02, 0.01):
            x = np.zeros(12)
            x[2] = 10.0
            x[3:5] = eps * d
            full = f(0.0, x, u, p)[6:12]
            design = small_angle_accelerations(x, u, g=G, l=1.0)
            errs.append(np.abs(full - design).max())
            assert errs[-1] <= 0.5 * u[0] * eps**3 * 1.01    # |theta phi^2| / 2 <= eps^3 / 2
            # The exact difference term:
            assert full[0] - design[0] == pytest.approx(
                -u[0] * math.sin(x[4]) * (1 - math.cos(x[3])), abs=1e-15)
        errs = np.array(errs)
        if errs[-1] > 0:
            # Halving the angles divides the mismatch by 8 (third order).
            np.testing.assert_allclose(errs[:-1] / errs[1:], 8.0, rtol=0.02)


# --- rotor force limits through the mixer (eq. 4) ---------------------------------------------


def test_rotor_force_limits_clip_each_mixer_force_and_nothing_else():
    from quadctl.plant.model import limit_rotor_forces

    plant = PlantParams(rotor_force_limits=(0.0, 10.0))
    p = plant.to_array()
    rng = np.random.default_rng(5)
    for _ in range(200):
        u = rng.normal(0.0, [8.0, 5.0, 5.0, 0.2])
        F = inputs_to_forces(u, plant)
        v = u.copy()
        limit_rotor_forces(v, p)
        np.testing.assert_allclose(inputs_to_forces(v, plant), np.clip(F, 0.0, 10.0),
                                   rtol=0, atol=1e-9)
        if np.all((F > 0.0) & (F < 10.0)):
            np.testing.assert_allclose(v, u, rtol=0, atol=1e-12)
    v = np.array([9.81, 300.0, -300.0, 40.0])      # unlimited by default: untouched, bit for bit
    w = v.copy()
    limit_rotor_forces(w, PlantParams().to_array())
    assert np.array_equal(v, w)


def test_a_run_with_rotor_limits_applies_only_realisable_forces():
    sc = quadctl.load_scenario("paper-fl", {"sim.duration": 3.0,
                                            "plant.rotor_force_limits": [0.0, 12.0]})
    r = quadctl.simulate(sc)
    F = np.column_stack([r.derived[f"F{i}"] for i in range(1, 5)])
    assert F.min() >= -1e-9 and F.max() <= 12.0 + 1e-9
    assert np.isclose(F, 12.0, atol=1e-9).any()      # the limit was reached, so it was tested
