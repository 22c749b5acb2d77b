"""The four-DOF arm from markers and its torques: inverse kinematics of shoulder, elbow and
hand markers against the generating angles, the torques of its Lagrangian (eqs 87, 102)
and the torque change of ``mctc`` against a Newton-Euler computation written here."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from numpy.polynomial import Polynomial

from solver.contract.spec import Arm4Spec, ExpressionSpec, MctcSpec, MsdSpec
from solver.formulation.costs import build_lagrangian, check_determined, conditions, symbol_table
from solver.formulation.models import arm4
from solver.formulation.models.base import NotDefined
from solver.formulation.problem import JetSymbols

ARM = Arm4Spec(type="arm4")
DEG = np.pi / 180


# --- inverse kinematics from markers ----------------------------------------------------


def _movement(theta, eta, zeta, phi, samples=60):
    """A minimum-jerk joint movement of 0.3 rad per angle about the given posture (each
    angle moves by +-0.15 rad around it, the elbow by +-3 degrees)."""
    s = np.linspace(0.0, 1.0, samples)
    shape = 10 * s**3 - 15 * s**4 + 6 * s**5 - 0.5
    return np.stack(
        [theta + 0.3 * shape, eta - 0.3 * shape, zeta + 0.3 * shape, phi + 6 * DEG * shape]
    )


def _markers(q, spec=ARM, shoulder=(0.12, -0.4, 1.35)):
    s = np.asarray(shoulder, dtype=float)[:, None]
    return s, s + arm4.elbow_position(q, spec), s + arm4.forward_kinematics(q, spec)


QUADRANTS = [-3 * np.pi / 4, -np.pi / 4, np.pi / 4, 3 * np.pi / 4]


@pytest.mark.parametrize("phi", [10 * DEG, 150 * DEG], ids=["elbow-10deg", "elbow-150deg"])
@pytest.mark.parametrize("theta", [0.6, 2.3])
def test_marker_angles_return_the_generating_angles(theta, phi):
    """Every quadrant of eta and zeta, the upper arm below and above the horizontal, the
    elbow nearly straight and nearly folded: the generating angles to 1e-9 rad."""
    for eta in QUADRANTS:
        for zeta in QUADRANTS:
            q = _movement(theta, eta, zeta, phi)
            got = arm4.marker_angles(*_markers(q))
            np.testing.assert_allclose(got.q, q, rtol=0, atol=1e-9)
            assert (got.l1, got.l2) == (pytest.approx(ARM.l1), pytest.approx(ARM.l2))
            assert got.residual.max() < 1e-12 and not got.singular.any()


def test_marker_angles_are_continuous_across_pi():
    """zeta passing through pi: unwrapped, the generating angles (not 2 pi jumps)."""
    q = _movement(1.2, 0.3, np.pi - 0.05, 1.0)
    got = arm4.marker_angles(*_markers(q))
    assert q[2, 0] < np.pi < q[2, -1]
    np.testing.assert_allclose(got.q, q, rtol=0, atol=1e-9)


def test_marker_angles_measure_the_segments_and_report_the_residual():
    """Lengths are measured in 3-D (here a subject's 0.29 / 0.34 m); a marker 1 cm off its
    rigid segment at one sample shows in that sample's residual and nowhere else."""
    subject = ARM.model_copy(update={"l1": 0.29, "l2": 0.34})
    q = _movement(1.1, -0.4, 0.5, 1.4)
    s, e, h = _markers(q, subject)
    e[:, 17] += 0.01 * (e[:, 17] - s[:, 0]) / 0.29  # the elbow marker slides along the arm
    got = arm4.marker_angles(s, e, h)
    assert (got.l1, got.l2) == (pytest.approx(0.29, abs=1e-12), pytest.approx(0.34, abs=1e-12))
    assert got.residual[17] == pytest.approx(np.hypot(0.01, 0.01 * np.cos(q[3, 17])), rel=0.2)
    assert np.delete(got.residual, 17).max() < 1e-12
    # the direction of the upper arm is unchanged, so are theta and eta
    np.testing.assert_allclose(got.q[:2, 17], q[:2, 17], atol=1e-12)
    assert got.spec(ARM).l1 == pytest.approx(0.29)


def test_marker_angles_flag_the_singular_postures():
    """theta = 0 (upper arm straight down: the z-x-z gimbal) and phi = 0 (full extension)."""
    q = np.array([[0.0, 1.0, 1.0], [0.3, 0.3, 0.3], [0.5, 0.5, 0.5], [1.0, 0.0, 1.2]])
    got = arm4.marker_angles(*_markers(q))
    assert got.singular.tolist() == [True, True, False]
    # the hand is still reached: forward kinematics of the returned angles
    np.testing.assert_allclose(
        arm4.forward_kinematics(got.q), arm4.forward_kinematics(q), atol=1e-12
    )


def test_marker_angles_refuse_a_hand_path_alone_and_bad_markers():
    q = _movement(1.0, 0.2, 0.1, 1.0)
    s, e, h = _markers(q)
    with pytest.raises(NotDefined, match=r"needs an elbow marker.*sec\. 2\.7\.1.*final target"):
        arm4.marker_angles(s, None, h)
    with pytest.raises(ValueError, match="elbow must have the shape"):
        arm4.marker_angles(s, e[:, :5], h)
    bad = e.copy()
    bad[0, 3] = np.nan
    with pytest.raises(ValueError, match="finite"):
        arm4.marker_angles(s, bad, h)
    with pytest.raises(ValueError, match="sample 2: a segment has length 0"):
        arm4.marker_angles(s, np.where(np.arange(q.shape[1]) == 2, h, e), h)


# --- torques: Newton-Euler in the test --------------------------------------------------


def _rz(a):
    c, s, o, i = np.cos(a), np.sin(a), 0 * a, 0 * a + 1
    return np.array([[c, -s, o], [s, c, o], [o, o, i]])


def _rx(a):
    c, s, o, i = np.cos(a), np.sin(a), 0 * a, 0 * a + 1
    return np.array([[i, o, o], [o, c, -s], [o, s, c]])


def _newton_euler(q, dq, ddq, s: Arm4Spec, g: float):
    """Joint torques of the two rigid bodies by the Newton-Euler recursion in the lab frame.

    Upper arm ``R1 = Rz(eta) Rx(theta) Rz(zeta)``, forearm ``R2 = R1 Rx(phi)``, both along
    minus their body z axis, centres of mass at ``r1``, ``l1 + r2``; inertia tensors
    ``R diag(Ix, Ix, Iz) R^T``; gravity ``-g e_z``. The generalized force of each angle is
    the joint moment projected on that angle's rotation axis. Analytic in its arguments
    (no conjugation), so a complex step differentiates it.
    """
    th, eta, ze, ph = q
    dth, deta, dze, dph = dq
    ez, ex = np.array([0, 0, 1.0]), np.array([1.0, 0, 0])
    r1 = _rz(eta) @ _rx(th) @ _rz(ze)
    r2 = r1 @ _rx(ph)
    a_eta, a_th, a_ze, a_ph = ez, _rz(eta) @ ex, r1 @ ez, r1 @ ex
    w1 = deta * a_eta + dth * a_th + dze * a_ze
    al1 = (
        ddq[1] * a_eta
        + ddq[0] * a_th
        + ddq[2] * a_ze
        + dth * np.cross(deta * a_eta, a_th)
        + dze * np.cross(deta * a_eta + dth * a_th, a_ze)
    )
    w2 = w1 + dph * a_ph
    al2 = al1 + ddq[3] * a_ph + np.cross(w1, dph * a_ph)
    c1, elbow, c2e = -s.r1 * (r1 @ ez), -s.l1 * (r1 @ ez), -s.r2 * (r2 @ ez)

    def acc(al, w, r):
        return np.cross(al, r) + np.cross(w, np.cross(w, r))

    ac1, ae = acc(al1, w1, c1), acc(al1, w1, elbow)
    ac2 = ae + acc(al2, w2, c2e)
    grav = np.array([0, 0, -g])
    j1 = r1 @ np.diag([s.I1x, s.I1x, s.I1z]) @ r1.T
    j2 = r2 @ np.diag([s.I2x, s.I2x, s.I2z]) @ r2.T
    f2 = s.m2 * (ac2 - grav)
    n_elbow = j2 @ al2 + np.cross(w2, j2 @ w2) + np.cross(c2e, f2)
    n_shoulder = (
        j1 @ al1
        + np.cross(w1, j1 @ w1)
        + np.cross(c1, s.m1 * (ac1 - grav))
        + n_elbow
        + np.cross(elbow, f2)
    )
    return np.array([n_shoulder @ a_th, n_shoulder @ a_eta, n_shoulder @ a_ze, n_elbow @ a_ph])


SUBJECT = Arm4Spec(
    type="arm4",
    l1=0.31,
    l2=0.35,
    m1=2.3,
    m2=1.7,
    r1=0.14,
    r2=0.19,
    I1x=0.021,
    I1z=0.0031,
    I2x=0.027,
    I2z=0.0016,
)


@pytest.mark.parametrize("g", [0.0, 9.81])
@pytest.mark.parametrize("spec", [ARM, SUBJECT], ids=["table6", "subject"])
def test_lagrangian_torques_are_the_newton_euler_torques(spec, g):
    x, v, a = (sp.symbols(f"{c}0:4", real=True) for c in "xva")
    f = sp.lambdify([x, v, a], arm4.torque_expr(x, v, a, spec, g))
    rng = np.random.default_rng(4)
    for _ in range(6):
        q, dq, ddq = rng.uniform(-2.5, 2.5, (3, 4))
        ref = _newton_euler(q, dq, ddq, spec, g)
        np.testing.assert_allclose(
            np.array(f(q, dq, ddq), float), ref, rtol=0, atol=1e-12 * max(1.0, np.abs(ref).max())
        )


def _trajectory(seed: int) -> list[Polynomial]:
    rng = np.random.default_rng(seed)
    return [
        Polynomial([c0, *rng.uniform(-1, 1, 5) * [1, 1, 0.8, 0.5, 0.3]])
        for c0 in (1.2, -0.3, 0.4, 1.1)
    ]


def _jet(traj, t, order):
    return [p.deriv(k)(t) if k else p(t) for k in range(order + 1) for p in traj]


def _ne_torque_rate(traj, t, spec, g):
    """d tau / dt of the Newton-Euler torques along q(t), by a complex step (exact to
    rounding: the recursion is analytic)."""
    h = 1e-30
    z = t + 1j * h
    q, dq, ddq = ([p.deriv(k)(z) for p in traj] for k in range(3))
    return np.imag(_newton_euler(np.array(q), np.array(dq), np.array(ddq), spec, g)) / h


@pytest.mark.parametrize("plane, g", [("horizontal", 0.0), ("vertical", 9.81)])
def test_mctc_on_arm4_is_the_squared_newton_euler_torque_rate(plane, g):
    """``mctc`` (its plane: no gravity / gravity along -z) and the expression symbols
    ``dtau1 .. dtau4`` against d tau/dt of the Newton-Euler torques, to 1e-10."""
    cost = MctcSpec(type="mctc", plane=plane)
    lag = build_lagrangian(SUBJECT, cost)
    assert (lag.m, lag.n, lag.jet.order) == (3, 4, 6)
    jet = JetSymbols(4, 6)
    table = symbol_table(SUBJECT, 3, cost)
    resolve = table.resolve(jet)
    names = [f"dtau{i}" for i in range(1, 5)] + [f"tau{i}" for i in range(1, 5)]
    rates = sp.lambdify(jet.flat(3), [resolve(n) for n in names])
    F = sp.lambdify(lag.jet.flat(3), lag.expr)
    traj = _trajectory(9)
    for t in (0.1, 0.45, 0.8):
        ref = _ne_torque_rate(traj, t, SUBJECT, g)
        got = np.array(rates(*_jet(traj, t, 3)), float)
        np.testing.assert_allclose(got[:4], ref, rtol=0, atol=1e-10 * np.abs(ref).max())
        q, dq, ddq = (np.array([p.deriv(k)(t) for p in traj]) for k in range(3))
        np.testing.assert_allclose(got[4:], _newton_euler(q, dq, ddq, SUBJECT, g), atol=1e-12)
        assert float(F(*_jet(traj, t, 3))) == pytest.approx(float(ref @ ref), rel=1e-10)


def test_expression_of_the_torque_rates_is_mctc_on_arm4():
    text = "dtau1**2 + dtau2**2 + dtau3**2 + dtau4**2"
    a = build_lagrangian(
        ARM, ExpressionSpec(type="expression", m=3, lagrangian=text, plane="vertical")
    )
    b = build_lagrangian(ARM, MctcSpec(type="mctc", plane="vertical"))
    jet = _jet(_trajectory(3), 0.3, 3)
    fa, fb = (float(sp.lambdify(x.jet.flat(3), x.expr)(*jet)) for x in (a, b))
    assert fa == pytest.approx(fb, rel=1e-13) and fa > 0


def test_hand_costs_on_arm4_are_offered_in_a_sum_only():
    """msd on arm4 alone: the Legendre matrix J^T J has rank 3 (3 hand coordinates, 4
    joints): refused with the reason, and the catalog's condition says so."""
    with pytest.raises(ValueError, match=r"J\^T J has rank 3.*'sum'"):
        check_determined(ARM, MsdSpec(type="msd", m=3))
    assert conditions("msd")["arm4"].startswith(
        "on its own only with at most 3 coordinates (arm4 has 4)"
    )
    lag = build_lagrangian(ARM, MsdSpec(type="msd", m=3))
    W = sp.hessian(lag.expr, lag.jet.q[3])
    rng = np.random.default_rng(2)
    values = dict(zip(lag.jet.flat(2), rng.uniform(0.3, 1.2, 12), strict=True))
    assert np.linalg.matrix_rank(np.array(W.xreplace(values), float), tol=1e-9) == 3
