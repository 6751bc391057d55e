"""Coupling manifolds of teleoperation experiments on a built compound plant: coordinates
(devices, five-bar handle axes), the ``teleoperation`` objective (pairs and multilateral
topologies, physics notes D.2), the lower-level coupling objectives, and the design rules
checked before a run."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.types import FloatArray
from ..environment.contact import UnilateralSpring
from ..environment.operator import HarmonicPath, Operator
from ..errors import ConfigError, ModelError, ParameterError
from ..manifolds.base import Manifold
from ..manifolds.bilateral import (
    Coordinate,
    ForceCoupling,
    LiteralForceManifold,
    PositionCoupling,
    check_design,
)
from ..manifolds.bilateral import modal_matrix as pair_modal_matrix
from ..manifolds.multilateral import Topology
from ..manifolds.multilateral import modal_matrix as multi_modal_matrix
from . import schema as s
from . import schema_bilateral as sb
from .build_devices import BuiltDevice, CompoundPlant, unknown_device


# ---------------------------------------------------------------------------------- coordinates
@dataclass(frozen=True)
class Coord:
    """A resolved coordinate: an axis device (``index`` into q) or a five-bar handle axis
    (``axis`` 0 = x, 1 = y); ``suffix`` names its force signal (F_h<suffix> / F_e<suffix>)."""

    device: BuiltDevice
    index: int | None
    axis: int | None
    suffix: str


def resolve(plant: CompoundPlant, name: str, where: str) -> Coord:
    """The coordinate ``name``: a device, or '<five-bar>.x' / '<five-bar>.y'."""
    dev, _, ax = name.partition(".")
    d = plant.device(dev) if dev in plant.names else None
    if d is None:
        raise unknown_device(where, name, plant.names, "coordinate (device or '<five-bar>.x')")
    if d.is_five_bar:
        if ax not in ("x", "y"):
            raise ConfigError(f"{where}: the five-bar '{dev}' has the coordinates '{dev}.x' and "
                              f"'{dev}.y' (its handle), not '{name}'")
        return Coord(d, None, "xy".index(ax), f"{d.suffix}_{ax}")
    if ax:
        raise ConfigError(f"{where}: '{name}': only a five-bar has '.x' / '.y' coordinates")
    return Coord(d, d.first, None, d.suffix)


class CouplingContext:
    """What coupling manifolds are built from: the plant, and the handle task of the controller
    copy being built (a five-bar master)."""

    def __init__(self, plant: CompoundPlant, handle_task: Any = None) -> None:
        self.plant = plant
        self.task = handle_task
        self.nv = plant.nv

    def coordinate(self, terms: Sequence[tuple[Coord, float]], *, offset: bool,
                   where: str) -> Coordinate | FloatArray:
        """sum_d a_d x_d as a row over q (axes only) or a :class:`Coordinate` with the handle
        task (offset: measure the handle from its initial position)."""
        row = np.zeros(self.nv)
        w = np.zeros(2)
        handle = False
        for c, a in terms:
            if c.index is not None:
                row[c.index] += a
            else:
                if c.axis is None or self.task is None:  # pragma: no cover - by construction
                    raise ConfigError(f"{where}: no handle task for '{c.device.name}'")
                w[c.axis] += a
                handle = True
        if not handle:
            return row
        home = self.plant.five_bar.home if (offset and self.plant.five_bar) else None
        return Coordinate(row, self.task, w, home)


@dataclass
class Coupling:
    """A built ``teleoperation`` objective, for the metrics: masters and slaves (coordinate
    names), weights w_i, the scalings and the force signals."""

    masters: list[str]
    slaves: list[str]
    weights: tuple[float, ...]
    alpha: float
    beta: float
    gamma: float
    kind: str
    master_forces: list[str]
    slave_forces: list[str]
    force_manifold: str

    @property
    def n_masters(self) -> int:
        return len(self.masters)

    @property
    def n_slaves(self) -> int:
        return len(self.slaves)

    def operator_force(self, i: int) -> str:
        return self.master_forces[i]

    def environment_force(self, j: int) -> str:
        return self.slave_forces[j]


def teleoperation(spec: sb.TeleoperationSpec, cc: CouplingContext,
                  where: str) -> tuple[list[Manifold], Coupling]:
    """The coupling manifolds [position rows, force rows] of a ``teleoperation`` objective."""
    plant = cc.plant
    mc = [resolve(plant, n, f"{where}.masters") for n in spec.masters]
    sc = [resolve(plant, n, f"{where}.slaves") for n in spec.slaves]
    for c, n in zip(mc, spec.masters):
        if not c.device.is_master:
            raise ConfigError(f"{where}.masters: '{n}' is not a master (names start with 'm')")
    for c, n in zip(sc, spec.slaves):
        if c.device.is_master or c.index is None:
            raise ConfigError(f"{where}.slaves: '{n}' is not a slave axis (names start with 's')")
    M, S = len(mc), len(sc)
    alpha, beta = spec.alpha, spec.beta
    g = float(spec.gamma if spec.gamma is not None else (alpha if M == 1 else 0.0))
    pairs = spec.coupling == "pairs" or (M == 1 and S == 1)
    if pairs:
        pair_modal_matrix(alpha, g)
        weights: tuple[float, ...] = (1.0,) * M
    else:
        top = Topology(M, S, tuple(spec.weights) if spec.weights is not None else ())
        multi_modal_matrix(top, alpha, g)
        weights = top.weights
    K_F = (1.0 + g / alpha) / spec.M_v
    mf = ["F_h" + c.suffix for c in mc]
    sf = ["F_e" + c.suffix for c in sc]
    pos: list[Manifold] = []
    force: list[Manifold] = []
    if pairs:
        for k, (m, sl) in enumerate(zip(mc, sc)):
            row = cc.coordinate([(m, 1.0), (sl, -alpha)], offset=True, where=where)
            pos.append(PositionCoupling(row, spec.C_x, name="x" + sl.suffix))
            if spec.force_manifold == "literal":
                if m.index is None:
                    raise ConfigError(f"{where}: the literal manifold needs an axis master")
                force.append(LiteralForceManifold(spec.C_m, spec.Q_m, beta, master_index=m.index,
                                                  nv=cc.nv, env_force=sf[k]))
                continue
            vel = cc.coordinate([(m, 1.0), (sl, g)], offset=False, where=where)
            force.append(ForceCoupling(vel, [(mf[k], 1.0), (sf[k], -beta)], K_F, spec.B_v,
                                       _damped(m, cc, where), name="F" + m.suffix))
    else:
        for sl in sc:
            terms = [(m, w) for m, w in zip(mc, weights)] + [(sl, -alpha)]
            pos.append(PositionCoupling(cc.coordinate(terms, offset=True, where=where), spec.C_x,
                                        name="x" + sl.suffix))
        for i, m in enumerate(mc):
            vel = cc.coordinate([(m, 1.0)] + [(sl, g / S) for sl in sc], offset=False,
                                where=where)
            forces = [(mf[i], 1.0)] + [(e, -weights[i] * beta) for e in sf]
            force.append(ForceCoupling(vel, forces, K_F, spec.B_v, _damped(m, cc, where),
                                       name="F" + m.suffix))
    info = Coupling(list(spec.masters), list(spec.slaves), weights, alpha, beta, g,
                    "pairs" if pairs else "multilateral", mf, sf, spec.force_manifold)
    return pos + force, info


def _damped(m: Coord, cc: CouplingContext, where: str) -> Coordinate | int:
    if m.index is not None:
        return m.index
    c = cc.coordinate([(m, 1.0)], offset=False, where=where)
    if not isinstance(c, Coordinate):  # pragma: no cover - a handle coordinate
        raise ConfigError(f"{where}: cannot damp '{m.device.name}'")
    return c


def coupling_objective(spec: Any, cc: CouplingContext, where: str) -> list[Manifold]:
    """The manifolds of the lower-level coupling objectives (position, force, literal)."""
    plant = cc.plant
    if isinstance(spec, sb.PositionCouplingSpec):
        terms = [(resolve(plant, n, f"{where}.terms"), a) for n, a in spec.terms.items()]
        return [PositionCoupling(cc.coordinate(terms, offset=True, where=where), spec.C,
                                 name=spec.name)]
    if isinstance(spec, sb.ForceCouplingSpec):
        terms = [(resolve(plant, n, f"{where}.velocity"), a) for n, a in spec.velocity.items()]
        damped = _damped(resolve(plant, spec.damped, f"{where}.damped"), cc, where)
        return [ForceCoupling(cc.coordinate(terms, offset=False, where=where),
                              list(spec.forces.items()), spec.K_F, spec.B_v, damped,
                              name=spec.name)]
    if isinstance(spec, sb.LiteralForceSpec):
        m = resolve(plant, spec.master, f"{where}.master")
        if m.index is None:
            raise ConfigError(f"{where}.master: the literal manifold needs an axis master")
        return [LiteralForceManifold(spec.C_m, spec.Q_m, spec.beta, master_index=m.index,
                                     nv=cc.nv, env_force=spec.force_signal, name=spec.name)]
    raise ConfigError(f"{where}: objective type '{spec.type}' does not apply to a compound "
                      "plant (teleoperation, position_coupling, force_coupling, literal_force "
                      "or joint tasks)")


# ---------------------------------------------------------------------------------- design rules
def handle_inertia_max(plant: Any, model: Any, path: HarmonicPath, n: int = 16) -> float:
    """Largest eigenvalue [kg] of the nominal handle inertia Lambda = (J_P P J_P^T)^-1 at n
    points of the operator's path over one period (the design rule M_v > master inertia)."""
    from ..plants.five_bar import inverse_kinematics

    _, v0, _ = plant.initial_state()
    period = 2.0 * math.pi / path.omega if path.omega > 0 else 0.0
    hi = 0.0
    for t in np.linspace(0.0, period, n, endpoint=False):
        P = path.evaluate([float(t)])[0][0]
        try:
            q = plant.closed_configuration(inverse_kinematics(P))
        except ModelError as exc:
            raise ParameterError("operator path", P.round(4).tolist(),
                                 f"a handle path inside the five-bar's workspace [m] ({exc})"
                                 ) from None
        ms = model.evaluate(q, v0)
        J = model.frame_jacobian(ms, model.frame_id("handle"))[:2]
        hi = max(hi, float(np.linalg.eigvalsh(np.linalg.inv(J @ ms.P @ J.T))[-1]))
    return hi


