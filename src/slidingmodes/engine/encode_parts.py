"""Encoders of the controller-wide parts: the model, the estimator, the actuation and its bound.
Each writes its codes and parameters into the program's header (:mod:`.layout` ``H_*`` / ``F_*``)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..control.actuation import DirectActuation, GainActuation
from ..control.constrained_actuation import ConstrainedActuation, TeleoperatorActuation
from ..control.estimators import (
    DisturbanceObserver,
    EquivalentControlEstimate,
    ExactModel,
    NoEstimate,
)
from ..control.saturation import ClipSaturation, NormSaturation, NoSaturation
from ..plants.compound import TeleoperatorModel
from ..plants.five_bar import ConstrainedRigidBodyModel
from ..plants.models import ConstantInertiaModel, LinearForce
from ..plants.rigid_body import RigidBodyModel
from . import layout as K
from .constrained_model import block_offsets
from .registry import ACTUATIONS, ESTIMATORS, MODELS, SATURATIONS, Encoding

# ---- models --------------------------------------------------------------------------------------


def _rigid_check(model: RigidBodyModel, path: str, controller: Any) -> str | None:
    if controller.velocity_signal is None and model.nq != model.nv:
        return "a differenced velocity on a configuration space with nq != nv"
    return None


@MODELS.encodes(RigidBodyModel, check=_rigid_check)
def _rigid(model: RigidBodyModel, enc: Encoding) -> None:
    """M, b + g and the kinematics read from Pinocchio's Data (:mod:`.step` binds it)."""
    enc.i[K.H_MODEL] = K.MODEL_PINOCCHIO
    enc.i[K.H_NQ] = model.nq
    enc.i[K.H_FF] = {"full": K.FF_FULL, "gravity": K.FF_GRAVITY, "none": K.FF_NONE}[
        model.feedforward]
    enc.i[K.H_F_MODEL] = enc.zeros(0)


def _constrained_check(model: ConstrainedRigidBodyModel, path: str, controller: Any) -> str | None:
    if model.nq != model.nv:
        return "model: a ConstrainedRigidBodyModel with nq != nv"
    if model.m != 2:
        return f"model: a constraint of dimension {model.m} (the compiled L is 2 x 2)"
    if type(controller).__name__ != "SlidingModeController":
        return (f"model: a ConstrainedRigidBodyModel under a {type(controller).__name__} (its "
                "limits' torque box assumes P = M^-1)")
    if len(controller.levels) > 1:
        return ("model: a ConstrainedRigidBodyModel under more than one level (the compiled "
                "hierarchy forms a lower level's torque as M P N^T J^T, which needs P = M^-1)")
    return None


@MODELS.encodes(ConstrainedRigidBodyModel, check=_constrained_check)
def _constrained(model: ConstrainedRigidBodyModel, enc: Encoding) -> None:
    """The rigid-body model's terms, then P = N_phi M^-1 and a0 from the loop closure's two
    tip frames (:mod:`.constrained_model`; the frame rows are read from the same Data)."""
    _constrained_block(model, enc)


def _constrained_block(model: ConstrainedRigidBodyModel, enc: Encoding) -> list[int]:
    """The constrained block of ``model`` on its own nv velocities (the program's, or the
    first of a compound model's); returns the block (written at ``H_CONSTRAINED``)."""
    _rigid(model, enc)
    enc.i[K.H_MODEL] = K.MODEL_CONSTRAINED
    m, nv = model.m, model.nv
    block = [0] * K.CB_W
    block[K.CB_FA] = enc.frame_row(model.constraint.a.fid)
    block[K.CB_FB] = enc.frame_row(model.constraint.b.fid)
    block[K.CB_M] = m
    block[K.CB_NM] = nv
    block[K.CB_F] = len(enc.f)
    enc.zeros(block_offsets(0, m, nv)[-1])
    enc.i[K.H_CONSTRAINED] = enc.ints(block)
    return block


def _teleoperator_check(model: TeleoperatorModel, path: str, controller: Any) -> str | None:
    if type(model.master) is not ConstrainedRigidBodyModel:
        return f"model: a TeleoperatorModel on a {type(model.master).__name__}"
    if model.master.feedforward == "gravity":
        return "model: a TeleoperatorModel with the gravity feedforward"
    return _constrained_check(model.master, path, controller)


