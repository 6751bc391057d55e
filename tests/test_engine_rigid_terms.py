"""The kernel's own model terms of a chain of 1-DOF joints (engine/rigid_terms.py) against
Pinocchio, which the reference controller calls: the joint placements and world Jacobians
(``computeJointJacobians``), M (``crba``), b + g (``nonLinearEffects``), P = M^-1, and the joints'
velocities and bias accelerations with gravity (``rnea(q, v, 0)``'s ``data.v``, ``data.a_gf``), at
random states of random trees of every covered joint type (branches, armature, a tilted
gravity), through the compiled ``model`` block as the step kernel calls it; and the Panda
built-ins' steps, which use it and call no Pinocchio function."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from slidingmodes.core.types import Measurement
from slidingmodes.engine import CompiledController, parts, rigid_terms
from slidingmodes.engine import layout as K
from slidingmodes.experiment.files import load_builtin

pin = pytest.importorskip("pinocchio")

TYPES = ["RX", "RY", "RZ", "PX", "PY", "PZ"]


def _tree(rng: np.random.Generator, n: int) -> object:
    """A random tree of ``n`` 1-DOF joints of every covered type, random placements and
    inertias, an armature and a gravity not along an axis."""
    model = pin.Model()
    path = [0]  # the universe to the last joint added
    for j in range(1, n + 1):
        # branches, added depth first (each subtree's velocities contiguous, as Pinocchio needs)
        del path[int(rng.integers(1, len(path) + 1)):]
        parent = path[-1]
        path.append(j)
        jm = getattr(pin, "JointModel" + TYPES[(j - 1) % len(TYPES)])()
        jid = model.addJoint(parent, jm, pin.SE3.Random(), f"j{j}")
        model.appendBodyToJoint(jid, pin.Inertia.Random(), pin.SE3.Identity())
    model.armature = rng.uniform(0.0, 0.2, model.nv)
    model.gravity.linear = np.array([1.0, -2.0, -9.0])
    return model


def _program(model: object) -> tuple[np.ndarray, np.ndarray, dict[str, int]]:
    """A program of the ``model`` block alone (the header the block reads, every joint a frame
    joint) with the rigid-terms table, bound to its workspace."""
    nv = int(model.nv)
    iw = [0] * K.H_SIZE_ALL
    f: dict[str, int] = {}
    size = K.F_SIZE
    for key, n in (("M", nv * nv), ("P", nv * nv), ("N", nv), ("L", nv * nv), ("W", nv * nv)):
        f[key] = size
        size += n
    iw[K.H_NV], iw[K.H_NQ], iw[K.H_MODEL], iw[K.H_FF] = nv, int(model.nq), K.MODEL_PINOCCHIO, K.FF_FULL
    for key, slot in (("M", K.H_F_M), ("P", K.H_F_P), ("N", K.H_F_N), ("L", K.H_F_L),
                      ("W", K.H_F_W)):
        iw[slot] = f[key]
    joints = list(range(1, int(model.njoints)))
    o_joints = len(iw)
    iw += [0] * (K.JA_W * len(joints))
    ints, floats = rigid_terms.table(model, joints, len(iw), size)
    iw[K.H_RIGID] = len(iw)
    iw_a = np.asarray(iw + ints, dtype=np.int64)
    fw = np.concatenate([np.zeros(size), np.asarray(floats)])
    rigid_terms.bind(iw_a, fw, o_joints)
    f["joints"] = o_joints
    return iw_a, fw, f


def _read(addr: int, fw: np.ndarray, n: int) -> np.ndarray:
    o = (addr - int(fw.__array_interface__["data"][0])) // 8
    return fw[o:o + n]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_kernels_terms_are_pinocchios(seed: int) -> None:
    rng = np.random.default_rng(seed)
    model = _tree(rng, 9)
    assert rigid_terms.supported(model)
    iw, fw, f = _program(model)
    nv = model.nv
    ref = model.createData()
    ref2 = model.createData()
    for _ in range(20):
        q = rng.uniform(-2.0, 2.0, nv)
        v = rng.uniform(-3.0, 3.0, nv)
        assert parts.run_part("model", iw, fw, q, v) == 0
        pin.computeAllTerms(model, ref, q, v)
        pin.rnea(model, ref2, q, v, np.zeros(nv))
        M = np.triu(ref.M) + np.triu(ref.M, 1).T
        scale = 1.0 + float(np.max(np.abs(M)))
        np.testing.assert_allclose(fw[f["M"]:f["M"] + nv * nv].reshape(nv, nv), M,
                                   rtol=0, atol=1e-13 * scale)
        np.testing.assert_allclose(fw[f["N"]:f["N"] + nv], ref.nle, rtol=0,
                                   atol=1e-13 * (1.0 + float(np.max(np.abs(ref.nle)))))
        np.testing.assert_allclose(fw[f["P"]:f["P"] + nv * nv].reshape(nv, nv) @ M, np.eye(nv),
                                   atol=1e-9)
        np.testing.assert_allclose(_read(int(iw[K.H_ADDR_J]), fw, 6 * nv).reshape(nv, 6).T,
                                   ref.J, rtol=0, atol=1e-13)
        for r, j in enumerate(range(1, model.njoints)):
            row = f["joints"] + r * K.JA_W
            R = _read(int(iw[row + K.JA_R]), fw, 9).reshape(3, 3).T  # column-major
            np.testing.assert_allclose(R, ref.oMi[j].rotation, rtol=0, atol=1e-14)
            np.testing.assert_allclose(_read(int(iw[row + K.JA_P]), fw, 3),
                                       ref.oMi[j].translation, rtol=0, atol=1e-13)
            np.testing.assert_allclose(_read(int(iw[row + K.JA_V]), fw, 6), ref.v[j].vector,
                                       rtol=0, atol=1e-12)
            np.testing.assert_allclose(_read(int(iw[row + K.JA_A]), fw, 6),
                                       ref2.a_gf[j].vector, rtol=0, atol=1e-11)


def test_models_it_does_not_cover_keep_pinocchios_calls() -> None:
    model = pin.Model()
    model.addJoint(0, pin.JointModelRevoluteUnaligned(np.array([0.0, 0.6, 0.8])),
                   pin.SE3.Identity(), "unaligned")
    assert not rigid_terms.supported(model)
    model = pin.Model()
    model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    assert not rigid_terms.supported(model)
    assert rigid_terms.supported(pin.buildSampleModelManipulator())


@pytest.mark.parametrize("name", ["panda-plane", "panda-contact", "panda-limits"])
def test_the_panda_steps_call_no_pinocchio_function(name: str) -> None:
    built = load_builtin(name).build({})
    ctl = built.controller
    ctl.engine = "compiled"
    c = CompiledController(ctl)
    q0 = built.plant.q0.copy()
    m0 = Measurement(0.0, {"q": q0, "v": np.zeros(q0.size), "F_e": np.zeros(3)})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c.reset(m0, built.tau_init)
    fast = c.fast
    assert fast is not None and fast.pinocchio_calls is None
    # the kernel's M, b + g and frames against computeAllTerms and Pinocchio's frame functions
    rng = np.random.default_rng(5)
    for _ in range(10):
        q = q0 + rng.uniform(-1.0, 1.0, q0.size)
        assert fast.check_binding(q, rng.uniform(-2.0, 2.0, q0.size)) < 1e-12
