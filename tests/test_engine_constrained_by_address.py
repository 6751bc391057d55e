"""The five-bar integrator's Pinocchio calls and its kernels' by-address arguments
(engine/constrained.py, constrained_kernels.py): ``crba`` + ``nonLinearEffects`` with the frame
table bound to ``data.a_gf`` against Pinocchio's own ``computeAllTerms`` answers, ``stage_at``
(its arrays from an address table) against ``stage`` (the arrays passed), and the work arrays'
room checked. The integrated runs against the Python world: tests/test_engine_constrained*.py."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from slidingmodes.engine import constrained
from slidingmodes.engine import constrained_kernels as ck
from slidingmodes.plants.five_bar import FiveBarPlant
from slidingmodes.sim.constrained_world import ConstrainedWorld

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _states(world, n, seed=0):
    rng = np.random.default_rng(seed)
    q0 = np.asarray(world.plant.initial_state()[0], dtype=float)
    for _ in range(n):
        yield np.concatenate([q0 + rng.normal(0.0, 0.3, q0.size), rng.normal(0.0, 2.0, q0.size)])


@pytest.mark.parametrize("gravity", [(0.0, 0.0, -9.81), (0.0, -9.81, 0.0)])
def test_the_frames_after_crba_and_nle_are_pinocchios(gravity):
    world = ConstrainedWorld(FiveBarPlant(gravity=gravity))
    assert constrained.install(world) == []
    cd = world.compiled_dynamics
    m, nv = cd._pm, cd.nv
    ref = m.createData()
    fids = (world.model.constraint.a.fid, world.model.constraint.b.fid, world.handle.fid)
    worst = 0.0
    for y in _states(world, 200):
        cd._yt[:] = y
        cd._terms()  # what every evaluation of the integrator calls
        ck.frames(cd._faddr, cd._iw, cd._fw, cd._yt)
        pin.computeAllTerms(m, ref, y[:nv], y[nv:])
        pin.updateFramePlacements(m, ref)
        # M's upper triangle and nle: Pinocchio's, computed by other calls, to the bit
        np.testing.assert_array_equal(np.triu(cd._M), np.triu(ref.M))
        np.testing.assert_array_equal(cd._nle, ref.nle)
        fw = cd._fw
        for o, fid in zip(cd._out, fids):
            acc = pin.getFrameClassicalAcceleration(m, ref, fid, LWA).linear
            np.testing.assert_allclose(fw[o:o + 3], ref.oMf[fid].translation, rtol=0, atol=1e-15)
            np.testing.assert_allclose(fw[o + 12:o + 12 + 6 * nv].reshape(6, nv),
                                       pin.getFrameJacobian(m, ref, fid, LWA), rtol=0, atol=1e-14)
            err = np.abs(fw[o + 12 + 6 * nv:o + 15 + 6 * nv] - acc)
            assert np.all(err <= 1e-12 * (1.0 + np.abs(acc)))
            worst = max(worst, float(np.max(err)))
    assert worst < 1e-11


def test_stage_at_reads_the_arrays_stage_is_given():
    world = ConstrainedWorld(FiveBarPlant(), handle_force=lambda t, p, pd: -3.0 * pd)
    constrained.install(world)
    cd = world.compiled_dynamics
    cd._tau[:] = np.array([0.02, 0.0, -0.01, 0.0])
    mode = cd._mode()
    assert mode == ck.HF_GIVEN
    cd._tab[ck.T_MODE] = ck.HF_NONE  # the frames computed by the stage itself
    tab = int(cd._tab.ctypes.data)
    for y in _states(world, 20, seed=1):
        for s in range(4):
            cd._y[:] = y
            cd._yt[:] = y
            cd._terms()
            ws0 = cd._ws.copy()
            assert ck.stage(s, 0.1, 1e-4, cd._M, cd._nle, cd._faddr, cd._iw, cd._fw, cd._pw,
                            ck.HF_NONE, cd._ws)
            by_arrays = cd._ws.copy()
            cd._ws[:] = ws0
            assert ck.stage_at(s, 0.1, 1e-4, tab)
            np.testing.assert_array_equal(cd._ws, by_arrays)
            assert not np.array_equal(by_arrays, ws0)  # the stage wrote its k and point


def test_the_dynamics_needs_room_for_its_work_arrays():
    world = ConstrainedWorld(FiveBarPlant())
    constrained.install(world)
    cd = world.compiled_dynamics
    nv = cd.nv
    cd._yt[:] = world.initial_state()
    cd._terms()
    ck.frames(cd._faddr, cd._iw, cd._fw, cd._yt)
    short = cd._ws[:int(ck.ws_offsets(nv)[7])].copy()  # the layout without the scratch
    with pytest.raises(ValueError, match="scratch_size"):
        ck.dynamics(0.0, cd._o_yt, cd._M, cd._nle, cd._iw, cd._fw, cd._pw, ck.HF_NONE, short)
    assert ck.dynamics(0.0, cd._o_yt, cd._M, cd._nle, cd._iw, cd._fw, cd._pw, ck.HF_NONE,
                       cd._ws)
