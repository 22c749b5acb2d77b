"""Tests of the mechanical models: planar two-link arm, four-DOF arm, planar paths.

The inertia matrices, torques and kinematics are checked against independent derivations
(Lagrangian mechanics of rigid links, rotation-matrix chains) and against Appendix B.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from solver.contract.spec import Arm4Spec, PathSpec, Planar2Spec
from solver.formulation.models import arm4, paths, planar2

RNG_SEED = 20060406
TARGETS = {  # sec. 2.5, metres
    "T1": (0.0, 0.3),
    "T2": (0.0, 0.6),
    "T3": (0.2, 0.4),
    "T4": (0.2, 0.6),
    "T5": (-0.2, 0.35),
    "T6": (-0.2, 0.55),
}
OTHER_PLANAR = Planar2Spec(
    type="planar2", l1=0.30, l2=0.32, m1=2.0, m2=1.3, r1=0.13, r2=0.15, I1=0.04, I2=0.03
)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(RNG_SEED)


# --- planar2 ----------------------------------------------------------------------------


def _planar_lagrangian(spec: Planar2Spec):
    """Kinetic and potential energy of two rigid links, from the centre-of-mass positions."""
    q = sp.symbols("a b", real=True)
    dq = sp.symbols("da db", real=True)
    s = spec
    c1 = sp.Matrix([s.r1 * sp.cos(q[0]), s.r1 * sp.sin(q[0])])
    c2 = sp.Matrix(
        [
            s.l1 * sp.cos(q[0]) + s.r2 * sp.cos(q[0] + q[1]),
            s.l1 * sp.sin(q[0]) + s.r2 * sp.sin(q[0] + q[1]),
        ]
    )
    v1 = c1.jacobian(q) * sp.Matrix(dq)
    v2 = c2.jacobian(q) * sp.Matrix(dq)
    T = (
        s.m1 * v1.dot(v1) + s.I1 * dq[0] ** 2 + s.m2 * v2.dot(v2) + s.I2 * (dq[0] + dq[1]) ** 2
    ) / 2
    V = 9.81 * (s.m1 * c1[1] + s.m2 * c2[1])
    return q, dq, T, V


@pytest.mark.parametrize("spec", [planar2.TABLE2, OTHER_PLANAR])
def test_planar_inertia_matrix_is_the_kinetic_energy_hessian(spec, rng):
    q, dq, T, _ = _planar_lagrangian(spec)
    M_ref = sp.lambdify([q], sp.hessian(T, dq))
    Q = rng.uniform(-np.pi, np.pi, (2, 7))
    M = planar2.inertia_matrix(Q, spec)
    assert M.shape == (2, 2, 7)
    for k in range(7):
        np.testing.assert_allclose(M[:, :, k], np.array(M_ref(Q[:, k]), float), atol=1e-14)
    M_sym = sp.lambdify([q], planar2.inertia_matrix_expr(q, spec))
    np.testing.assert_allclose(np.array(M_sym(Q[:, 0]), float), M[:, :, 0], atol=1e-14)


def test_planar_constants_table2():
    c = planar2.constants()
    assert c.alpha == pytest.approx(0.029 + 0.047 + 1.5 * 0.11**2 + 1.11 * (0.345**2 + 0.17**2))
    assert c.beta == pytest.approx(1.11 * 0.345 * 0.17)
    assert c.delta == pytest.approx(0.047 + 1.11 * 0.17**2)
    assert c.gamma == pytest.approx(1.5 * 0.11 + 1.11 * 0.345)
    assert c.rho == pytest.approx(1.11 * 0.17)


@pytest.mark.parametrize("spec", [planar2.TABLE2, OTHER_PLANAR])
def test_planar_coriolis_is_the_christoffel_form(spec, rng):
    q, dq, T, _ = _planar_lagrangian(spec)
    M = sp.hessian(T, dq)
    christoffel = sp.Matrix(
        2,
        1,
        lambda i, _: sum(
            (sp.diff(M[i, j], q[k]) - sp.diff(M[j, k], q[i]) / 2) * dq[j] * dq[k]
            for j in range(2)
            for k in range(2)
        ),
    )
    ref = sp.lambdify([q, dq], christoffel)
    Mdot = sp.Matrix(
        2, 2, lambda i, j: sum(sp.diff(M[i, j], x) * v for x, v in zip(q, dq, strict=True))
    )
    mdot = sp.lambdify([q, dq], Mdot)
    Q, DQ = rng.uniform(-3, 3, (2, 5)), rng.uniform(-5, 5, (2, 5))
    C = planar2.coriolis_matrix(Q, DQ, spec)
    for k in range(5):
        Ck = C[:, :, k]
        np.testing.assert_allclose(Ck @ DQ[:, k], np.ravel(ref(Q[:, k], DQ[:, k])), atol=1e-12)
        S = np.array(mdot(Q[:, k], DQ[:, k]), float) - 2 * Ck  # skew (passivity) property
        np.testing.assert_allclose(S, -S.T, atol=1e-12)


@pytest.mark.parametrize("spec", [planar2.TABLE2, OTHER_PLANAR])
def test_planar_gravity_is_the_potential_gradient(spec, rng):
    q, _, _, V = _planar_lagrangian(spec)
    grad = sp.lambdify([q], [sp.diff(V, x) for x in q])
    Q = rng.uniform(-3, 3, (2, 5))
    N = planar2.gravity_torque(Q, spec, 9.81)
    np.testing.assert_allclose(N, np.array(grad(Q)), atol=1e-12)
    V_ref = sp.lambdify([q], V)(Q)
    np.testing.assert_allclose(planar2.potential(Q, spec, 9.81), V_ref, atol=1e-12)
    np.testing.assert_allclose(planar2.gravity_torque(Q, spec, 0.0), 0.0)


def test_planar_torque_is_the_euler_lagrange_operator(rng):
    """tau of eq. 60 = d/dt dL/dq' - dL/dq + B q' for L = T - V of the rigid links."""
    spec = planar2.TABLE2
    q, dq, T, V = _planar_lagrangian(spec)
    ddq = sp.symbols("dda ddb", real=True)
    L = T - V
    B = planar2.B_VERTICAL
    el = [
        sum(sp.diff(L, dq[i], x) * v for x, v in zip(q + dq, dq + ddq, strict=True))
        - sp.diff(L, q[i])
        + sum(B[i, j] * dq[j] for j in range(2))
        for i in range(2)
    ]
    ref = sp.lambdify([q, dq, ddq], el)
    Q, DQ, DDQ = (rng.uniform(-3, 3, (2, 6)) for _ in range(3))
    tau = planar2.torque(Q, DQ, DDQ, spec, B, 9.81)
    np.testing.assert_allclose(tau, np.array(ref(Q, DQ, DDQ)), atol=1e-12)
    sym = sp.lambdify([q, dq, ddq], planar2.torque_expr(q, dq, ddq, spec, B, 9.81))
    np.testing.assert_allclose(np.array(sym(Q, DQ, DDQ)), tau, atol=1e-12)
    horizontal = planar2.torque(Q, DQ, DDQ, spec)  # B_h, no gravity
    with_gravity = planar2.torque(Q, DQ, DDQ, spec, planar2.B_HORIZONTAL, 9.81)
    expected = with_gravity - planar2.gravity_torque(Q, spec)
    np.testing.assert_allclose(horizontal, expected, atol=1e-12)


def test_planar_forward_kinematics_symbolic_matches_numeric(rng):
    q = sp.symbols("a b", real=True)
    f = sp.lambdify([q], planar2.forward_kinematics_expr(q, OTHER_PLANAR))
    Q = rng.uniform(-3, 3, (2, 9))
    np.testing.assert_allclose(np.array(f(Q)), planar2.forward_kinematics(Q, OTHER_PLANAR))
    np.testing.assert_allclose(planar2.forward_kinematics([0.0, 0.0], OTHER_PLANAR), [0.62, 0.0])


@pytest.mark.parametrize("spec", [planar2.TABLE2, OTHER_PLANAR])
def test_planar_inverse_kinematics_round_trip(spec, rng):
    lo, hi = abs(spec.l1 - spec.l2), spec.l1 + spec.l2
    r = rng.uniform(lo + 1e-3, hi - 1e-3, 200)
    ang = rng.uniform(-np.pi, np.pi, 200)
    hand = np.stack([r * np.cos(ang), r * np.sin(ang)])
    q = planar2.inverse_kinematics(hand, spec)
    assert np.all((q[1] > 0) & (q[1] < np.pi))
    np.testing.assert_allclose(planar2.forward_kinematics(q, spec), hand, atol=1e-12)
    # and IK o FK = id on the elbow branch, theta1 modulo 2 pi
    q0 = np.stack([rng.uniform(-np.pi, np.pi, 50), rng.uniform(0.05, np.pi - 0.05, 50)])
    back = planar2.inverse_kinematics(planar2.forward_kinematics(q0, spec), spec)
    np.testing.assert_allclose(back[1], q0[1], atol=1e-9)
    np.testing.assert_allclose(np.angle(np.exp(1j * (back[0] - q0[0]))), 0.0, atol=1e-9)


@pytest.mark.parametrize("name", sorted(TARGETS))
def test_planar_inverse_kinematics_of_the_paper_targets(name):
    target = np.array(TARGETS[name])
    q = planar2.inverse_kinematics(target)
    assert 0 < q[1] < np.pi
    np.testing.assert_allclose(planar2.forward_kinematics(q), target, atol=1e-14)


def test_planar_inverse_kinematics_of_t1_on_the_y_axis():
    """x = 0, where the paper's arctan2 formula of eq. 56 is undefined."""
    q = planar2.inverse_kinematics([0.0, 0.3])
    l1, l2 = 0.345, 0.30
    theta2 = np.arccos((0.09 - l1**2 - l2**2) / (2 * l1 * l2))
    theta1 = np.pi / 2 - np.arccos((0.09 + l1**2 - l2**2) / (2 * l1 * 0.3))
    np.testing.assert_allclose(q, [theta1, theta2], atol=1e-14)


