"""Four-DOF arm in three dimensions (sec. 2.7, Fig. 14, eqs 87-115).

Coordinates ``theta = (theta, eta, zeta, phi)``: elevation, azimuth and humeral rotation
of the spherical shoulder joint, and elbow flexion. The shoulder is at the origin and the
z axis points up (the potential of eq. 102 increases with z); at ``theta = 0`` the arm
hangs straight down. Lengths in metres, masses in kg, moments of inertia in kg m^2,
angles in radians.

Geometry (consistent with eqs 87-90 and 104-106)
------------------------------------------------
The upper-arm frame is ``R1 = Rz(eta) Rx(theta) Rz(zeta)`` (z-x-z Euler angles; eqs 88-90
are its body angular velocity) and the forearm frame ``R2 = R1 Rx(phi)``. Each limb points
along minus its body z axis: the elbow is ``x_e = -l1 R1 e_z`` and the hand
``x_h = x_e - l2 R2 e_z`` (eqs 104-106); the centres of mass lie at ``r1`` and ``r2`` along
the same directions, which reproduces the coupling terms ``A`` of eq. 87 and the heights
of eq. 102.

Formulas are written once, generically over ``numpy``/``sympy``; ``*_expr`` functions take
sequences of SymPy expressions, numeric functions take arrays of shape ``(4, ...)`` (or
``(3, ...)`` for positions) and broadcast over the trailing axes.

References
----------
Biess A, Nagurka M, Flash T (2006) Simulating discrete and rhythmic multi-joint human arm
movements by optimization of nonlinear performance indices. Biological Cybernetics
94:373-391.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import astuple, dataclass
from types import ModuleType
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import ArrayLike

from solver.contract.spec import Arm4Spec
from solver.formulation.models.base import Model, NotDefined, lagrangian_torques

if TYPE_CHECKING:
    import sympy as sp
else:
    from solver.support.lazy import sympy as sp

__all__ = [
    "TABLE6",
    "ETA_RANGE",
    "Arm4Constants",
    "constants",
    "angular_velocity_expr",
    "kinetic_energy",
    "kinetic_energy_expr",
    "inertia_matrix",
    "inertia_matrix_expr",
    "potential",
    "potential_expr",
    "forward_kinematics",
    "forward_kinematics_expr",
    "elbow_position",
    "elbow_position_expr",
    "joint_angles",
    "elbow_circle",
    "inverse_kinematics",
    "MarkerAngles",
    "marker_angles",
    "torque_expr",
    "admissible",
    "Arm4Model",
    "MODEL",
]

#: The arm of Table 6: the defaults of :class:`~solver.contract.spec.Arm4Spec`.
TABLE6 = Arm4Spec(type="arm4")

#: Admissible azimuth range of eq. 113 (rad).
ETA_RANGE = (-0.75 * np.pi, np.pi / 3)


@dataclass(frozen=True)
class Arm4Constants:
    """Lumped inertial constants of the four-DOF arm (eqs 91-95), kg m^2.

    Attributes
    ----------
    I1 : float
        ``I1x + m1 r1^2 + m2 l1^2`` (eq. 91).
    I2 : float
        ``I1z`` (eq. 92).
    I3 : float
        ``I2x + m2 r2^2`` (eq. 93).
    I4 : float
        ``I2z`` (eq. 94).
    A : float
        ``m2 l1 r2`` (eq. 95).
    """

    I1: float
    I2: float
    I3: float
    I4: float
    A: float


def constants(spec: Arm4Spec = TABLE6) -> Arm4Constants:
    """The constants ``I1, I2, I3, I4, A`` of eqs 91-95 for an arm.

    Parameters
    ----------
    spec : Arm4Spec
        Limb lengths, masses, centre-of-mass distances and principal moments of inertia
        (transverse moments ``I_ix = I_iy``).

    Returns
    -------
    Arm4Constants
    """
    s = spec
    return Arm4Constants(
        I1=s.I1x + s.m1 * s.r1**2 + s.m2 * s.l1**2,
        I2=s.I1z,
        I3=s.I2x + s.m2 * s.r2**2,
        I4=s.I2z,
        A=s.m2 * s.l1 * s.r2,
    )


# --- formulas, generic over the math module (numpy or sympy) ----------------------------


def _omega(q: Any, dq: Any, lib: ModuleType) -> tuple[Any, Any, Any]:
    th, _, ze, _ = q
    dth, deta, dze, _ = dq
    return (
        deta * lib.sin(ze) * lib.sin(th) + dth * lib.cos(ze),
        deta * lib.cos(ze) * lib.sin(th) - dth * lib.sin(ze),
        deta * lib.cos(th) + dze,
    )


def _kinetic(q: Any, dq: Any, c: Arm4Constants, lib: ModuleType) -> Any:
    wx, wy, wz = _omega(q, dq, lib)
    cp, sp_ = lib.cos(q[3]), lib.sin(q[3])
    dphi = dq[3]
    return (
        c.I1 * (wx**2 + wy**2)
        + c.I2 * wz**2
        + c.I3 * ((wy * cp + wz * sp_) ** 2 + (wx + dphi) ** 2)
        + c.I4 * (wz * cp - wy * sp_) ** 2
        + 2 * c.A * (wy**2 * cp + wx**2 * cp + wy * wz * sp_ + wx * dphi * cp)
    ) / 2


def _potential(q: Any, s: Arm4Spec, g: float, lib: ModuleType) -> Any:
    th, _, ze, ph = q
    ct = lib.cos(th)
    return (
        g * s.m1 * s.r1 * (1 - ct)
        + g * s.m2 * (s.l1 + s.r2)
        - g
        * s.m2
        * (s.l1 * ct + s.r2 * (lib.cos(ph) * ct - lib.cos(ze) * lib.sin(ph) * lib.sin(th)))
    )


def _elbow(q: Any, l1: float, lib: ModuleType) -> list[Any]:
    th, eta = q[0], q[1]
    st = lib.sin(th)
    return [-l1 * lib.sin(eta) * st, l1 * lib.cos(eta) * st, -l1 * lib.cos(th)]


def _hand(q: Any, l1: float, l2: float, lib: ModuleType) -> list[Any]:
    th, eta, ze, ph = q
    st, ct = lib.sin(th), lib.cos(th)
    se, ce = lib.sin(eta), lib.cos(eta)
    sz, cz = lib.sin(ze), lib.cos(ze)
    sp_, cp = lib.sin(ph), lib.cos(ph)
    return [
        -l1 * se * st - l2 * (cp * se * st + sp_ * (cz * se * ct + sz * ce)),
        l1 * ce * st + l2 * (cp * ce * st + sp_ * (cz * ce * ct - sz * se)),
        -l1 * ct + l2 * (sp_ * cz * st - cp * ct),
    ]


def _as_float(x: ArrayLike, name: str, rows: int) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.shape[:1] != (rows,):
        raise ValueError(f"{name} must have shape ({rows}, ...), got {arr.shape}")
    return arr


# --- energies ---------------------------------------------------------------------------


def angular_velocity_expr(
    q: Sequence[sp.Expr], dq: Sequence[sp.Expr]
) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    """Angular velocity of the upper arm in its body frame, ``(w1x, w1y, w1z)`` (eqs 88-90)."""
    return _omega(q, dq, sp)


def kinetic_energy(q: ArrayLike, dq: ArrayLike, spec: Arm4Spec = TABLE6) -> np.ndarray:
    """Kinetic energy of the arm (eq. 87).

    Parameters
    ----------
    q, dq : array_like, shape (4, ...)
        Joint angles (rad) and their rates (rad/s).
    spec : Arm4Spec
        Arm parameters.

    Returns
    -------
    ndarray, shape (...)
        ``T`` in J.
    """
    q, dq = _as_float(q, "q", 4), _as_float(dq, "dq", 4)
    return np.asarray(_kinetic(q, dq, constants(spec), np))


def kinetic_energy_expr(
    q: Sequence[sp.Expr], dq: Sequence[sp.Expr], spec: Arm4Spec = TABLE6
) -> sp.Expr:
    """Symbolic kinetic energy of eq. 87 with the angular velocities of eqs 88-90.

    It equals ``1/2 theta'^T M(theta) theta'`` (eq. 96) and is the compact way to write
    the geodesic Lagrangian of eq. 97.
    """
    return _kinetic(q, dq, constants(spec), sp)


def inertia_matrix_expr(q: Sequence[sp.Expr], spec: Arm4Spec = TABLE6) -> sp.Matrix:
    """Manipulator inertia matrix ``M(theta)``: the velocity Hessian of eq. 87 (eq. 96).

    Parameters
    ----------
    q : sequence of 4 sympy.Expr
        Joint angle expressions.
    spec : Arm4Spec
        Arm parameters.

    Returns
    -------
    sympy.Matrix, shape (4, 4)

    Notes
    -----
    The result agrees entry by entry with Appendix B of the paper (checked numerically in
    the tests); ``M22``'s ``I1/2 - I1/2 cos 2 theta`` is ``I1 sin^2 theta`` and its
    ``A - A cos^2 theta + A sin^2 theta`` is ``2 A sin^2 theta``.
    """
    v = sp.symbols("v0:4", real=True)
    return sp.hessian(_kinetic(q, v, constants(spec), sp), v)


@functools.cache
def _inertia_function() -> Callable[..., list[Any]]:
    q = sp.symbols("q0:4", real=True)
    c = sp.symbols("I1 I2 I3 I4 A", real=True)
    v = sp.symbols("v0:4", real=True)
    T = _kinetic(q, v, Arm4Constants(*c), sp)
    entries = [sp.diff(T, v[i], v[j]) for i in range(4) for j in range(4)]
    return cast("Callable[..., list[Any]]", sp.lambdify([q, c], entries, "numpy"))


def inertia_matrix(q: ArrayLike, spec: Arm4Spec = TABLE6) -> np.ndarray:
    """Numeric manipulator inertia matrix (eq. 96), see :func:`inertia_matrix_expr`.

    Parameters
    ----------
    q : array_like, shape (4, ...)
        Joint angles in radians.
    spec : Arm4Spec
        Arm parameters.

    Returns
    -------
    ndarray, shape (4, 4, ...)
        ``M`` in kg m^2, symmetric positive definite away from singular configurations.
    """
    q = _as_float(q, "q", 4)
    entries = _inertia_function()(tuple(q), astuple(constants(spec)))
    flat = np.broadcast_arrays(*[np.asarray(e, dtype=float) for e in entries], q[0])[:16]
    return np.stack(flat).reshape((4, 4) + q.shape[1:])


def potential(q: ArrayLike, spec: Arm4Spec = TABLE6, g: float = 9.81) -> np.ndarray:
    """Gravitational potential energy of the arm (eq. 102).

    Parameters
    ----------
    q : array_like, shape (4, ...)
        Joint angles in radians.
    spec : Arm4Spec
        Arm parameters.
    g : float
        Gravitational acceleration in m/s^2 (gravity along -z).

    Returns
    -------
    ndarray, shape (...)
        ``V`` in J, zero at the zero configuration (arm hanging down).
    """
    return np.asarray(_potential(_as_float(q, "q", 4), spec, g, np))


def potential_expr(q: Sequence[sp.Expr], spec: Arm4Spec = TABLE6, g: float = 9.81) -> sp.Expr:
    """Symbolic potential energy of eq. 102, see :func:`potential`."""
    return _potential(q, spec, g, sp)


# --- kinematics -------------------------------------------------------------------------


def forward_kinematics(q: ArrayLike, spec: Arm4Spec = TABLE6) -> np.ndarray:
    """Hand position (eqs 104-106).

    Parameters
    ----------
    q : array_like, shape (4, ...)
        Joint angles in radians.
    spec : Arm4Spec
        Arm (only ``l1``, ``l2`` are used).

    Returns
    -------
    ndarray, shape (3, ...)
        Hand position ``(x, y, z)`` in metres, shoulder at the origin, z up.
    """
    return np.stack(_hand(_as_float(q, "q", 4), spec.l1, spec.l2, np))


def forward_kinematics_expr(q: Sequence[sp.Expr], spec: Arm4Spec = TABLE6) -> list[sp.Expr]:
    """Symbolic hand position ``[x, y, z]`` of eqs 104-106."""
    return _hand(q, spec.l1, spec.l2, sp)


def elbow_position(q: ArrayLike, spec: Arm4Spec = TABLE6) -> np.ndarray:
    """Elbow position ``x_e = l1 (-sin eta sin theta, cos eta sin theta, -cos theta)``.

    Parameters
    ----------
    q : array_like, shape (4, ...)
        Joint angles in radians (only ``theta``, ``eta`` are used).
    spec : Arm4Spec
        Arm (only ``l1`` is used).

    Returns
    -------
    ndarray, shape (3, ...)
        Elbow position in metres; ``|x_e| = l1`` and ``|x_h - x_e| = l2``.

    Notes
    -----
    These are the ``l1`` terms of eqs 104-106, and eq. 108-109 invert them.
    """
    return np.stack(_elbow(_as_float(q, "q", 4), spec.l1, np))


def elbow_position_expr(q: Sequence[sp.Expr], spec: Arm4Spec = TABLE6) -> list[sp.Expr]:
    """Symbolic elbow position, see :func:`elbow_position`."""
    return _elbow(q, spec.l1, sp)


def joint_angles(x_e: ArrayLike, x_h: ArrayLike, spec: Arm4Spec = TABLE6) -> np.ndarray:
    """Arm configuration from elbow and hand positions (eqs 108-111).

    Parameters
    ----------
    x_e, x_h : array_like, shape (3, ...)
        Elbow and hand positions in metres, consistent with the limb lengths
        (``|x_e| = l1``, ``|x_h - x_e| = l2``).
    spec : Arm4Spec
        Arm (only ``l1``, ``l2`` are used).

    Returns
    -------
    ndarray, shape (4, ...)
        ``(theta, eta, zeta, phi)`` with ``theta, phi`` in ``[0, pi]`` and ``eta, zeta`` in
        ``(-pi, pi]``.

    Notes
    -----
    The map inverts eqs 104-106 where it is defined, ``|x_e x x_h| != 0`` and
    ``|z_e| < l1`` (upper arm not vertical, elbow not fully stretched or folded); there
    ``eta`` or ``zeta`` are arbitrary and this function returns the values ``atan2`` gives.
    Cosines are clipped to ``[-1, 1]`` against rounding.
    """
    xe, ye, ze = _as_float(x_e, "x_e", 3)
    xh, yh, zh = _as_float(x_h, "x_h", 3)
    l1, l2 = spec.l1, spec.l2
    theta = np.arccos(np.clip(-ze / l1, -1.0, 1.0))
    eta = np.arctan2(-xe, ye)
    zeta = np.arctan2(
        l1 * (xe * yh - xh * ye),
        ye * (ye * zh - yh * ze) - xe * (ze * xh - zh * xe),
    )
    phi = np.arccos(np.clip((xh**2 + yh**2 + zh**2 - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0))
    return np.stack(np.broadcast_arrays(theta, eta, zeta, phi))


def elbow_circle(x_h: ArrayLike, alpha: ArrayLike, spec: Arm4Spec = TABLE6) -> np.ndarray:
    """Elbow positions compatible with a hand position (sec. 2.7.1).

    The circle is the intersection of the spheres ``|x| = l1`` (about the shoulder) and
    ``|x - x_h| = l2`` (about the hand).

    Parameters
    ----------
    x_h : array_like, shape (3,)
        Hand position in metres.
    alpha : array_like, shape (K,)
        Rotation angles on the circle in radians (any real; period ``2 pi``).
    spec : Arm4Spec
        Arm (only ``l1``, ``l2`` are used).

    Returns
    -------
    ndarray, shape (3, K)
        Elbow positions ``x_e(alpha, x_h)``.

    Raises
    ------
    ValueError
        If the hand is out of reach, ``|x_h| > l1 + l2`` or ``|x_h| < |l1 - l2|``, or at the
        shoulder.

    Notes
    -----
    ``x_e(alpha) = c n + rho (cos alpha u + sin alpha v)`` with ``n = x_h / |x_h|``, centre
    distance ``c = (l1^2 - l2^2 + |x_h|^2) / (2 |x_h|)``, radius ``rho = sqrt(l1^2 - c^2)``.
    Origin convention: ``alpha = 0`` is the lowest elbow position on the circle (``u`` is
    the unit projection of ``-e_z`` onto the plane normal to ``n``; if the hand is straight
    above or below the shoulder, ``u = e_x``), and ``alpha`` increases by the right-hand
    rule about the shoulder-to-hand axis ``n`` (``v = n x u``).
    """
    h = np.asarray(x_h, dtype=float)
    if h.shape != (3,):
        raise ValueError(f"x_h must have shape (3,), got {h.shape}")
    a = np.atleast_1d(np.asarray(alpha, dtype=float))
    l1, l2 = spec.l1, spec.l2
    d = float(np.linalg.norm(h))
    lo, hi = abs(l1 - l2), l1 + l2
    tol = 1e-12 * hi
    if d > hi + tol or d < lo - tol or d == 0.0:
        raise ValueError(
            f"arm4 inverse kinematics: hand target {tuple(h.tolist())} m is at distance "
            f"{d:.6g} m from the shoulder, outside the reach {lo:.6g} m <= |x_h| <= "
            f"{hi:.6g} m of the arm (l1={l1}, l2={l2})"
        )
    n = h / d
    c = (l1**2 - l2**2 + d**2) / (2 * d)
    rho = np.sqrt(max(l1**2 - c**2, 0.0))
    down = np.array([0.0, 0.0, -1.0])
    u = down - (down @ n) * n
    if np.linalg.norm(u) < 1e-9:
        u = np.array([1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    circle: np.ndarray = (c * n)[:, None] + rho * (np.cos(a) * u[:, None] + np.sin(a) * v[:, None])
    return circle


def inverse_kinematics(x_h: ArrayLike, alpha: ArrayLike, spec: Arm4Spec = TABLE6) -> np.ndarray:
    """The one-parameter family of configurations ``theta(alpha, x_h)`` reaching a hand target.

    Parameters
    ----------
    x_h : array_like, shape (3,)
        Hand target in metres.
    alpha : array_like, shape (K,)
        Rotation angles of the elbow on its circle, see :func:`elbow_circle`.
    spec : Arm4Spec
        Arm (only ``l1``, ``l2`` are used).

    Returns
    -------
    ndarray, shape (4, K)
        Joint angles; ``forward_kinematics`` of every column is ``x_h``.

    Raises
    ------
    ValueError
        If the target is out of reach.

    Notes
    -----
    ``theta(alpha, x_h) = theta(x_e(alpha, x_h), x_h)``: :func:`elbow_circle` followed by
    eqs 108-111 (:func:`joint_angles`). Use :func:`admissible` for the interval
    ``I(x_h)`` of eqs 112-115.
    """
    x_e = elbow_circle(x_h, alpha, spec)
    h = np.asarray(x_h, dtype=float)[:, None]
    return joint_angles(x_e, np.broadcast_to(h, x_e.shape), spec)


@dataclass(frozen=True)
class MarkerAngles:
    """Joint angles of the arm from shoulder, elbow and hand markers (:func:`marker_angles`).

    Attributes
    ----------
    q : ndarray, shape (4, K)
        ``(theta, eta, zeta, phi)`` per sample, rad.
    l1, l2 : float
        Segment lengths measured in 3-D: the medians over the samples of the
        shoulder-elbow and elbow-hand marker distances, m.
    lengths : ndarray, shape (2, K)
        Those distances per sample, m.
    residual : ndarray, shape (K,)
        Per sample, how far the markers are from rigid segments of lengths ``l1, l2``:
        ``sqrt((|x_e| - l1)^2 + (|x_h - x_e| - l2)^2)``, m (marker noise, skin movement,
        a marker swap).
    singular : ndarray of bool, shape (K,)
        Samples at a singular posture, where the angles are one choice among many: the
        upper arm vertical (``sin theta`` below ``tol``: the z-x-z gimbal, only
        ``eta + zeta`` or ``eta - zeta`` is defined) or the elbow fully extended or folded
        (``sin phi`` below ``tol``: the forearm is along the upper arm and ``zeta`` is
        undefined).
    """

    q: np.ndarray
    l1: float
    l2: float
    lengths: np.ndarray
    residual: np.ndarray
    singular: np.ndarray

    def spec(self, spec: Arm4Spec = TABLE6) -> Arm4Spec:
        """``spec`` with the measured segment lengths."""
        return spec.model_copy(update={"l1": self.l1, "l2": self.l2})


def marker_angles(
    shoulder: ArrayLike,
    elbow: ArrayLike | None,
    hand: ArrayLike,
    tol: float = 1e-6,
) -> MarkerAngles:
    """Inverse kinematics of the arm from markers: ``theta(x_s, x_e, x_h)`` per sample.

    The unit vectors from shoulder to elbow and from elbow to hand fix the posture, the
    segment lengths do not enter (they are measured, :class:`MarkerAngles`). With
    ``u = (x_e - x_s) / |x_e - x_s| = -R1 e_z`` (eqs 104-106's ``l1`` terms):
    ``theta = arccos(-u_z)``, ``eta = atan2(-u_x, u_y)`` (eqs 108-109); the forearm
    direction ``f = (x_h - x_e) / |x_h - x_e|`` in the frame ``Rz(eta) Rx(theta)`` is
    ``c = (-sin zeta sin phi, cos zeta sin phi, -cos phi)``, so
    ``phi = atan2(sqrt(c_x^2 + c_y^2), -c_z)`` and ``zeta = atan2(-c_x, c_y)``: the same
    angles as eqs 108-111 on rigid segments, without their ``arccos`` of lengths.

    Parameters
    ----------
    shoulder, elbow, hand : array_like, shape (3, K) (shoulder also (3,) or (3, 1))
        Marker positions in metres, in axes with z up (gravity along -z, eq. 102) and the
        arm pointing along +y at ``eta = 0``; the shoulder is the origin of the arm.
        ``hand`` is the end of the forearm segment (wrist or hand marker).
    elbow : array_like or None
        ``None`` is refused: a hand path alone leaves the elbow's rotation about the
        shoulder-hand axis free (sec. 2.7.1).
    tol : float
        ``sin theta`` and ``sin phi`` below which a sample is flagged ``singular``.

    Returns
    -------
    MarkerAngles

    Raises
    ------
    NotDefined
        Without an elbow marker.
    ValueError
        Markers of the wrong shape, not finite, or coinciding (a zero-length segment).

    Notes
    -----
    Branch: ``theta`` and ``phi`` in ``[0, pi]`` (elbow flexion non-negative, eq. 115), so
    the angles are unique given the elbow marker; ``eta`` and ``zeta`` in ``(-pi, pi]`` at
    the first sample, then continuous along the samples (unwrapped, no ``2 pi`` jumps).
    Singular postures (``singular``): ``theta = 0`` or ``pi`` and ``phi = 0`` or ``pi``.
    """
    if elbow is None:
        raise NotDefined(
            "arm4 inverse kinematics needs an elbow marker: a hand path alone leaves the "
            "elbow free on a circle about the shoulder-hand axis at every sample (eqs "
            "108-111 need x_e and x_h). The paper's rule (sec. 2.7.1) resolves this "
            "redundancy only at the final target of a computed movement: from a known "
            "initial posture, the final posture whose geodesic is shortest (a 'redundancy' "
            "block of a discrete boundary); it does not give the postures along a "
            "measured path"
        )
    h = np.asarray(hand, dtype=float)
    if h.ndim != 2 or h.shape[0] != 3:
        raise ValueError(f"hand must have shape (3, K), got {h.shape}")
    e = np.asarray(elbow, dtype=float)
    if e.shape != h.shape:
        raise ValueError(f"elbow must have the shape of hand {h.shape}, got {e.shape}")
    s = np.asarray(shoulder, dtype=float)
    s = s.reshape(3, 1) if s.shape == (3,) else s
    if s.shape not in ((3, 1), h.shape):
        raise ValueError(f"shoulder must have shape (3,), (3, 1) or {h.shape}, got {s.shape}")
    if not (np.all(np.isfinite(s)) and np.all(np.isfinite(e)) and np.all(np.isfinite(h))):
        raise ValueError("markers must be finite (fill gaps before the inverse kinematics)")
    upper, fore = e - s, h - e
    lengths = np.stack([np.linalg.norm(upper, axis=0), np.linalg.norm(fore, axis=0)])
    if np.any(lengths == 0):
        k = int(np.flatnonzero(np.any(lengths == 0, axis=0))[0])
        raise ValueError(f"markers coincide at sample {k}: a segment has length 0")
    u, f = upper / lengths[0], fore / lengths[1]
    theta = np.arctan2(np.hypot(u[0], u[1]), -u[2])
    eta = np.arctan2(-u[0], u[1])
    ce, se, ct, st = np.cos(eta), np.sin(eta), np.cos(theta), np.sin(theta)
    g1 = -se * f[0] + ce * f[1]
    cx = ce * f[0] + se * f[1]
    cy = ct * g1 + st * f[2]
    cz = ct * f[2] - st * g1
    phi = np.arctan2(np.hypot(cx, cy), -cz)
    zeta = np.arctan2(-cx, cy)
    l1, l2 = (float(v) for v in np.median(lengths, axis=1))
    return MarkerAngles(
        q=np.stack([theta, np.unwrap(eta), np.unwrap(zeta), phi]),
        l1=l1,
        l2=l2,
        lengths=lengths,
        residual=np.hypot(lengths[0] - l1, lengths[1] - l2),
        singular=(np.sin(theta) < tol) | (np.sin(phi) < tol),
    )


def torque_expr(
    q: Sequence[sp.Expr],
    dq: Sequence[sp.Expr],
    ddq: Sequence[sp.Expr],
    spec: Arm4Spec = TABLE6,
    g: float = 0.0,
) -> list[sp.Expr]:
    """Symbolic joint torques of the Lagrangian ``T - V`` (eqs 87, 102).

    ``tau_i = d/dt dT/dtheta'_i - dT/dtheta_i + dV/dtheta_i``
    (:func:`~solver.formulation.models.base.lagrangian_torques`), i.e.
    ``M theta'' + C theta' + N`` with ``M`` of eq. 96, ``C`` of eq. 100 and ``N = dV/dtheta``
    (eq. 99 with the potential). Generalized forces conjugate to the z-x-z angles and the
    elbow angle: ``tau1`` (elevation theta), ``tau2`` (azimuth eta), ``tau3`` (humeral
    rotation zeta), ``tau4`` (elbow phi), N m.

    Parameters
    ----------
    q, dq, ddq : sequence of 4 sympy.Expr
    spec : Arm4Spec
    g : float
        Gravitational acceleration along -z, m/s^2; 0 (no potential term) for movements
        without gravity.

    Returns
    -------
    list of 4 sympy.Expr
    """
    c = constants(spec)
    return lagrangian_torques(
        lambda x, v: _kinetic(x, v, c, sp),
        (lambda x: _potential(x, spec, g, sp)) if g != 0 else None,
        q,
        dq,
        ddq,
    )


def admissible(
    q: ArrayLike,
    zeta_ext: float = -np.pi / 2,
    zeta_int: float = np.pi / 2,
) -> np.ndarray:
    """Biomechanically admissible configurations (eqs 112-115).

    Parameters
    ----------
    q : array_like, shape (4, ...)
        Joint angles in radians.
    zeta_ext, zeta_int : float
        Limits of external and internal humeral rotation (rad). The paper's limits are
        experimental functions of the upper-arm direction (Wang et al. 1998) that it does
        not give; here they are constants.

    Returns
    -------
    ndarray of bool, shape (...)
        ``0 <= theta <= pi``, ``-3 pi/4 <= eta <= pi/3``, ``zeta_ext <= zeta <= zeta_int``
        and ``0 < phi < pi``.
    """
    th, eta, ze, ph = _as_float(q, "q", 4)
    ok: np.ndarray = (
        (th >= 0)
        & (th <= np.pi)
        & (eta >= ETA_RANGE[0])
        & (eta <= ETA_RANGE[1])
        & (ze >= zeta_ext)
        & (ze <= zeta_int)
        & (ph > 0)
        & (ph < np.pi)
    )
    return ok


# --- the model registry's entry ----------------------------------------------------------


class Arm4Model(Model[Arm4Spec]):
    """The four-DOF arm as a :class:`~solver.formulation.models.base.Model`."""

    type = "arm4"
    title = "four-DOF arm (shoulder and elbow)"
    spec = Arm4Spec
    hand_names = ("x", "y", "z")
    boundary = ("discrete",)
    descriptions = {
        "l1": "upper-arm length",
        "l2": "forearm length",
        "m1": "upper-arm mass",
        "m2": "forearm mass",
        "r1": "shoulder to upper-arm centre of mass",
        "r2": "elbow to forearm centre of mass",
        "I1x": "upper-arm moment of inertia about a transverse axis",
        "I1z": "upper-arm moment of inertia about its long axis",
        "I2x": "forearm moment of inertia about a transverse axis",
        "I2z": "forearm moment of inertia about its long axis",
        "anthropometry": "the subject (body mass, height, sex) the parameters not given are "
        "scaled to (de Leva 1996)",
    }

    def coordinates(self, spec: Arm4Spec) -> tuple[str, ...]:
        return ("theta", "eta", "zeta", "phi")

    def hand_expr(self, spec: Arm4Spec, q: Sequence[sp.Expr]) -> list[sp.Expr]:
        return forward_kinematics_expr(q, spec)

    def hand(self, spec: Arm4Spec, q: np.ndarray) -> np.ndarray:
        return forward_kinematics(q, spec)

    def chain(self, spec: Arm4Spec, q: np.ndarray) -> np.ndarray:
        """Shoulder (the origin), elbow (:func:`elbow_position`) and hand."""
        elbow = elbow_position(q, spec)
        return np.stack([np.zeros_like(elbow), elbow, forward_kinematics(q, spec)])

    def inverse_kinematics(self, spec: Arm4Spec, hand: np.ndarray) -> np.ndarray:
        raise NotDefined(
            "the arm4 model is redundant (a circle of elbow positions reaches each hand "
            "target, eqs 108-111): a hand target is the final target of a discrete boundary "
            "with a 'redundancy' block (sec. 2.7.1); the joint angles of a recorded hand "
            "need its shoulder and elbow markers too (marker_angles: upload the markers "
            "with model arm4)"
        )

    def kinetic_energy_expr(
        self, spec: Arm4Spec, q: Sequence[sp.Expr], dq: Sequence[sp.Expr]
    ) -> sp.Expr:
        return kinetic_energy_expr(q, dq, spec)

    def potential_expr(self, spec: Arm4Spec, q: Sequence[sp.Expr], g: float) -> sp.Expr:
        return potential_expr(q, spec, g)

    def torque_expr(
        self,
        spec: Any,
        q: Sequence[sp.Expr],
        dq: Sequence[sp.Expr],
        ddq: Sequence[sp.Expr],
        viscosity: np.ndarray,
        g: float,
    ) -> list[sp.Expr]:
        tau = torque_expr(q, dq, ddq, spec, g)
        return [
            t + sp.Add(*[float(b) * v for b, v in zip(row, dq, strict=True) if b != 0])
            for t, row in zip(tau, viscosity, strict=True)
        ]

    def default_viscosity(self, spec: Any, plane: str) -> np.ndarray:
        """None: the paper gives no joint viscosity for the four-DOF arm."""
        return np.zeros((4, 4))


MODEL = Arm4Model()
