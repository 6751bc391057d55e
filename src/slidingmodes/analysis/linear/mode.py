"""One mode of a scenario: its operating point, its sampled plant, its controller(s), its loop.

A :class:`ModeSpec` names what a mode is made of (all objects are the scenario's own built parts);
:func:`analyze_mode` linearizes the world there (:mod:`.plant`), identifies each controller from
the reference object (:mod:`.identify`), connects them (with the link of a split teleoperator:
delays of d control periods and the running integrals the sites exchange,
:mod:`slidingmodes.sim.link`) and closes the loop (:mod:`.loop`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import control as ct
import numpy as np

from ...control.controller import SlidingModeController
from ...core.types import FloatArray
from ...sim.sensors import Sensor
from ...sim.world import World
from .identify import identify_controller
from .loop import ModeResult, close_loop, open_loop
from .plant import OperatingPoint, linearize_world, nominal_measurements, sampled_plant

INTEGRAL_SUFFIX = "@integral"  # slidingmodes.manifolds.bilateral.INTEGRAL_SUFFIX


@dataclass
class SiteSpec:
    """One controller of the loop: the object, the commands it applies, the signals it owns.

    ``owned_labels`` None: a centralized controller reading every sensor fresh (no link).
    """

    controller: SlidingModeController
    commands: Sequence[int]
    owned_labels: Sequence[str] | None = None
    name: str = "controller"


@dataclass
class ModeSpec:
    """What one mode is made of (module docstring).

    Attributes:
        name: mode name. world, sensors: the scenario's. T: control period [s].
        op: the operating point. tau_init: the force held before the start (seeds estimates).
        sites: the controller(s). delay_steps: one-way link delay d [control periods].
        outputs: true signals exposed as outputs (``true:<signal>``) for the frequency responses.
        assemble: builds the controller's measurement dict from a view (adds ``q``); None: as is.
        scales: magnitude floors of the measured signals for the perturbations [SI].
        notes: what the linearization assumes.
    """

    name: str
    world: World
    sensors: Sequence[Sensor]
    T: float
    op: OperatingPoint
    tau_init: FloatArray | None
    sites: Sequence[SiteSpec]
    outputs: Sequence[str] = ()
    delay_steps: int = 0
    assemble: Callable[[dict[str, FloatArray]], dict[str, FloatArray]] | None = None
    scales: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def _delay(name_in: str, name_out: str, d: int, T: float) -> ct.StateSpace:
    """z^-d as a shift register (a static gain for d = 0)."""
    if d == 0:
        return ct.ss([], [], [], [[1.0]], T, inputs=[name_in], outputs=[name_out])
    A = np.eye(d, k=-1)
    B = np.zeros((d, 1))
    B[0, 0] = 1.0
    C = np.zeros((1, d))
    C[0, -1] = 1.0
    return ct.ss(A, B, C, [[0.0]], T, inputs=[name_in], outputs=[name_out])


def _integral(name_in: str, name_out: str, T: float) -> ct.StateSpace:
    """I_k = I_{k-1} + T y_k (the link's running integral, sample k included)."""
    return ct.ss([[1.0]], [[T]], [[1.0]], [[T]], T, inputs=[name_in], outputs=[name_out])


def _link_blocks(labels: Sequence[str], d: int, T: float) -> list[ct.StateSpace]:
    blocks = []
    for lb in labels:
        blocks.append(_integral(lb, lb + INTEGRAL_SUFFIX, T))
        blocks.append(_delay(lb, f"{lb}@d", d, T))
        blocks.append(_delay(lb + INTEGRAL_SUFFIX, f"{lb}{INTEGRAL_SUFFIX}@d", d, T))
    return blocks


def _view_sources(site: SiteSpec, labels: Sequence[str], split: bool) -> dict[str, str]:
    """For each key of the site's measurement view, the name of the signal that carries it."""
    if not split or site.owned_labels is None:
        return {lb: lb for lb in labels}
    src = {}
    for lb in labels:
        own = lb in site.owned_labels
        src[lb] = lb if own else f"{lb}@d"
        src[lb + INTEGRAL_SUFFIX] = f"{lb}{INTEGRAL_SUFFIX}@d"
    return src


def _nominal_view(base: Callable[[int], dict[str, FloatArray]], keys: Sequence[str], T: float
                  ) -> Callable[[int], dict[str, FloatArray]]:
    """The nominal view: the measurements and their running integrals (the identification only
    needs values near the operating point, not the link's delays), computed as far as asked."""
    integ: dict[str, FloatArray] = {}
    views: list[dict[str, FloatArray]] = []

    def at(k: int) -> dict[str, FloatArray]:
        while len(views) <= k:
            r = base(len(views))
            v = dict(r)
            for lb, val in r.items():
                integ[lb] = integ.get(lb, np.zeros_like(val)) + T * val
                v[lb + INTEGRAL_SUFFIX] = integ[lb].copy()
            views.append({key: v[key] for key in keys})
        return views[k]

    return at


#: (impulse-response lengths, warm-up samples) of a quick analysis (the check before a run)
QUICK: tuple[tuple[int, ...], int] = ((24, 64, 200), 10)
#: the same of a full analysis
FULL: tuple[tuple[int, ...], int] = ((64, 200), 30)


def analyze_mode(spec: ModeSpec, *, quick: bool = False) -> ModeResult:
    """The linearized sampled closed loop of one mode (module docstring). ``quick``: the
    controller's impulse response as short as its realization allows (:data:`QUICK`) and no
    margins (only the poles): the check before a run."""
    T = spec.T
    lengths, n_warm = QUICK if quick else FULL
    csys, names = linearize_world(spec.world, spec.op)
    P = sampled_plant(csys, names, spec.sensors, T, true_signals=spec.outputs)
    labels = [s.label for s in spec.sensors]
    base = nominal_measurements(spec.world, spec.op, labels, [s.signal for s in spec.sensors], T)
    split = len(spec.sites) > 1
    n_u = int(np.asarray(spec.op.u).size)
    blocks: list[ct.StateSpace] = []
    notes = list(spec.notes)
    for si, site in enumerate(spec.sites):
        src = _view_sources(site, labels, split)
        keys = list(src)
        nominal = _nominal_view(base, keys, T)
        scales = {k: spec.scales.get(k.split("@")[0], 1e-6) for k in keys}
        ident = identify_controller(site.controller, nominal, keys, T, t0=spec.op.t,
                                    tau_init=spec.tau_init, scales=scales,
                                    assemble=spec.assemble, lengths=lengths, n_warm=n_warm)
        outs = [f"c{i}" if i in site.commands else f"_unused{si}_{i}" for i in range(n_u)]
        K = ct.ss(ident.sys.A, ident.sys.B, ident.sys.C, ident.sys.D, T,
                  inputs=[src[k] for k in keys], outputs=outs, name=f"K{si}")
        blocks.append(K)
        notes.append(f"{site.name}: order-{ident.order} realization of the controller object's "
                     f"impulse response (relative fit error {ident.fit_error:.1e})")
    if split:
        blocks += _link_blocks(labels, spec.delay_steps, T)
    O = open_loop(P, blocks, n_u, [f"true:{s}" for s in spec.outputs])
    return close_loop(spec.name, O, n_u, notes, margins=not quick)