@pytest.mark.parametrize("target", [(0.5, 0.5), (0.0, 0.01), (0.0, 0.0)])
def test_planar_inverse_kinematics_unreachable_target_raises(target):
    message = r"hand target \(.*\) m .* reach 0\.045 m <= r <= 0\.645 m"
    with pytest.raises(ValueError, match=message):
        planar2.inverse_kinematics(target)


def test_planar_shape_is_checked():
    with pytest.raises(ValueError, match=r"q must have shape \(2, \.\.\.\)"):
        planar2.forward_kinematics(np.zeros(3))


# --- arm4 -------------------------------------------------------------------------------


def _appendix_b(q: np.ndarray, c: arm4.Arm4Constants) -> np.ndarray:
    """The manipulator inertia matrix as printed in Appendix B, shape (4, 4)."""
    th, _, ze, ph = q
    I1, I2, I3, I4, A = c.I1, c.I2, c.I3, c.I4, c.A
    sin, cos = np.sin, np.cos
    M = np.zeros((4, 4))
    M[0, 0] = (
        I1
        + 2 * A * cos(ph)
        + I3 * cos(ze) ** 2
        + I3 * cos(ph) ** 2 * sin(ze) ** 2
        + I4 * sin(ph) ** 2 * sin(ze) ** 2
    )
    M[0, 1] = (
        -((A + (I3 - I4) * cos(ph)) * cos(th) + (-I3 + I4) * cos(ze) * sin(ph) * sin(th))
        * sin(ze)
        * sin(ph)
    )
    M[0, 2] = -(A + (I3 - I4) * cos(ph)) * sin(ph) * sin(ze)
    M[0, 3] = (I3 + A * cos(ph)) * cos(ze)
    M[1, 1] = (
        I1 / 2
        - I1 / 2 * cos(2 * th)
        + (I2 + I3 * sin(ph) ** 2) * cos(th) ** 2
        + I4 * cos(ze) ** 2 * sin(ph) ** 2 * sin(th) ** 2
        + (I4 * cos(th) ** 2 + I3 * cos(ze) ** 2 * sin(th) ** 2) * cos(ph) ** 2
        + A * cos(ze) * sin(ph) * sin(2 * th)
        + (A - A * cos(th) ** 2 + A * sin(th) ** 2 + (I3 - I4) * cos(ze) * sin(ph) * sin(2 * th))
        * cos(ph)
        + I3 * sin(th) ** 2 * sin(ze) ** 2
    )
    M[1, 2] = (I2 + I4 * cos(ph) ** 2 + I3 * sin(ph) ** 2) * cos(th) + (
        A + (I3 - I4) * cos(ph)
    ) * cos(ze) * sin(ph) * sin(th)
    M[1, 3] = (I3 + A * cos(ph)) * sin(th) * sin(ze)
    M[2, 2] = I2 + I4 * cos(ph) ** 2 + I3 * sin(ph) ** 2
    M[2, 3] = 0.0
    M[3, 3] = I3
    return np.triu(M) + np.triu(M, 1).T


