"""Strict priority of levels through the dynamically consistent pseudo-inverse (eqs. (23), (29), (36)).

Each level i asks its sliding variable for ``sigma_i' = target_i`` (target = -d_hat - Psi(sigma)).
With the model's accelerations q'' = P (tau - n) + a0 the torque enters as ``J_i P tau``. Levels
are solved from the highest priority down; level i acts only through the torque columns
``C_i = N_{<i}^T J_i^T`` that cannot disturb the levels above (J_j P N_{<i}^T = 0 for j < i):

    A_i  = J_i P C_i                     (= (J_i N_{<i}) M^-1 (J_i N_{<i})^T, the projected
                                            operational-space inverse inertia Lambda_i^-1)
    f_i  = A_i^-1 (target_i - J_i P tau_{<i})
    tau += C_i f_i
    N_{<=i}^T = N_{<i}^T - C_i A_i^-1 J_i P N_{<i}^T

For one level and P = M^-1 this is tau = J^T Lambda (target - J M^-1 tau_0...) of eq. (29); with a
physical constraint in P (P = N_phi M^-1) it is eq. (36) with J_T = J_xT N_phi. The lowest level
may be a posture (joint tracking, all of q).

Rank loss: A_i is symmetric positive semi-definite. When its smallest eigenvalues fall below
``rank_tol`` times the scale of the unprojected J_i P J_i^T (a singular configuration, or a task
that conflicts with a higher level) the level is solved with a damped inverse ``s / (s^2 + mu^2)``
(mu = ``damping`` x that scale) and only its well-conditioned directions are removed from the
null space. The levels above stay exact by construction (C_i lies in their null space). The
number of lost directions is reported per level.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.types import FloatArray


@dataclass
class LevelSolution:
    """What one level contributed: its force f (k,), the torque C f (nv,), the lost rank."""

    f: FloatArray
    tau: FloatArray
    rank_loss: int
    min_eig_ratio: float


@dataclass
class HierarchySolution:
    """The total torque (nv,), per-level solutions and the null-space projector left over."""

    tau: FloatArray
    levels: list[LevelSolution]
    Nt: FloatArray | None


def solve_hierarchy(
    P: FloatArray,
    Js: list[FloatArray],
    targets: list[FloatArray],
    *,
    rank_tol: float = 1e-8,
    damping: float = 1e-4,
    projector: bool = True,
) -> HierarchySolution:
    """Solve the strict hierarchy (see module docstring).

    Args:
        P: effective inverse inertia, shape (nv, nv), symmetric positive semi-definite.
        Js: per-level Jacobians d sigma_i / d v, shapes (k_i, nv), highest priority first.
        targets: per-level desired sigma_i' contributions of the torque, shapes (k_i,).
        rank_tol: relative eigenvalue threshold below which a direction counts as lost.
        damping: damping mu relative to the largest eigenvalue on a rank-deficient level.
        projector: also return the null-space projector left below the last level (``Nt``);
            when False it is only formed between levels and ``Nt`` is None.
    """
    nv = P.shape[0]
    tau = np.zeros(nv)
    Nt: FloatArray | None = None  # None stands for the identity (no level above)
    sols: list[LevelSolution] = []
    for J, target in zip(Js, targets):
        C = J.T if Nt is None else Nt @ J.T
        JP = J @ P
        A = JP @ C
        r = target - JP @ tau
        k = A.shape[0]
        # reference scale: the unprojected J P J^T (its trace bounds its largest eigenvalue), so
        # that a level wiped out by the projection, or singular by itself, counts as rank loss
        scale = max(float(np.einsum("ij,ij->", JP, J)), 1e-300)
        mu = damping * scale
        if k == 1:  # scalar level: no eigen-decomposition needed
            a = float(A[0, 0])
            ratio = a / scale
            lost = int(a <= rank_tol * scale)
            if lost:
                f = r * (a / (a * a + mu * mu)) if a > 0 else np.zeros(1)
                Ainv_proj = np.zeros((1, 1))
            else:
                f = r / a
                Ainv_proj = np.array([[1.0 / a]])
        else:
            A = 0.5 * (A + A.T)
            s, U = np.linalg.eigh(A)
            keep = s > rank_tol * scale
            lost = int(k - np.count_nonzero(keep))
            ratio = float(s[0] / scale)
            Ur = U.T @ r
            if lost == 0:
                f = U @ (Ur / s)
                Ainv_proj = (U / s) @ U.T
            else:
                sp = np.maximum(s, 0.0)
                f = U @ (Ur * sp / (sp * sp + mu * mu))
                Uk = U[:, keep]
                Ainv_proj = (Uk / s[keep]) @ Uk.T
        tau_i = C @ f
        tau = tau + tau_i
        sols.append(LevelSolution(f, tau_i, lost, ratio))
        if projector or len(sols) < len(Js):
            # N_{<=i}^T = N_{<i}^T - C Ainv J P N_{<i}^T
            Nprev = np.eye(nv) if Nt is None else Nt
            Nt = Nprev - C @ (Ainv_proj @ (JP @ Nprev))
    return HierarchySolution(tau, sols, Nt)
