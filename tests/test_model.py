"""Rigid-body model (12)-(15) of Fang et al. (2015), checked against independent constructions.

Everything here is recomputed from the paper (eqs 2, 3, 12-17, Table 1) or from
elementary rotations, never copied from the module's own output.
"""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from heli_sim.numerics.integrator import HelicopterPlant
from heli_sim.physics.disturbance import CompoundedDisturbance
from heli_sim.physics.model import (
    ATT,
    POS,
    RATE,
    VEL,
    HelicopterParams,
    derivatives,
    euler_rate_matrix,
    gyroscopic,
    initial_state,
    rotation_matrix,
    skew,
)

G = 9.81
P = HelicopterParams()

angle = st.floats(-math.pi, math.pi, allow_nan=False)
# Keep pitch away from the Π singularity at |θ| = π/2 (Assumption 5).
pitch = st.floats(-1.4, 1.4, allow_nan=False)
rate = st.floats(-5.0, 5.0, allow_nan=False)


def rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=float)


def ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=float)


def rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=float)


def r_independent(phi, theta, psi):
    """Body FRD -> world NED for Z-Y-X Euler angles: Rz(ψ) Ry(θ) Rx(φ)."""
    return rz(psi) @ ry(theta) @ rx(phi)


# ---------------------------------------------------------------------------
# Kinematics: R (2), Π (3), S (17), Ṙ = R S(Ω) (16)

@settings(max_examples=200, deadline=None)
@given(angle, angle, angle)
def test_rotation_matrix_is_proper_orthonormal(phi, theta, psi):
    R = rotation_matrix(np.array([phi, theta, psi]))
    assert R.shape == (3, 3)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-13)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-13)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-13)


@settings(max_examples=200, deadline=None)
@given(angle, angle, angle)
def test_rotation_matrix_equals_elementary_rotations(phi, theta, psi):
    np.testing.assert_allclose(rotation_matrix(np.array([phi, theta, psi])),
                               r_independent(phi, theta, psi), atol=1e-14)


def test_rotation_matrix_axes_meaning():
    # Pure yaw of +90 deg: body x (forward) points east (+y in NED).
    R = rotation_matrix(np.array([0.0, 0.0, math.pi / 2]))
    np.testing.assert_allclose(R @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    # Pure pitch up (+θ): body x tilts towards -z (up in NED).
    R = rotation_matrix(np.array([0.0, 0.3, 0.0]))
    assert (R @ [1, 0, 0])[2] == pytest.approx(-math.sin(0.3))
    # Pure roll right (+φ): the right wing (body y) dips, towards +z (down).
    R = rotation_matrix(np.array([0.3, 0.0, 0.0]))
    assert (R @ [0, 1, 0])[2] == pytest.approx(math.sin(0.3))


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-10, 10, allow_nan=False), min_size=6, max_size=6))
def test_skew_is_cross_product(v):
    a, b = np.array(v[:3]), np.array(v[3:])
    S = skew(a)
    np.testing.assert_allclose(S @ b, np.cross(a, b), atol=1e-12)
    np.testing.assert_array_equal(S, -S.T)


@settings(max_examples=150, deadline=None)
@given(angle, pitch, angle, rate, rate, rate)
def test_rdot_equals_r_times_skew_omega_via_euler_rates(phi, theta, psi, p, q, r):
    """(16) and (14) describe the same motion: d/dt R(Θ(t)) with Θ̇ = Π(Θ)Ω equals R S(Ω)."""
    th = np.array([phi, theta, psi])
    om = np.array([p, q, r])
    th_dot = euler_rate_matrix(th) @ om
    eps = 1e-6
    # Central difference along Θ̇, on the independent R construction.
    dR = (r_independent(*(th + eps * th_dot)) - r_independent(*(th - eps * th_dot))) / (2 * eps)
    expected = r_independent(*th) @ np.array([[0, -r, q], [r, 0, -p], [-q, p, 0]])
    n = float(np.linalg.norm(th_dot))
    # Truncation error of the central difference is ~ eps^2/6 |Θ̇|^3; round-off ~ 1e-16/eps.
    np.testing.assert_allclose(dR, expected, rtol=0, atol=1e-9 + 1e-12 * n ** 3)


def test_euler_rate_matrix_formula():
    phi, theta = 0.3, -0.4
    sf, cf, tt, ct = math.sin(phi), math.cos(phi), math.tan(theta), math.cos(theta)
    expected = np.array([[1, sf * tt, cf * tt], [0, cf, -sf], [0, sf / ct, cf / ct]])
    np.testing.assert_allclose(euler_rate_matrix(np.array([phi, theta, 1.0])), expected,
                               atol=1e-15)