def _rot(axis: str, a: sp.Expr) -> sp.Matrix:
    c, s = sp.cos(a), sp.sin(a)
    if axis == "x":
        return sp.Matrix([[1, 0, 0], [0, c, -s], [0, s, c]])
    return sp.Matrix([[c, -s, 0], [s, c, 0], [0, 0, 1]])


@pytest.fixture(scope="module")
def chain():
    """Independent rigid-body model: R1 = Rz(eta) Rx(theta) Rz(zeta), R2 = R1 Rx(phi),
    limbs along -z of their frames. Returns numeric functions of q for the elbow, hand,
    centre-of-mass heights and the inertia matrix sum(m Jv^T Jv + Jw^T I Jw)."""
    s = arm4.TABLE6
    q = sp.symbols("th eta ze ph", real=True)
    th, eta, ze, ph = q
    R1 = _rot("z", eta) * _rot("x", th) * _rot("z", ze)
    R2 = R1 * _rot("x", ph)
    ez = sp.Matrix([0, 0, 1])
    elbow = -s.l1 * R1 * ez
    hand = elbow - s.l2 * R2 * ez
    com1, com2 = -s.r1 * R1 * ez, elbow - s.r2 * R2 * ez

    def body_jacobian(R):
        cols = []
        for x in q:
            W = R.T * sp.diff(R, x)
            cols.append(sp.Matrix([W[2, 1], W[0, 2], W[1, 0]]))
        return sp.Matrix.hstack(*cols)

    J1, J2 = body_jacobian(R1), body_jacobian(R2)
    In1, In2 = sp.diag(s.I1x, s.I1x, s.I1z), sp.diag(s.I2x, s.I2x, s.I2z)
    Jv1, Jv2 = com1.jacobian(q), com2.jacobian(q)
    M = s.m1 * Jv1.T * Jv1 + J1.T * In1 * J1 + s.m2 * Jv2.T * Jv2 + J2.T * In2 * J2
    f = {
        "elbow": sp.lambdify([q], list(elbow)),
        "hand": sp.lambdify([q], list(hand)),
        "heights": sp.lambdify([q], [com1[2], com2[2]]),
        "M": sp.lambdify([q], M),
    }
    return f


