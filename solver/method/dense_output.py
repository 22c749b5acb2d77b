"""Dense output of the shooting trajectory: DOP853's continuous extension from the nodes.

The converged trajectory of multiple shooting (eq. 41) is the fixed-step DOP853 flow from
the node states. One pass over all intervals records the state at every substep point;
one batched extended step per substep (the 12 stages, the FSAL stage and the 3 extra
stages of Dormand and Prince's 7th-order interpolant) gives the interpolation polynomial
of every substep. Sampling the trajectory at any set of times is then a polynomial
evaluation, instead of re-integrating the flow for every sample set.

References
----------
Hairer E, Norsett SP, Wanner G (1993) Solving ordinary differential equations I, sec. II.6
(dense output of DOP853). SciPy's ``Dop853DenseOutput`` uses the same coefficients.
"""

from __future__ import annotations

from typing import cast

import numpy as np

from solver.derivation.euler_lagrange import CompiledLagrangian
from solver.method import dop853 as _dop
from solver.method.shooting import flow

__all__ = ["DenseFlow"]

_STAGES = _dop.N_STAGES
_EXTENDED = _dop.N_STAGES_EXTENDED
_CHECKS = (0.2, 0.5, 0.8)


class DenseFlow:
    """Continuous extension of the fixed-step DOP853 flow from the shooting nodes.

    Parameters
    ----------
    lagrangian : CompiledLagrangian
    times : ndarray, shape (p + 1,)
        Node times ``t_0 = 0 < ... < t_p = T``.
    nodes : ndarray, shape (p + 1, D)
        Node states ``s_k``.
    substeps : int
        DOP853 steps per interval (as in :func:`solver.method.shooting.flow`).

    Notes
    -----
    On substep ``[t_j, t_j + dt]`` with ``x = (t - t_j)/dt`` the state is the polynomial
    ``y_j + x (F_0 + (1 - x)(F_1 + x (F_2 + ...)))`` of degree 7 whose coefficients ``F``
    are built from the stages as in SciPy's ``DOP853._dense_output_impl``. The polynomial
    matches the discrete flow at both ends of every substep.
    """

    def __init__(
        self, lagrangian: CompiledLagrangian, times: np.ndarray, nodes: np.ndarray, substeps: int
    ) -> None:
        p = len(times) - 1
        h = np.diff(times)
        _, _, _, states = flow(lagrangian, times[:-1], h, nodes[:-1].T, substeps, False, dense=True)
        assert states is not None  # asked for
        dim = nodes.shape[1]
        dt = np.tile(h / substeps, substeps)  # (substeps * p,), substep-major
        t_old = (
            times[:-1][None, :] + np.arange(substeps)[:, None] * (h / substeps)[None, :]
        ).ravel()
        y_old = np.moveaxis(states[:-1], 1, 0).reshape(dim, substeps * p)
        y_new = np.moveaxis(states[1:], 1, 0).reshape(dim, substeps * p)
        k = np.empty((_EXTENDED, dim, substeps * p))
        for i in range(_EXTENDED):
            if i == _STAGES:
                yi = y_new
            else:
                yi = (
                    y_old + dt * np.tensordot(_dop.A_EXTENDED[i, :i], k[:i], axes=1) if i else y_old
                )
            k[i] = lagrangian.rhs(
                t_old + _dop.C_EXTENDED[i] * dt if i != _STAGES else t_old + dt, yi, False
            )[0]
        delta = y_new - y_old
        coef = np.empty((_dop.INTERPOLATOR_POWER, dim, substeps * p))
        coef[0] = delta
        coef[1] = dt * k[0] - delta
        coef[2] = 2.0 * delta - dt * (k[_STAGES] + k[0])
        coef[3:] = dt * np.tensordot(_dop.D, k, axes=1)
        order = np.argsort(t_old, kind="stable")
        self.t_old, self.dt = t_old[order], dt[order]
        self.y_old, self.coef = y_old[:, order], coef[:, :, order]

    def interpolation_error(self, lagrangian: CompiledLagrangian, components: int) -> float:
        """Max error of the interpolant inside the substeps, first ``components`` of y.

        Checked at the fractions 0.2, 0.5 and 0.8 of every substep (the error of the
        7th-order interpolant is not symmetric); the reference is one DOP853 step of that
        length from the substep start.
        """
        worst = 0.0
        for x in _CHECKS:
            y_ref, _, _, _ = flow(lagrangian, self.t_old, x * self.dt, self.y_old, 1, False)
            y = self(self.t_old + x * self.dt)
            worst = max(worst, float(np.max(np.abs(y - y_ref)[:components])))
        return worst

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """Canonical states at times ``t`` in ``[0, T]``; shape (D, K)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        j = np.clip(np.searchsorted(self.t_old, t, side="right") - 1, 0, len(self.t_old) - 1)
        x = (t - self.t_old[j]) / self.dt[j]
        y = np.zeros((self.coef.shape[1], t.size))
        for i, f in enumerate(self.coef[::-1, :, j]):
            y += f
            y *= x if i % 2 == 0 else 1.0 - x
        return cast("np.ndarray", y + self.y_old[:, j])