# ---------------------------------------------------------------------------
# Dynamics (12)-(15)

def test_table1_values():
    p = HelicopterParams()
    assert p.mass_kg == 8.2
    assert p.gravity_m_s2 == 9.81
    assert p.z_w == -0.7615
    assert p.z_col == -131.4125
    np.testing.assert_array_equal(p.J, [0.18, 0.34, 0.28])
    np.testing.assert_array_equal(p.A, np.diag([-48.1757, -25.5048, -0.9808]))
    np.testing.assert_array_equal(p.B, [[0, 0, 1689.5, 0],
                                        [0, 894.5, 0, 0],
                                        [-0.3705, 0, 0, 135.8]])


@settings(max_examples=100, deadline=None)
@given(rate, rate, rate)
def test_gyroscopic_term_is_minus_jinv_omega_cross_j_omega(p, q, r):
    om = np.array([p, q, r])
    J = np.diag([0.18, 0.34, 0.28])
    expected = -np.linalg.solve(J, np.cross(om, J @ om))
    np.testing.assert_allclose(gyroscopic(P, om), expected, atol=1e-12)


def _independent_derivatives(x, u, d):
    """(12)-(15) written out from the paper with Table 1, independent of the module."""
    g, zw, zcol = 9.81, -0.7615, -131.4125
    J = np.diag([0.18, 0.34, 0.28])
    A = np.diag([-48.1757, -25.5048, -0.9808])
    B = np.array([[0, 0, 1689.5, 0], [0, 894.5, 0, 0], [-0.3705, 0, 0, 135.8]])
    e3 = np.array([0.0, 0.0, 1.0])
    phi, th, _ = x[6:9]
    R = r_independent(*x[6:9])
    Pi = np.array([[1, math.sin(phi) * math.tan(th), math.cos(phi) * math.tan(th)],
                   [0, math.cos(phi), -math.sin(phi)],
                   [0, math.sin(phi) / math.cos(th), math.cos(phi) / math.cos(th)]])
    om = x[9:12]
    out = np.empty(12)
    out[0:3] = x[3:6]
    out[3:6] = g * e3 + R @ e3 * (-g + zw * x[5] + zcol * u[0]) + d[:3]
    out[6:9] = Pi @ om
    out[9:12] = -np.linalg.solve(J, np.cross(om, J @ om)) + A @ om + B @ u + d[3:]
    return out


def test_derivatives_match_independent_implementation():
    rng = np.random.default_rng(1234)
    for _ in range(200):
        x = np.concatenate([rng.uniform(-20, 20, 3), rng.uniform(-5, 5, 3),
                            rng.uniform([-1.3, -1.3, -math.pi], [1.3, 1.3, math.pi]),
                            rng.uniform(-3, 3, 3)])
        u = rng.uniform(-0.2, 0.2, 4)
        d = rng.uniform(-3, 3, 6)
        np.testing.assert_allclose(derivatives(P, x, u, d), _independent_derivatives(x, u, d),
                                   rtol=1e-12, atol=1e-10)


@pytest.mark.parametrize("pos,yaw", [((0.0, 0.0, 0.0), 0.0), ((8.0, 2.0, 1.0), 0.2),
                                     ((-3.0, 5.0, -10.0), -2.5)])
def test_hover_equilibrium_is_exact(pos, yaw):
    x = initial_state(pos, (0.0, 0.0, yaw))
    xdot = derivatives(P, x, np.zeros(4), np.zeros(6))
    np.testing.assert_array_equal(xdot, np.zeros(12))
    # And the plant, without disturbance, stays exactly there for 2 s.
    plant = HelicopterPlant(P, CompoundedDisturbance.from_seed(0, enabled=False), x, 1e-3)
    for _ in range(200):
        plant.step(np.zeros(4), 0.01)
    np.testing.assert_array_equal(plant.x, x)
    assert plant.t == pytest.approx(2.0, abs=1e-12)


