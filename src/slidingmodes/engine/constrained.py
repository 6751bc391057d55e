"""The five-bar world's compiled integrator: Pinocchio twice per evaluation, the rest compiled.

:class:`~slidingmodes.sim.constrained_world.ConstrainedWorld` is the definition: every
right-hand side evaluates its ``ConstrainedRigidBodyModel`` (``computeAllTerms``, M^-1, the
constraint terms with L, J~, N_phi, P, the handle through the bindings) and then eqs. (15)-(16)
in NumPy, 48-160 us per evaluation here. :class:`CompiledConstrainedDynamics` makes one
evaluation three calls: Pinocchio's ``crba`` (world convention: M, the placements, the joint
Jacobians) and ``rnea(q, v, 0)`` (b + g, the joints' velocities and a_gf) on its own Data -- the
rigid-body step's two calls (:mod:`.step`), ``computeAllTerms``' M and nle to the bit -- then
:func:`.constrained_kernels.stage_at`, which reads that Data in place (the engine's frame block on
a frame table of tip 1, tip 2 and the handle bound to ``a_gf``; M and b + g) and does the
friction, the handle force's J_P^T F, eqs. (15)-(16) with the Baumgarte terms and the RK4 stage;
its arrays are bound once in an int64 table of addresses (four scalar arguments to dispatch,
docs/performance.md). The world's ``integrate``, ``sample`` and ``signals`` and the
teleoperator's ``integrate_ticks`` and tick signals run it when it is installed (:func:`install`,
done by :func:`slidingmodes.engine.simulate` and ``simulate_sites`` unless the reference engine
is asked for; it is built from the world's parameters at that moment); the values agree with the
Python world to rounding (tests/test_engine_constrained.py).

Not covered (the Python world runs, :func:`unsupported_reason` names it): a world that is not
exactly a ``ConstrainedWorld`` (or a ``TeleoperatorWorld`` around one), a model whose
configuration space has nq != nv, Pinocchio buffers that are not views (checked once).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ..core.types import FloatArray
from ..errors import ModelError
from ..sim.constrained_world import ConstrainedWorld
from . import layout as K

#: the compiled ticks' hook of :meth:`CompiledConstrainedDynamics.integrate_ticks`
#: (:mod:`.teleop_ticks`): ``(f, g, ticks_table)``, two compiled calls on the ticks' arrays
#: bound by address in the int64 table at ``ticks_table``: ``f(t, h, stage_table, j,
#: ticks_table)`` tick j then the RK4 step's stage 0 at t (:func:`.constrained_kernels.stage_at`
#: on ``stage_table``), ``g(j, ticks_table)`` tick j alone
Ticks = tuple[Callable[[float, float, int, int, int], bool], Callable[[int, int], None], int]


def unsupported_reason(world: Any) -> str | None:
    """Why the compiled integrator does not cover this world (None: it does)."""
    if type(world) is not ConstrainedWorld:
        return f"the world is a {type(world).__name__} (a ConstrainedWorld needed)"
    if world.model.nq != world.model.nv:
        return "a configuration space with nq != nv"
    return None


def constrained_worlds(world: Any) -> list[ConstrainedWorld]:
    """The constrained worlds inside ``world``: itself, or a teleoperator's master."""
    from ..sim.bilateral_world import TeleoperatorWorld

    if type(world) is TeleoperatorWorld:
        return [world.master]
    if isinstance(world, ConstrainedWorld):
        return [world]
    return []


def install(world: Any, on: bool = True) -> list[str]:
    """Install (``on``) or remove the compiled integrator on every constrained world inside
    ``world`` (and on a ``TeleoperatorWorld`` whose master has it, its compiled control period's
    ticks, :mod:`.teleop_ticks`); returns why it was not installed where it could not be
    (empty: all covered)."""
    from ..sim.bilateral_world import TeleoperatorWorld

    why = []
    operator = world.operator if type(world) is TeleoperatorWorld else None
    for w in constrained_worlds(world):
        reason = unsupported_reason(w)
        if on and reason is None:
            cd = w.compiled_dynamics
            if (not isinstance(cd, CompiledConstrainedDynamics) or cd.world is not w
                    or cd.operator is not operator):
                try:
                    w.compiled_dynamics = CompiledConstrainedDynamics(w, operator)
                except ModelError as exc:  # Pinocchio's buffers are not readable in place
                    w.compiled_dynamics = None
                    why.append(str(exc))
        else:
            w.compiled_dynamics = None
            if on and reason is not None:
                why.append(reason)
    if type(world) is TeleoperatorWorld:  # its control period's ticks (engine.teleop_ticks)
        from .teleop_ticks import CompiledTicks

        on_ticks = on and world.master.compiled_dynamics is not None
        world.compiled_ticks = CompiledTicks(world) if on_ticks else None
    return why