def _random_configs(rng: np.random.Generator, k: int) -> np.ndarray:
    """Configurations inside the admissible range, away from the singularities."""
    return np.stack(
        [
            rng.uniform(0.05, np.pi - 0.05, k),
            rng.uniform(-0.75 * np.pi + 0.01, np.pi / 3 - 0.01, k),
            rng.uniform(-np.pi / 2 + 0.01, np.pi / 2 - 0.01, k),
            rng.uniform(0.05, np.pi - 0.05, k),
        ]
    )


def test_arm4_constants_table6():
    c = arm4.constants()
    assert c.I1 == pytest.approx(0.0983 + 2.185 * 0.15**2 + 1.64 * 0.30**2)
    assert c.I2 == 0.0164
    assert c.I3 == pytest.approx(0.0840 + 1.64 * 0.16**2)
    assert c.I4 == 0.0140
    assert c.A == pytest.approx(1.64 * 0.30 * 0.16)


def test_arm4_inertia_matrix_matches_appendix_b(rng):
    Q = rng.uniform(-np.pi, np.pi, (4, 10))
    M = arm4.inertia_matrix(Q)
    assert M.shape == (4, 4, 10)
    other = Arm4Spec(type="arm4", m1=1.0, m2=2.0, l1=0.25, r2=0.2, I1x=0.05, I2z=0.02)
    M_other = arm4.inertia_matrix(Q, other)
    for k in range(10):
        np.testing.assert_allclose(M[:, :, k], _appendix_b(Q[:, k], arm4.constants()), atol=1e-14)
        np.testing.assert_allclose(
            M_other[:, :, k], _appendix_b(Q[:, k], arm4.constants(other)), atol=1e-14
        )
        assert np.all(np.linalg.eigvalsh(M[:, :, k]) > 0)