def design_checks(spec: sb.TeleoperationSpec, info: Coupling, exp: s.Experiment,
                  plant: CompoundPlant, scales: dict[str, float], ops: dict[str, Operator],
                  walls: dict[str, UnilateralSpring], master_model: Any,
                  where: str) -> dict[str, float]:
    """The design rules of physics notes D.2 (:func:`~slidingmodes.manifolds.bilateral.
    check_design`: M_v above the master's nominal inertia, the damping margin) for a
    teleoperation objective. The stability of the sampled loops is the linearized closed loop's
    (:mod:`slidingmodes.linearize`), not judged here."""
    T = exp.timing.control_period
    mdevs = [resolve(plant, n, where).device for n in info.masters]
    nominal = []
    for d in mdevs:
        if d.is_five_bar:
            nominal.append(handle_inertia_max(d.plant, master_model, ops[d.name].path))
        else:
            nominal.append(d.mass * scales[d.name])
    held = [ops[d.name] for d in mdevs if d.name in ops]
    C_h = max((o.stiffness for o in held), default=0.0)
    B_h = min((o.damping for o in held), default=0.0)
    k_e = sum(walls[n].k_e for n in info.slaves if n in walls)
    return check_design(T=T, M_v=spec.M_v, m_m_nominal=max(nominal), B_v=spec.B_v, B_h=B_h,
                        C_h=C_h, k_e=k_e, alpha=info.alpha, beta=info.beta,
                        link_delay=exp.simulation.link.delay)