@MODELS.encodes(TeleoperatorModel, check=_teleoperator_check)
def _teleoperator(model: TeleoperatorModel, enc: Encoding) -> None:
    """The five-bar's constrained block on the first nm velocities and the other velocities'
    masses (M, P padded by :mod:`.constrained_model`: the compound model's M, P, n, a0)."""
    _constrained_block(model.master, enc)
    enc.i[K.H_NQ] = model.nq
    cb = enc.i[K.H_CONSTRAINED]
    enc.i[cb + K.CB_F_MASS] = enc.floats(model.ms_)


def _matrix(value: Any, nv: int) -> np.ndarray[Any, Any] | None:
    """LinearForce's K or B as the (nv, nv) matrix it multiplies with (None: another shape)."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 2:
        return a if a.shape == (nv, nv) else None
    if a.ndim == 0 or a.size in (1, nv):
        return np.diag(np.broadcast_to(a.reshape(-1), (nv,)))
    return None


def _constant_check(model: ConstantInertiaModel, path: str, controller: Any) -> str | None:
    kf = model.known_force
    if kf is None:
        return None
    if type(kf) is not LinearForce:
        return f"model: the known force is a {type(kf).__name__} (None or LinearForce)"
    if _matrix(kf.K, model.nv) is None or _matrix(kf.B, model.nv) is None:
        return "model: a LinearForce whose K or B is neither a scalar nor (nv, nv)"
    return None


@MODELS.encodes(ConstantInertiaModel, check=_constant_check)
def _constant(model: ConstantInertiaModel, enc: Encoding) -> None:
    """M and P = M^-1 as the model stores them; the known force's K and B (n = K q + B v)."""
    nv = model.nv
    enc.i[K.H_MODEL] = K.MODEL_CONSTANT
    enc.i[K.H_NQ] = nv
    enc.i[K.H_FF] = K.FF_FULL
    kf = model.known_force
    enc.i[K.H_KNOWN] = int(kf is not None)
    zero = np.zeros((nv, nv))
    Km: np.ndarray[Any, Any] | None = zero
    Bm: np.ndarray[Any, Any] | None = zero
    if isinstance(kf, LinearForce):  # (checked: None or a LinearForce of matching shapes)
        Km = _matrix(kf.K, nv)
        Bm = _matrix(kf.B, nv)
    enc.i[K.H_F_MODEL] = enc.floats(np.concatenate(
        [model.M.ravel(), model.Minv.ravel(), np.ravel(zero if Km is None else Km),
         np.ravel(zero if Bm is None else Bm)]))


# ---- estimators ------------------------------------------------------------------------------


def _estimator(enc: Encoding, code: int, feedforward: bool, drift: bool, g: float) -> None:
    enc.i[K.H_EST] = code
    enc.i[K.H_EST_FF] = int(feedforward)
    enc.i[K.H_EST_DRIFT] = int(drift)
    enc.f[K.F_EST_G] = g


@ESTIMATORS.encodes(ExactModel)
def _exact(est: ExactModel, enc: Encoding) -> None:
    _estimator(enc, K.EST_EXACT, False, False, math.inf)


@ESTIMATORS.encodes(NoEstimate)
def _none(est: NoEstimate, enc: Encoding) -> None:
    _estimator(enc, K.EST_NONE, False, False, math.inf)


@ESTIMATORS.encodes(EquivalentControlEstimate)
def _equivalent(est: EquivalentControlEstimate, enc: Encoding) -> None:
    _estimator(enc, K.EST_EQUIVALENT, bool(est.feedforward), bool(est.include_drift),
               float(est.g))


@ESTIMATORS.encodes(DisturbanceObserver)
def _dob(est: DisturbanceObserver, enc: Encoding) -> None:
    _estimator(enc, K.EST_DOB, bool(est.feedforward), False, float(est.g))


# ---- actuation and bounds ----------------------------------------------------------------------


@ACTUATIONS.encodes(DirectActuation)
def _direct(act: DirectActuation, enc: Encoding) -> None:
    enc.i[K.H_ACT] = K.ACT_DIRECT
    enc.i[K.H_F_GAIN] = enc.floats(np.ones(enc.nv))


def _gain_check(act: GainActuation, path: str, controller: Any) -> str | None:
    if act.gain.size not in (1, controller.nv):
        return f"a GainActuation with {act.gain.size} gains for nv = {controller.nv}"
    return None


@ACTUATIONS.encodes(GainActuation, check=_gain_check)
def _gain(act: GainActuation, enc: Encoding) -> None:
    enc.i[K.H_ACT] = K.ACT_GAIN
    enc.i[K.H_F_GAIN] = enc.floats(np.broadcast_to(act.gain, (enc.nv,)))