def test_nose_down_pitch_accelerates_north():
    theta = -0.05  # nose down in Z-Y-X angles (body x tilts towards +z, down)
    x = initial_state((0, 0, 0), (0.0, theta, 0.0))
    acc = derivatives(P, x, np.zeros(4), np.zeros(6))[VEL]
    # Hover thrust T = -g along body z: horizontal component -g sin θ along +x.
    assert acc[0] > 0
    assert acc[0] == pytest.approx(-G * math.sin(theta), rel=1e-12)
    assert acc[1] == pytest.approx(0.0, abs=1e-15)
    # Tilting loses vertical lift: net downward acceleration g (1 - cos θ).
    assert acc[2] == pytest.approx(G * (1 - math.cos(theta)), rel=1e-9)
    # Same with heading east: acceleration goes east.
    x = initial_state((0, 0, 0), (0.0, theta, math.pi / 2))
    acc = derivatives(P, x, np.zeros(4), np.zeros(6))[VEL]
    assert acc[1] == pytest.approx(-G * math.sin(theta), rel=1e-12)
    assert abs(acc[0]) < 1e-15


def test_positive_collective_accelerates_upward_and_w_is_damped():
    x = initial_state((0, 0, 0), (0, 0, 0))
    dcol = 0.01
    acc = derivatives(P, x, np.array([dcol, 0, 0, 0]), np.zeros(6))[VEL]
    assert acc[2] < 0  # NED: negative z-acceleration is upward
    assert acc[2] == pytest.approx(-131.4125 * dcol, rel=1e-12)  # g + (-g + Z_col δ_col)
    # Vertical velocity is damped by Z_w < 0 (descending, w > 0, gives upward acceleration).
    x[5] = 2.0
    acc = derivatives(P, x, np.zeros(4), np.zeros(6))[VEL]
    assert acc[2] == pytest.approx(-0.7615 * 2.0, rel=1e-12)


def test_inputs_act_on_the_documented_axes():
    x = initial_state((0, 0, 0), (0, 0, 0))
    base = derivatives(P, x, np.zeros(4), np.zeros(6))[RATE]
    # δ_lat -> roll (L_lat), δ_lon -> pitch (M_lon), δ_ped -> yaw (N_ped), δ_col -> yaw (N_col).
    for i, (axis, gain) in enumerate([(2, -0.3705), (1, 894.5), (0, 1689.5), (2, 135.8)]):
        u = np.zeros(4)
        u[i] = 1e-3
        dom = derivatives(P, x, u, np.zeros(6))[RATE] - base
        expected = np.zeros(3)
        expected[axis] = gain * 1e-3
        np.testing.assert_allclose(dom, expected, atol=1e-15)


def test_disturbance_enters_additively():
    rng = np.random.default_rng(5)
    x = initial_state((1, 2, 3), (0.1, -0.2, 0.3))
    x[VEL] = [0.5, -0.5, 0.1]
    x[RATE] = [0.1, 0.2, -0.3]
    u = rng.uniform(-0.01, 0.01, 4)
    d = rng.uniform(-1, 1, 6)
    diff = derivatives(P, x, u, d) - derivatives(P, x, u, np.zeros(6))
    np.testing.assert_allclose(diff[VEL], d[:3], atol=1e-14)
    np.testing.assert_allclose(diff[RATE], d[3:], atol=1e-12)
    np.testing.assert_array_equal(diff[POS], 0)
    np.testing.assert_array_equal(diff[ATT], 0)


def test_paper_initial_state():
    x = initial_state()
    np.testing.assert_array_equal(x[POS], [8, 2, 1])
    np.testing.assert_array_equal(x[ATT], [0, 0, 0.2])
    np.testing.assert_array_equal(x[VEL], 0)
    np.testing.assert_array_equal(x[RATE], 0)


def test_scalar_derivatives_equal_matrix_forms():
    """derivatives() is written out in floats: it must equal (12)-(15) built from R (2), Π (3),
    A, B (9)-(10)."""
    import numpy as np

    from heli_sim.physics import model
    rng = np.random.default_rng(7)
    P = model.HelicopterParams()
    for _ in range(300):
        x = rng.uniform(-2, 2, 12)
        x[6:8] = rng.uniform(-1.4, 1.4, 2)
        u, d = rng.uniform(-0.2, 0.2, 4), rng.uniform(-3, 3, 6)
        R = model.rotation_matrix(x[6:9])
        J = np.diag(P.inertia_kg_m2)
        om = x[9:12]
        expected = np.concatenate([
            x[3:6],
            np.array([0, 0, P.gravity_m_s2])
            + R[:, 2] * (-P.gravity_m_s2 + P.z_w * x[5] + P.z_col * u[0]) + d[:3],
            model.euler_rate_matrix(x[6:9]) @ om,
            -np.linalg.solve(J, np.cross(om, J @ om)) + P.A @ om + P.B @ u + d[3:],
        ])
        assert np.allclose(model.derivatives(P, x, u, d), expected, rtol=1e-12, atol=1e-12)