class CompiledConstrainedDynamics:
    """q'' of a :class:`ConstrainedWorld` with Pinocchio called once per evaluation (module
    docstring); the world calls :meth:`integrate`, :meth:`sample` and :meth:`signals`, a
    teleoperator :meth:`integrate_ticks`.

    Args:
        world: the constrained world (its plant's friction, Baumgarte rate, handle force).
        operator: the :class:`~slidingmodes.environment.operator.Operator` whose force the
            world's ``handle_force`` is (a ``TeleoperatorWorld``'s): computed compiled.

    Raises:
        ModelError: Pinocchio's Data buffers, read in place, disagree with Pinocchio's own
            frame answers (checked once, as the rigid-body step checks its binding).
    """

    def __init__(self, world: ConstrainedWorld, operator: Any = None) -> None:
        from . import constrained_kernels as ck
        from . import parts, step
        from .multibody import bind_frame_table

        # the rigid-body step's checked view address and the program's frame table: the one
        # implementation of each, shared (docs/performance.md)
        _address = step.buffer_address

        self._ck = ck
        self.world = world
        model = world.model
        self._pin = pin = model._pin
        self._crba, self._rnea = pin.crba, pin.rnea
        self._zero = np.zeros(world.nv)  # rnea's q'' = 0: tau = b + g
        self._world_conv = pin.Convention.WORLD
        self._pm = pm = model.pin_model
        self._pd = d = pm.createData()  # its own Data: the world's model keeps its cache
        self.nv = nv = world.nv
        fids = (model.constraint.a.fid, model.constraint.b.fid, world.handle.fid)
        # the frame table of the engine's frame block bound to this Data (the one implementation,
        # shared with the Panda worlds' loop)
        iw, fw, rows = bind_frame_table(model, d, fids, a_gf=True)  # after crba + rnea
        _address(d.M, (nv, nv), "M")
        _address(d.tau, (nv,), "tau")
        self._iw, self._fw = iw, fw
        self._M, self._nle = d.M, d.tau  # views of the Data's buffers (rnea(q, v, 0) = b + g)
        self._lower = np.tril_indices(nv, -1)  # M's lower triangle from its upper (crba's)
        self._faddr = parts.part_address("frames")
        self._out = [int(iw[int(iw[K.H_O_FRAMES]) + r * K.FR_W + K.FR_OUT]) for r in rows[:3]]
        plant = world.plant
        o_s, o_hp, o_tau, n_pw = (int(x) for x in ck.pw_offsets(nv))
        pw = np.zeros(n_pw)
        pw[:nv] = np.broadcast_to(np.asarray(plant.viscous_friction, dtype=float), (nv,))
        pw[nv:2 * nv] = np.broadcast_to(np.asarray(plant.coulomb, dtype=float), (nv,))
        pw[o_s + ck.P_CVEL] = float(plant.coulomb_velocity)
        pw[o_s + ck.P_WB] = world.baumgarte
        pw[o_s + ck.P_CLOSED] = float(world.closed)
        pw[o_s + ck.P_HROW] = rows[2]
        self.operator = operator
        if operator is not None:
            pw[o_hp:o_tau] = np.concatenate([operator.kernel_params(0),
                                             operator.kernel_params(1)])
        self._pw, self._tau = pw, pw[o_tau:o_tau + nv]
        o_y, o_yt, _, o_qdd, o_lam, o_pd, o_f, n_ws = (int(x) for x in ck.ws_offsets(nv))
        self._ws = ws = np.zeros(n_ws + int(ck.scratch_size(nv)))  # dynamics' work after it
        self._y = ws[o_y:o_y + 2 * nv]
        self._yt = ws[o_yt:o_yt + 2 * nv]
        self._q, self._v = self._yt[:nv], self._yt[nv:]  # views: Pinocchio's arguments
        self._acc = ws[o_qdd:o_qdd + nv]
        self._lam = ws[o_lam:o_lam + 2]
        self._pdot = ws[o_pd:o_pd + 2]
        self._F = ws[o_f:o_f + 2]
        self._o_yt = o_yt
        # stage_at's table: the stage's arrays by address, bound once (the buffers live as long
        # as this object: views of its Data and its own arrays)
        tab = np.zeros(int(ck.T_SIZE), dtype=np.int64)
        tab[ck.T_M] = _address(d.M, (nv, nv), "M")
        tab[ck.T_NLE] = _address(d.tau, (nv,), "tau")
        tab[ck.T_NV] = nv
        tab[ck.T_FADDR] = self._faddr
        for slot, n_slot, arr in ((ck.T_IW, ck.T_NIW, iw), (ck.T_FW, ck.T_NFW, fw),
                                  (ck.T_PW, ck.T_NPW, pw), (ck.T_WS, ck.T_NWS, ws)):
            tab[slot] = arr.ctypes.data
            tab[n_slot] = arr.size
        self._tab, self._tab_addr = tab, int(tab.ctypes.data)
        self._check(fids)

    def _terms(self) -> None:
        """Pinocchio at the Data's state ``_yt``: ``crba`` (WORLD convention: M's upper
        triangle, the placements and the joint Jacobians) and ``rnea(q, v, 0)`` (b + g in
        ``tau``, the joints' velocities and a_gf), what the stage reads, as the rigid-body step
        calls them (:mod:`.step`): ``computeAllTerms``' M and nle to the bit, without its
        centroidal terms, energies, ``dJ`` and com (nonLinearEffects' nle rounds differently
        at some states: tests/test_engine_constrained_by_address.py)."""
        self._crba(self._pm, self._pd, self._q, self._world_conv)
        self._rnea(self._pm, self._pd, self._q, self._v, self._zero)

    def _check(self, fids: tuple[int, int, int]) -> None:
        """The frame block's answers against Pinocchio's at a state the Data never held."""
        pin, m, d, nv = self._pin, self._pm, self._pd, self.nv
        q0, _, _ = self.world.plant.initial_state()
        self._yt[:nv] = np.asarray(q0, dtype=float) + np.linspace(0.05, -0.04, nv)
        self._yt[nv:] = np.linspace(-0.5, 0.4, nv)
        self._terms()
        self._ck.frames(self._faddr, self._iw, self._fw, self._yt)  # read by the stage so
        pin.computeAllTerms(m, d, self._q, self._v)  # Pinocchio's own answers (data.a)
        pin.updateFramePlacements(m, d)
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        errs: list[float] = []
        for o, fid in zip(self._out, fids):
            acc = pin.getFrameClassicalAcceleration(m, d, fid, lwa)
            fw = self._fw
            for mine, theirs in ((fw[o:o + 3], d.oMf[fid].translation),
                                 (fw[o + 12:o + 12 + 6 * nv].reshape(6, nv),
                                  pin.getFrameJacobian(m, d, fid, lwa)),
                                 (fw[o + 12 + 6 * nv:o + 15 + 6 * nv], acc.linear)):
                errs.append(float(np.max(np.abs(np.asarray(mine) - np.asarray(theirs)))))
        # every difference judged (a NaN is a disagreement: max() would have dropped it)
        err = math.nan if any(math.isnan(e) for e in errs) else max(errs)
        if not err <= 1e-9:
            raise ModelError(f"the frames read from Pinocchio's Data in place disagree with "
                             f"Pinocchio by {err:.3g} (a pin/eigenpy version that does not "
                             "expose its buffers as views)")

    # ---- one evaluation ---------------------------------------------------------------------
    def _mode(self) -> int:
        if self.operator is not None:
            return int(self._ck.HF_OPERATOR)
        return int(self._ck.HF_GIVEN if self.world.handle_force is not None else self._ck.HF_NONE)

    def _given(self, t: float) -> None:
        """The frames at the Data's state and the world's handle force there, into ``_F``."""
        ck, nv, fw = self._ck, self.nv, self._fw
        ck.frames(self._faddr, self._iw, self._fw, self._yt)
        oh = self._out[2]
        Jh = fw[oh + 12:oh + 12 + 2 * nv].reshape(2, nv)
        F = self.world.handle_force(t, fw[oh:oh + 2].copy(), Jh @ self._v)  # type: ignore[misc]
        self._F[:] = np.asarray(F, dtype=float).reshape(2)

    def _fail(self, t: float, u: FloatArray) -> None:
        self.world._evaluate(t, self._yt.copy(), u, full=False)  # the reference's ModelError
        raise ModelError(f"the five-bar's dynamics are not finite at t = {t:.6g} s")

    def _steps(self, y: FloatArray, t: float, h: float, ua: FloatArray, n: int,
               record: FloatArray | None, n_ticks: int = 1,
               ticks: Ticks | None = None) -> FloatArray:
        """n RK4 steps from (t, y) with the tau in ``_tau``, ``n_ticks`` times, each tick from
        t + j n h (as one ``integrate`` per tick); ``record``: each step's state (one tick) or
        each tick's last (several). ``ticks`` (:data:`Ticks`, the operator's force mode only):
        tick j's compiled sampling on the Data (and ``_yt``) at the state after tick j -- in
        the next tick's first evaluation's call (``ticks[0]``: tick j, then that stage), the
        last tick's after one more Pinocchio evaluation (``ticks[1]``).
        Returns the final state."""
        w, stage, tab = self.world, self._ck.stage_at, self._tab_addr
        crba, rnea, m, d, q, v = self._crba, self._rnea, self._pm, self._pd, self._q, self._v
        z = self._zero
        W = self._world_conv
        mode = self._mode()
        self._tab[self._ck.T_MODE] = mode
        given = mode == self._ck.HF_GIVEN
        if given and ticks is not None:
            raise ValueError("the compiled ticks need the operator's handle force")
        project = w.projection
        yy, yt = self._y, self._yt
        yy[:] = y
        yt[:] = y
        half = 0.5 * h
        t0 = t
        each_step = record is not None and n_ticks == 1
        tick_stage, ttab = (None, 0) if ticks is None else (ticks[0], ticks[2])
        for j in range(n_ticks):
            t = t0 + j * n * h
            for i in range(n):
                crba(m, d, q, W)
                rnea(m, d, q, v, z)
                if given:
                    self._given(t)
                if i == 0 and j > 0 and tick_stage is not None:  # tick j - 1, then stage 0
                    ok = tick_stage(t, h, tab, j - 1, ttab)
                else:
                    ok = stage(0, t, h, tab)
                if not ok:
                    self._fail(t, ua)
                th = t + half
                t1 = t + h
                for s, ts in ((1, th), (2, th), (3, t1)):
                    crba(m, d, q, W)
                    rnea(m, d, q, v, z)
                    if given:
                        self._given(ts)
                    if not stage(s, ts, h, tab):
                        self._fail(ts, ua)
                if project:
                    yy[:] = w.project(yy.copy())
                    yt[:] = yy
                t = t1
                if each_step:
                    record[i] = yy  # type: ignore[index]
            if record is not None and n_ticks > 1:
                record[j] = yy
        if ticks is not None:
            yt[:] = yy
            crba(m, d, q, W)
            rnea(m, d, q, v, z)
            ticks[1](n_ticks - 1, ttab)
        return yy.copy()

    # ---- the world's calls ------------------------------------------------------------------
    def integrate(self, y: FloatArray, t: float, u: FloatArray, h: float, n: int,
                  record: FloatArray | None = None) -> FloatArray:
        """``ConstrainedWorld.integrate`` (the world logged u): n RK4 steps with u held."""
        ua = np.asarray(u, dtype=float).reshape(-1)
        self._tau[:] = self.world._tau(ua)
        return self._steps(y, t, h, ua, n, record)

    def integrate_ticks(self, y: FloatArray, t: float, u: FloatArray, h: float, n_sub: int,
                        n_ticks: int, out: FloatArray, ticks: Ticks | None = None) -> FloatArray:
        """The teleoperator's master over n_ticks ticks of n_sub steps (its integrate_ticks:
        one ``integrate`` per tick from t + j n_sub h); the state after each tick into ``out``.
        The command is logged once: the ticks after the first log the same u, which leaves the
        world's log as it is. ``ticks``: as :meth:`_steps` (the compiled ticks' sampling)."""
        ua = np.asarray(u, dtype=float).reshape(-1)
        self.world._log(t, ua)
        self._tau[:] = self.world._tau(ua)
        if n_ticks == 1:
            out[0] = self._steps(y, t, h, ua, n_sub, None, 1, ticks)
            return np.asarray(out[0])
        return self._steps(y, t, h, ua, n_sub, out, n_ticks, ticks)

    def _evaluate(self, t: float, y: FloatArray, u: FloatArray) -> None:
        """``ConstrainedWorld._instant``'s evaluation at one instant into the buffers (``_yt``,
        the frames, ``_lam``, ``_pdot``, ``_F``, M in the Data)."""
        ck, fw = self._ck, self._fw
        ua = np.asarray(u, dtype=float).reshape(-1)
        self._yt[:] = y
        self._terms()
        mode = self._mode()
        if mode == ck.HF_GIVEN:
            self._given(t)
        else:
            ck.frames(self._faddr, self._iw, fw, self._yt)
            self._F[:] = 0.0
        self._tau[:] = self.world._tau(ua)
        if not ck.dynamics(t, self._o_yt, self._M, self._nle, self._iw, fw, self._pw, mode,
                           self._ws):
            self._fail(t, ua)

    def _kinetic(self) -> float:
        """0.5 v M v at the evaluated instant (M's lower triangle from its upper)."""
        v = self._yt[self.nv:]
        M = np.array(self._M)
        M[self._lower] = M.T[self._lower]
        return 0.5 * float(v @ M @ v)

    def _row(self, t: float, y: FloatArray, u: FloatArray) -> dict[str, FloatArray]:
        """Every signal of ``ConstrainedWorld._instant`` at one instant."""
        nv, fw = self.nv, self._fw
        self._evaluate(t, y, u)
        oa, ob, oh = self._out
        return {"q": self._yt[:nv].copy(), "v": self._yt[nv:].copy(), "lambda": self._lam.copy(),
                "phi": fw[oa:oa + 2] - fw[ob:ob + 2], "p_handle": fw[oh:oh + 2].copy(),
                "v_handle": self._pdot.copy(), "F_h": self._F.copy(),
                "kinetic_energy": np.array([self._kinetic()])}

    def handle_state(self, t: float, y: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The handle's position P, velocity P' (world x, y) and the operator's force at (t, y)
        (a teleoperator's tick signals; F is zero without the operator)."""
        ck = self._ck
        self._yt[:] = y
        self._terms()
        mode = ck.HF_OPERATOR if self.operator is not None else ck.HF_NONE
        self._F[:] = 0.0
        oh = int(ck.handle_state(t, self._faddr, self._iw, self._fw, self._pw, mode, self._ws))
        return self._fw[oh:oh + 2].copy(), self._pdot.copy(), self._F.copy()

    def sample(self, t: float, y: FloatArray, u: FloatArray) -> dict[str, FloatArray]:
        """``ConstrainedWorld.sample`` with the command u."""
        return self._row(t, y, u)

    def signals(self, t: FloatArray, Y: FloatArray) -> dict[str, FloatArray]:
        """``ConstrainedWorld.signals`` for rows Y (nonempty) at times t (each row as
        :meth:`sample`'s, written into the arrays in place)."""
        w, nv, fw = self.world, self.nv, self._fw
        n = len(Y)
        oa, ob, oh = self._out
        out: dict[str, FloatArray] = {k: np.empty((n, 2)) for k in ("lambda", "phi", "p_handle",
                                                                     "v_handle", "F_h")}
        out["q"], out["v"], out["kinetic_energy"] = np.empty((n, nv)), np.empty((n, nv)), np.empty(n)
        lam, phi, ph, vh, fh, ke = (out["lambda"], out["phi"], out["p_handle"], out["v_handle"],
                                    out["F_h"], out["kinetic_energy"])
        qo, vo = out["q"], out["v"]
        yt = self._yt
        for r, (ti, yi) in enumerate(zip(t, Y)):
            tf = float(ti)
            self._evaluate(tf, yi, w.command_at(tf))
            qo[r] = yt[:nv]
            vo[r] = yt[nv:]
            lam[r] = self._lam
            phi[r] = fw[oa:oa + 2] - fw[ob:ob + 2]
            ph[r] = fw[oh:oh + 2]
            vh[r] = self._pdot
            fh[r] = self._F
            ke[r] = self._kinetic()
        return {k: out[k] for k in ("q", "v", "lambda", "phi", "p_handle", "v_handle", "F_h",
                                    "kinetic_energy")}
