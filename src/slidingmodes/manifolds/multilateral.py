"""Multilateral coupling: N >= 2 devices tied by manifolds of the bilateral kind (Sec. III-E).

Devices are ordered masters first, then slaves: q = [x_m1 .. x_mM, x_s1 .. x_sS], N = M + S,
M = diag(m_i). Master i carries a weight w_i (sum w_i = 1). The couplings, in the consistent
formulation of the pair (physics notes D.2) generalized:

* position, one per slave j: every slave follows the weighted master combination
  ``zeta_j = sum_i w_i x_mi - alpha x_sj -> 0`` (:class:`~.bilateral.PositionCoupling`);
* force, one per master i: master i feels its share of the total environment force
  ``zeta_F,i = F_h,i - w_i beta sum_j F_e,j -> 0`` set at the acceleration level,
  ``sigma_F,i = (x_mi' + gamma mean_j x_sj') - K_F Integral(zeta_F,i - B_v x_mi') dt``
  (:class:`~.bilateral.ForceCoupling`).

For M = S = 1 this is exactly the bilateral pair. "Two masters sharing one slave" (M = 2, S = 1):
the slave goes to (w_1 x_m1 + w_2 x_m2)/alpha and the operators feel w_1 beta F_e and w_2 beta F_e.
"One master driving two slaves" (M = 1, S = 2): both slaves follow x_m/alpha, the operator feels
beta (F_e1 + F_e2). With beta = 1 the couplings conserve power: sum_i F_h,i x_mi' =
beta sum_j F_e,j alpha x_sj' on the manifolds.

The stacked Jacobian is the N x N modal matrix A (:func:`modal_matrix`); the controller's
hierarchy solves (A P A^T) f = target, i.e. q'' = A^-1 target (:func:`modal_forces` is the explicit
map, M A^-1 target). On the manifolds each master behaves as a virtual tool
M_v x_mi'' + B_v x_mi' = zeta_F,i + ... with M_v = (1 + gamma/alpha)/K_F when M = 1; with several
masters gamma must be 0 (each master's virtual tool is then its own, M_v = 1/K_F).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..core.types import FloatArray
from ..errors import ParameterError
from .base import Manifold
from .bilateral import ForceCoupling, PositionCoupling


@dataclass(frozen=True)
class Topology:
    """Who is coupled to whom: M masters (weights w, sum 1) and S slaves, N = M + S >= 2.

    Device names: masters ``m`` (M = 1) or ``m1 .. mM``; slaves ``s`` or ``s1 .. sS``. The force
    signals are ``F_h<suffix>`` (operator on master) and ``F_e<suffix>`` (slave on environment),
    suffix = the name without its first letter.

    Args:
        n_masters: M >= 1. n_slaves: S >= 1.
        weights: w, shape (M,), each > 0, summing to 1 (default: equal shares).
    """

    n_masters: int
    n_slaves: int
    weights: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if self.n_masters < 1:
            raise ParameterError("n_masters", self.n_masters, "at least one master")
        if self.n_slaves < 1:
            raise ParameterError("n_slaves", self.n_slaves, "at least one slave")
        w = self.weights or tuple([1.0 / self.n_masters] * self.n_masters)
        if len(w) != self.n_masters or any(not (x > 0) or not math.isfinite(x) for x in w):
            raise ParameterError("weights", list(self.weights),
                                 f"{self.n_masters} master weights > 0 summing to 1")
        if abs(sum(w) - 1.0) > 1e-9:
            raise ParameterError("weights", list(w), "master weights summing to 1")
        object.__setattr__(self, "weights", tuple(float(x) for x in w))

    @property
    def n(self) -> int:
        return self.n_masters + self.n_slaves

    @property
    def masters(self) -> list[str]:
        return ["m"] if self.n_masters == 1 else [f"m{i + 1}" for i in range(self.n_masters)]

    @property
    def slaves(self) -> list[str]:
        return ["s"] if self.n_slaves == 1 else [f"s{j + 1}" for j in range(self.n_slaves)]

    @property
    def devices(self) -> list[str]:
        return self.masters + self.slaves

    def operator_force(self, i: int) -> str:
        """Signal name of the force of operator i on master i."""
        return "F_h" + self.masters[i][1:]

    def environment_force(self, j: int) -> str:
        """Signal name of the force of slave j on its environment."""
        return "F_e" + self.slaves[j][1:]


def modal_matrix(top: Topology, alpha: float, gamma: float) -> FloatArray:
    """The N x N matrix A of sigma' = A M^-1 f + d (position rows first, then force rows).

    Raises :class:`ParameterError` when A is singular (alpha + gamma = 0 for M = 1) or when
    gamma != 0 with several masters.
    """
    if not (alpha > 0) or not math.isfinite(alpha):
        raise ParameterError("alpha", alpha, "position scaling alpha > 0")
    if top.n_masters > 1 and gamma != 0.0:
        raise ParameterError("gamma", gamma, "gamma = 0 with several masters (each master's "
                             "virtual tool is its own)")
    M, S = top.n_masters, top.n_slaves
    w = np.asarray(top.weights)
    A = np.zeros((top.n, top.n))
    for j in range(S):
        A[j, :M] = w
        A[j, M + j] = -alpha
    for i in range(M):
        A[S + i, i] = 1.0
        A[S + i, M:] = gamma / S
    s = np.linalg.svd(A, compute_uv=False)
    if not math.isfinite(gamma) or s[-1] <= 1e-9 * s[0]:
        raise ParameterError(
            "gamma", gamma, f"gamma != -alpha = {-alpha:g}: the modal map is singular "
            f"(smallest singular value of A {s[-1]:.2e})")
    return A


def modal_forces(A: FloatArray, masses: ArrayLike, modal_acc: ArrayLike) -> FloatArray:
    """Device forces f = M A^-1 (modal accelerations) [N] (the explicit N x N map).

    Args:
        A: modal matrix (N, N). masses: m_i [kg], shape (N,). modal_acc: [m/s^2], shape (N,).
    """
    m = np.asarray(masses, dtype=float)
    return np.asarray(m * np.linalg.solve(A, np.asarray(modal_acc, dtype=float)), dtype=float)


def coupled_manifolds(
    top: Topology,
    alpha: float,
    beta: float,
    *,
    gamma: float = 0.0,
    C_x: float,
    M_v: float,
    B_v: float,
) -> list[Manifold]:
    """The N coupling manifolds (position rows first, then force rows), for ONE level.

    Args:
        top: the topology. alpha: position scaling [1] > 0. beta: force scaling [1] > 0.
        gamma: slave weight of the force modes [1] (0 with several masters).
        C_x: position slope [1/s] > 0. M_v: virtual tool mass [kg] > 0.
        B_v: virtual tool damping [N s/m] >= 0.
    """
    A = modal_matrix(top, alpha, gamma)
    if not (beta > 0) or not math.isfinite(beta):
        raise ParameterError("beta", beta, "force scaling beta > 0")
    if not (M_v > 0) or not math.isfinite(M_v):
        raise ParameterError("M_v", M_v, "virtual tool mass M_v > 0 [kg]")
    S = top.n_slaves
    K_F = (1.0 + gamma / alpha) / M_v
    out: list[Manifold] = []
    for j, sname in enumerate(top.slaves):
        out.append(PositionCoupling(A[j], C_x, name=f"x{sname[1:]}"))
    env: Sequence[str] = [top.environment_force(j) for j in range(S)]
    for i, mname in enumerate(top.masters):
        wi = top.weights[i]
        forces = [(top.operator_force(i), 1.0)] + [(e, -wi * beta) for e in env]
        out.append(ForceCoupling(A[S + i], forces, K_F, B_v, i, name=f"F{mname[1:]}"))
    return out