def test_arm4_inertia_matrix_symbolic_and_energy(rng):
    q = sp.symbols("a b c d", real=True)
    f = sp.lambdify([q], arm4.inertia_matrix_expr(q))
    Q, DQ = rng.uniform(-3, 3, (4, 4)), rng.uniform(-3, 3, (4, 4))
    M = arm4.inertia_matrix(Q)
    T = arm4.kinetic_energy(Q, DQ)
    for k in range(4):
        np.testing.assert_allclose(np.array(f(Q[:, k]), float), M[:, :, k], atol=1e-14)
        assert T[k] == pytest.approx(DQ[:, k] @ M[:, :, k] @ DQ[:, k] / 2, rel=1e-13)
    assert arm4.inertia_matrix(Q[:, 0]).shape == (4, 4)


def test_arm4_eq87_agrees_with_the_rigid_body_chain(chain, rng):
    """Eqs 87-90 (kinetic energy), 102 (potential) and 104-106 (hand) all describe one
    mechanism: the z-x-z Euler chain with limbs along -z."""
    Q = rng.uniform(-np.pi, np.pi, (4, 8))
    M = arm4.inertia_matrix(Q)
    s = arm4.TABLE6
    for k in range(8):
        np.testing.assert_allclose(M[:, :, k], np.array(chain["M"](Q[:, k]), float), atol=1e-13)
        q = Q[:, k]
        np.testing.assert_allclose(arm4.forward_kinematics(q), chain["hand"](q), atol=1e-15)
        np.testing.assert_allclose(arm4.elbow_position(q), chain["elbow"](q), atol=1e-15)
        h1, h2 = chain["heights"](Q[:, k])
        V_ref = 9.81 * (s.m1 * (h1 + s.r1) + s.m2 * (h2 + s.l1 + s.r2))
        assert arm4.potential(Q[:, k]) == pytest.approx(V_ref, abs=1e-13)
    assert arm4.potential(np.zeros(4)) == 0.0