def _constrained_act_check(act: ConstrainedActuation, path: str, controller: Any) -> str | None:
    if act.model is not controller.model:
        return f"{path}: a ConstrainedActuation on another model than the controller's"
    if len(controller.command_names(controller.nv)) != act.n_a:
        return (f"{path}: a ConstrainedActuation whose controller does not name its {act.n_a} "
                "commands (command_names)")
    return None


@ACTUATIONS.encodes(ConstrainedActuation, check=_constrained_act_check)
def _constrained_act(act: ConstrainedActuation, enc: Encoding) -> None:
    """tau_a = S_a (tau + J_phi^T mu) and the applied S_a^T tau_a (:mod:`.constrained_model`):
    n_a commands, the actuated and passive indices in the model's block."""
    enc.i[K.H_ACT] = K.ACT_CONSTRAINED
    enc.i[K.H_F_GAIN] = enc.floats(np.ones(enc.nv))
    enc.i[K.H_NU] = act.n_a
    cb = enc.i[K.H_CONSTRAINED]
    enc.i[cb + K.CB_NA] = act.n_a
    enc.i[cb + K.CB_O_ACT] = enc.ints([*act.actuated, *act.passive])


def _teleoperator_act_check(act: TeleoperatorActuation, path: str,
                            controller: Any) -> str | None:
    model = controller.model
    if type(model) is not TeleoperatorModel or act.master.model is not model.master:
        return f"{path}: a TeleoperatorActuation on another model than the controller's"
    if type(act.master) is not ConstrainedActuation:
        return f"{path}: a TeleoperatorActuation of a {type(act.master).__name__}"
    n = act.master.n_a + model.nv - model.nm
    if len(controller.command_names(controller.nv)) != n:
        return (f"{path}: a TeleoperatorActuation whose controller does not name its {n} "
                "commands (command_names)")
    return None


@ACTUATIONS.encodes(TeleoperatorActuation, check=_teleoperator_act_check)
def _teleoperator_act(act: TeleoperatorActuation, enc: Encoding) -> None:
    """The five-bar's ConstrainedActuation on its nm velocities, then the other velocities'
    forces as the last nv - nm commands (:mod:`.constrained_model`)."""
    _constrained_act(act.master, enc)
    enc.i[K.H_NU] = act.master.n_a + enc.nv - act.nm


def _n_commands(enc: Encoding, n_u: int) -> int:
    """The commands a bound acts on: the actuation's (a ConstrainedActuation's n_a, a
    TeleoperatorActuation's n_a + nv - nm) or n_u."""
    return int(enc.i[K.H_NU]) if enc.i[K.H_ACT] == K.ACT_CONSTRAINED else n_u


@SATURATIONS.encodes(NoSaturation)
def _no_bound(sat: NoSaturation, enc: Encoding, n_u: int) -> None:
    enc.i[K.H_SAT] = K.SAT_NONE
    enc.i[K.H_F_CLIP] = enc.zeros(2 * _n_commands(enc, n_u))


@SATURATIONS.encodes(NormSaturation)
def _norm(sat: NormSaturation, enc: Encoding, n_u: int) -> None:
    enc.i[K.H_SAT] = K.SAT_NORM
    enc.f[K.F_NORM_BOUND] = float(sat.bound)
    enc.i[K.H_F_CLIP] = enc.zeros(2 * _n_commands(enc, n_u))


def _clip_check(sat: ClipSaturation, path: str, controller: Any) -> str | None:
    act = controller.actuation
    n = controller.nv
    if type(act) is ConstrainedActuation:
        n = act.n_a
    elif type(act) is TeleoperatorActuation:
        n = act.master.n_a + controller.nv - act.nm
    if sat.lower.size not in (1, n) or sat.upper.size not in (1, n):
        return "a ClipSaturation whose bounds do not match the commands"
    return None


@SATURATIONS.encodes(ClipSaturation, check=_clip_check)
def _clip(sat: ClipSaturation, enc: Encoding, n_u: int) -> None:
    n_u = _n_commands(enc, n_u)
    enc.i[K.H_SAT] = K.SAT_CLIP
    enc.i[K.H_F_CLIP] = enc.floats(np.concatenate([np.broadcast_to(sat.lower, (n_u,)),
                                                   np.broadcast_to(sat.upper, (n_u,))]))
