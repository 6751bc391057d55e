"""A five-bar master and geared stages as one compound plant (eq. (13)): the controller's model,
the handle task of the x-y teleoperator of Sec. III-E (``bilateral-xy``); its actuation is
:class:`~slidingmodes.control.constrained_actuation.TeleoperatorActuation`.

The compound plant's coordinates are q = [q_fivebar (4), x_s, y_s]: the five-bar's constrained
model (P = N_phi M^-1, eq. (16)) and the stages' masses side by side, the handle point P(q) as a
task.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..core.model import Context, ControlModel, ModelState, TaskEval, TaskMap
from ..core.types import FloatArray
from .five_bar import ConstrainedRigidBodyModel, FiveBarPlant, PlanarFramePosition, inverse_kinematics


def handle_inertia_range(mass_scale: float = 1.0, radius: float = 0.0,
                         n: int = 16) -> tuple[float, float]:
    """Smallest and largest eigenvalue [kg] of the nominal handle inertia
    Lambda = (J_P N_phi M^-1 J_P^T)^-1 over the operator's circle of ``radius`` [m] from home
    (n points; radius 0: at home). The handle of the five-bar is heavier across the circle than
    at home (0.29 -> 0.35 kg for the 4 mm circle)."""
    plant = FiveBarPlant()
    model = plant.nominal_model(mass_scale=mass_scale)
    q0, v0, _ = plant.initial_state()
    home = plant.handle_position(q0[[0, 2]])
    lo, hi = math.inf, 0.0
    for th in np.linspace(0.0, 2.0 * math.pi, n, endpoint=False):
        P = home + radius * np.array([math.sin(th), 1.0 - math.cos(th)])
        q = plant.closed_configuration(inverse_kinematics(P))
        ms = model.evaluate(q, v0)
        J = model.frame_jacobian(ms, model.frame_id("handle"))[:2]
        lam = np.linalg.eigvalsh(np.linalg.inv(J @ ms.P @ J.T))
        lo, hi = min(lo, float(lam[0])), max(hi, float(lam[-1]))
    return lo, hi


class TeleoperatorModel(ControlModel):
    """The controller's model of the compound plant: the five-bar's constrained model
    (P = N_phi M^-1, a0 = -J~_phi J_phi' v, eq. (16)) and the stages' masses side by side.

    The returned state shares the five-bar state's Pinocchio ``data`` and ``cache`` (its frame
    queries stay valid); q = [q_fivebar (4), x_s, y_s].
    """

    def __init__(self, master: ConstrainedRigidBodyModel, slave_masses: ArrayLike) -> None:
        self.master = master
        self.ms_ = np.asarray(slave_masses, dtype=float)
        self.nm = master.nv
        self.nq = self.nv = self.nm + self.ms_.size

    # the five-bar's Pinocchio model and Data (what the compiled step reads: engine.constrained_step)
    @property
    def pin_model(self) -> Any:
        return self.master.pin_model

    @property
    def data(self) -> Any:
        return self.master.data

    @property
    def feedforward(self) -> str:
        return self.master.feedforward

    @property
    def _pin(self) -> Any:
        return self.master._pin

    def evaluate(self, q: FloatArray, v: FloatArray) -> ModelState:
        nm = self.nm
        st = self.master.evaluate(q[:nm], v[:nm])
        n = self.nv
        M = np.zeros((n, n))
        P = np.zeros((n, n))
        M[:nm, :nm] = st.M
        P[:nm, :nm] = st.P
        idx = np.arange(nm, n)
        M[idx, idx] = self.ms_
        P[idx, idx] = 1.0 / self.ms_
        z = np.zeros(n - nm)
        return ModelState(M, P, np.concatenate([st.n, z]), np.concatenate([st.a0, z]), q, v,
                          data=st.data, cache=st.cache)


class HandleTask(TaskMap):
    """The handle point P(q) (world x, y) [m] of the five-bar inside the compound plant: the
    five-bar's frame task with its Jacobian padded to the compound nv (zeros on the stages)."""

    unit = "m"

    def __init__(self, master_model: ConstrainedRigidBodyModel, nv: int) -> None:
        self.inner = PlanarFramePosition(master_model, "handle")
        self.nm = master_model.nv
        self.nv = nv
        self.dim = 2

    def compute(self, ctx: Context) -> TaskEval:
        te = self.inner.at(ctx.model)
        J = np.zeros((2, self.nv))
        J[:, : self.nm] = te.J
        return TaskEval(te.x, J, te.Jdot_v)