def test_arm4_symbolic_kinematics_and_potential_match_numeric(rng):
    q = sp.symbols("a b c d", real=True)
    Q = rng.uniform(-3, 3, (4, 6))
    fk = sp.lambdify([q], arm4.forward_kinematics_expr(q))
    el = sp.lambdify([q], arm4.elbow_position_expr(q))
    V = sp.lambdify([q], arm4.potential_expr(q, g=3.0))
    np.testing.assert_allclose(np.array(fk(Q)), arm4.forward_kinematics(Q), atol=1e-15)
    np.testing.assert_allclose(np.array(el(Q)), arm4.elbow_position(Q), atol=1e-15)
    np.testing.assert_allclose(V(Q), arm4.potential(Q, g=3.0), atol=1e-14)
    dq = sp.symbols("da db dc dd", real=True)
    w = sp.lambdify([q, dq], arm4.angular_velocity_expr(q, dq))
    th, eta, ze, _ = Q[:, 0]
    d = np.array([0.3, -0.2, 0.5, 0.7])
    np.testing.assert_allclose(
        w(Q[:, 0], d),
        [
            d[1] * np.sin(ze) * np.sin(th) + d[0] * np.cos(ze),
            d[1] * np.cos(ze) * np.sin(th) - d[0] * np.sin(ze),
            d[1] * np.cos(th) + d[2],
        ],
    )


def test_arm4_limb_lengths(rng):
    Q = rng.uniform(-np.pi, np.pi, (4, 50))
    x_e, x_h = arm4.elbow_position(Q), arm4.forward_kinematics(Q)
    np.testing.assert_allclose(np.linalg.norm(x_e, axis=0), 0.30, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(x_h - x_e, axis=0), 0.32, atol=1e-15)


def test_arm4_joint_angles_invert_the_forward_kinematics(rng):
    Q = _random_configs(rng, 200)
    assert np.all(arm4.admissible(Q))
    back = arm4.joint_angles(arm4.elbow_position(Q), arm4.forward_kinematics(Q))
    np.testing.assert_allclose(back, Q, atol=1e-9)


def test_arm4_elbow_circle_reaches_the_target(rng):
    Q = _random_configs(rng, 5)
    alpha = np.linspace(0, 2 * np.pi, 73)[:-1]
    for k in range(5):
        x_h = arm4.forward_kinematics(Q[:, k])
        x_e = arm4.elbow_circle(x_h, alpha)
        np.testing.assert_allclose(np.linalg.norm(x_e, axis=0), 0.30, atol=1e-14)
        np.testing.assert_allclose(np.linalg.norm(x_e - x_h[:, None], axis=0), 0.32, atol=1e-14)
        assert np.argmin(x_e[2]) == 0  # alpha = 0 is the lowest elbow
        thetas = arm4.inverse_kinematics(x_h, alpha)
        assert thetas.shape == (4, 72)
        np.testing.assert_allclose(
            arm4.forward_kinematics(thetas), np.broadcast_to(x_h[:, None], (3, 72)), atol=1e-12
        )
        np.testing.assert_allclose(arm4.elbow_position(thetas), x_e, atol=1e-12)
        # the configuration we started from lies on the circle
        own = arm4.joint_angles(arm4.elbow_position(Q[:, k]), x_h)
        dist = np.min(np.linalg.norm(x_e - arm4.elbow_position(own)[:, None], axis=0))
        assert dist < 0.3 * 2 * np.pi / 72


def test_arm4_elbow_circle_orientation():
    """alpha grows by the right-hand rule about the shoulder-to-hand axis."""
    x_h = np.array([0.0, 0.45, -0.1])
    x_e = arm4.elbow_circle(x_h, [0.0, 0.1])
    n = x_h / np.linalg.norm(x_h)
    assert np.dot(np.cross(x_e[:, 0], x_e[:, 1]), n) > 0


def test_arm4_elbow_circle_for_a_hand_below_the_shoulder():
    x_h = np.array([0.0, 0.0, -0.5])
    thetas = arm4.inverse_kinematics(x_h, np.linspace(0, 2 * np.pi, 8, endpoint=False))
    np.testing.assert_allclose(
        arm4.forward_kinematics(thetas), np.tile(x_h[:, None], 8), atol=1e-12
    )


@pytest.mark.parametrize("x_h", [(0.0, 0.7, 0.0), (0.01, 0.0, 0.0), (0.0, 0.0, 0.0)])
def test_arm4_unreachable_target_raises(x_h):
    message = r"hand target \(.*\) m .* reach 0\.02 m <= \|x_h\| <= 0\.62 m"
    with pytest.raises(ValueError, match=message):
        arm4.inverse_kinematics(x_h, [0.0])


def test_arm4_admissible():
    ok = np.array([np.pi / 2, 0.0, 0.0, np.pi / 2])
    assert arm4.admissible(ok)
    violations = [
        (0, -0.1),
        (0, np.pi + 0.1),  # eq. 112
        (1, -2.5),
        (1, 1.1),  # eq. 113
        (2, 1.6),
        (2, -1.6),  # eq. 114
        (3, 0.0),
        (3, np.pi),  # eq. 115
    ]
    for i, bad in violations:
        q = ok.copy()
        q[i] = bad
        assert not arm4.admissible(q), (i, bad)
    q = ok.copy()
    q[2] = 1.6
    assert arm4.admissible(q, zeta_ext=-2.0, zeta_int=2.0)
    assert arm4.admissible(np.tile(ok[:, None], 3)).shape == (3,)


# --- paths ------------------------------------------------------------------------------


@pytest.mark.parametrize("eps", [0.0, 0.1, 0.7, 0.9])
def test_ellipse_satisfies_the_constraint(eps):
    a = 0.15
    phi = np.linspace(0, 2 * np.pi, 50)
    x, y = paths.ellipse(phi, a, eps)
    b = a * np.sqrt(1 - eps)
    np.testing.assert_allclose((x / a) ** 2 + (y / b) ** 2, 1.0)  # eq. 76
    np.testing.assert_allclose(paths.ellipse(np.pi / 2, a, eps), [0.0, b], atol=1e-17)


def test_cloverleaf_is_a_four_leaf_rose():
    a = 0.15
    phi = np.linspace(0, 2 * np.pi, 101)
    xy = paths.cloverleaf(phi, a)
    np.testing.assert_allclose(np.linalg.norm(xy, axis=0), a * np.abs(np.sin(2 * phi)), atol=1e-15)
    np.testing.assert_allclose(paths.cloverleaf(np.pi / 4, a), [-a / np.sqrt(2), a / np.sqrt(2)])


@pytest.mark.parametrize(
    "spec",
    [
        PathSpec(type="path", shape="ellipse", a=0.2, eps=0.5),
        PathSpec(type="path", shape="cloverleaf"),
    ],
)
def test_path_symbolic_matches_numeric(spec):
    phi = sp.Symbol("phi", real=True)
    f = sp.lambdify([phi], paths.hand_position_expr(spec, phi))
    x = np.linspace(-1, 7, 30)
    np.testing.assert_allclose(np.array(f(x)), paths.hand_position(spec, x), atol=1e-15)
    if spec.shape == "ellipse":
        direct = paths.ellipse(x, spec.a, spec.eps)
    else:
        direct = paths.cloverleaf(x, spec.a)
    np.testing.assert_allclose(paths.hand_position(spec, x), direct)
    e = sp.lambdify([phi], paths.ellipse_expr(phi, 0.2, 0.5))
    c = sp.lambdify([phi], paths.cloverleaf_expr(phi, 0.2))
    np.testing.assert_allclose(np.array(e(x)), paths.ellipse(x, 0.2, 0.5), atol=1e-15)
    np.testing.assert_allclose(np.array(c(x)), paths.cloverleaf(x, 0.2), atol=1e-15)
