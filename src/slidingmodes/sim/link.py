"""The communication link of a teleoperator, and the sampled-data loop of controllers split by it.

A bilateral (or multilateral) controller can run in one place (centralized) or be split into
**sites** (the master side and the slave side), each running its own copy of the same
:class:`~slidingmodes.control.controller.SlidingModeController` on its own view of the
measurements and applying only the commands of its own devices. Each site measures its own
devices' sensors fresh and receives the other sites' measurements over a :class:`Link`:

* **delay**: one-way, d = delay / T control periods (a non-negative multiple of T, else a
  :class:`~slidingmodes.errors.ParameterError` before anything runs); a packet sent at t_k is used
  at t_{k+d}. Before the first packet arrives the receiver uses the t = 0 measurement (the system
  was at rest before the start).
* **loss**: each packet is lost independently with probability ``loss`` (seeded); the receiving
  side then holds the last value it received (running integrals advance with the held sample),
  and the trajectory marks the sample (channel ``lost_<src>_<dst>`` = 1).

Each site also keeps the running integral ``<label>@integral`` = T sum_{i<=k} of each of its
signals (a faulted, non-finite sample is replaced by the last finite one, so the integral resumes
when the sensor does), sends it with the samples, and uses its own with the same delay d as the
remote ones:
the force couplings integrate with it, so both sides integrate the same samples and a lost packet
only delays the integral (:class:`~slidingmodes.manifolds.bilateral.ForceCoupling`).

With zero delay and no loss every site sees exactly the centralized measurement, so the split
loop reproduces the centralized one (the tests check it against
:func:`~slidingmodes.sim.simulate.simulate`). With a delay, each site's equivalent-control
estimate uses its own computed command for the remote devices: that and the stale data are the
physics of the delayed link.

:func:`simulate_sites` is the loop: sensors sample at their periods (averaging over the control
period), the sites exchange packets at each control instant t_k = k T, compute, and the commands
are held (ZOH) until t_{k+1}.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from ..control.controller import SlidingModeController
from ..core.trajectory import Trajectory
from ..core.types import ChannelSpec, FloatArray, Measurement
from ..errors import ParameterError
from ..manifolds.bilateral import INTEGRAL_SUFFIX
from .sampling import Timing, control_steps, sensor_schedule
from .sensors import Sensor, SensorBank
from .stability import check_integration_step

Packet = dict[str, FloatArray]


@dataclass(frozen=True)
class Link:
    """A symmetric communication link between sites (module docstring).

    Args:
        delay: one-way delay [s], a non-negative multiple of the control period (0: none).
        loss: probability that a packet is lost, 0 <= loss < 1 (0: none).
        seed: seed of the losses.
    """

    delay: float = 0.0
    loss: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not (self.delay >= 0) or not math.isfinite(self.delay):
            raise ParameterError("delay", self.delay, "a one-way delay >= 0 [s]")
        if not (0.0 <= self.loss < 1.0):
            raise ParameterError("loss", self.loss, "a packet-loss probability 0 <= loss < 1")

    @property
    def ideal(self) -> bool:
        return self.delay == 0.0 and self.loss == 0.0

    def delay_steps(self, period: float) -> int:
        """d = delay / T; raises :class:`ParameterError` if not a whole number of periods."""
        r = self.delay / period
        d = round(r)
        if abs(r - d) > 1e-6 * max(1.0, r):
            raise ParameterError(
                "delay", self.delay,
                f"a multiple of the control period T = {period:g} s (e.g. {d * period:g} s)")
        return int(d)


@dataclass
class Site:
    """One side of the split controller.

    Args:
        name: site name (``"master"``, ``"slave"``), used in channel names.
        controller: its controller (a full copy: all devices' model and manifolds).
        devices: indices of the devices it owns: it applies their commands and reads their
            sensors fresh.
    """

    name: str
    controller: SlidingModeController
    devices: Sequence[int]


class _Channel:
    """One directed link channel: a FIFO of d packets, losses, the last value received.

    On a loss the samples are held and each running integral advances with its held sample
    (T x the held value), as the receiver's own integration of the held value would; the next
    packet that arrives carries the sender's exact integral again.
    """

    def __init__(self, first: Packet, d: int, period: float) -> None:
        self.queue: deque[Packet] = deque([first] * d)
        self.last = first
        self.period = period

    def transfer(self, pkt: Packet, lost: bool) -> Packet:
        self.queue.append(pkt)
        arrived = self.queue.popleft()
        if not lost:
            self.last = arrived
        else:
            held = dict(self.last)
            for key, val in self.last.items():
                if key.endswith(INTEGRAL_SUFFIX):
                    held[key] = val + self.period * self.last[key[: -len(INTEGRAL_SUFFIX)]]
            self.last = held
        return self.last


class SiteWorld(Protocol):
    """What :func:`simulate_sites` needs of a world (:class:`~.bilateral_world.CoupledAxesWorld`,
    :class:`~.bilateral_world.TeleoperatorWorld`): devices that own commands and signals, the
    controller's generalized positions from the measured signals, and fast integration."""

    n_state: int
    n_u: int

    @property
    def n_devices(self) -> int: ...
    def command_indices(self, device: int) -> list[int]: ...
    def signal_owner(self, signal: str) -> int: ...
    def position_labels(self) -> list[str]: ...
    def measured_q(self, view: dict[str, FloatArray]) -> FloatArray: ...
    def initial_state(self) -> FloatArray: ...
    def sample(self, t: float, y: FloatArray) -> dict[str, FloatArray]: ...
    def sample_many(self, t: FloatArray, Y: FloatArray) -> list[dict[str, FloatArray]]: ...
    def integrate_ticks(self, y: FloatArray, t: float, u: FloatArray, h: float, n_sub: int,
                        n_ticks: int) -> FloatArray: ...
    def signals(self, t: FloatArray, Y: FloatArray) -> dict[str, FloatArray]: ...
    def signal_specs(self) -> dict[str, ChannelSpec]: ...


def _assemble(view: dict[str, FloatArray], world: SiteWorld) -> dict[str, FloatArray]:
    sig = dict(view)
    sig["q"] = world.measured_q(view)
    return sig


def site_owners(world: SiteWorld, sites: Sequence[Site], sensors: Sequence[Sensor],
            Tc: float) -> dict[int, int]:
    """The site owning each device (checked: each device owned once, every controller at the
    control period ``Tc`` [s], a position sensor for each device)."""
    owned = sorted(i for s in sites for i in s.devices)
    if owned != list(range(world.n_devices)):
        raise ParameterError("sites", [list(s.devices) for s in sites],
                             f"sites owning each of the {world.n_devices} devices exactly once")
    for s in sites:
        if s.controller.period is None or abs(s.controller.period - Tc) > 1e-12 * Tc:
            raise ParameterError(f"sites[{s.name}].controller.period", s.controller.period,
                                 f"the control period {Tc:g} s")
    labels = [s.label for s in sensors]
    missing = [lb for lb in world.position_labels() if lb not in labels]
    if missing:
        raise ParameterError("sensors", labels, f"a position sensor for each device ({missing})")
    owner_site = {}
    for si, s in enumerate(sites):
        for i in s.devices:
            owner_site[i] = si
    return owner_site


def merge_site_channels(channels: dict[str, float], site_channels: Mapping[str, float], si: int,
                   name: str, multi: bool, dev_cmd: dict[str, int],
                   plan: dict[str, str | None] | None = None) -> None:
    """Add the channels of site ``si`` (``name``) to ``channels`` (see :func:`simulate_sites`:
    each device's commands from its owner, the rest prefixed with the site when ``multi``).
    ``plan``: the site's own memo of each key's name in ``channels`` (None: left out), filled
    as keys come (the same site, ``multi`` and ``dev_cmd`` on every call)."""
    if plan is None:
        plan = {}
    for key, val in site_channels.items():
        if key in plan:
            dest = plan[key]
        else:
            dest = plan[key] = _merged_name(key, si, name, multi, dev_cmd)
        if dest is not None:
            channels[dest] = val


def _merged_name(key: str, si: int, name: str, multi: bool, dev_cmd: dict[str, int]
                 ) -> str | None:
    """The name site ``si``'s channel ``key`` has in the merged channels (None: left out)."""
    base = key[:-4] if key.endswith("_req") else key
    if key.startswith("tau_") and base not in dev_cmd:
        return None  # the generalized forces repeat the commands
    if not multi:
        return key
    if base in dev_cmd:
        return key if dev_cmd[base] == si else None
    return f"{name}_{key}"


def _record_row(C: FloatArray, k: int, channels: dict[str, float], keys: list[str]) -> None:
    """Row k of the recorded channels ``C``: each of ``keys`` (the first step's), NaN where
    ``channels`` has none (their values in order when their keys are ``keys``, as usual)."""
    if list(channels) == keys:
        C[k] = list(channels.values())
    else:
        C[k] = [channels.get(key, math.nan) for key in keys]


def _advance(world: SiteWorld, bank: SensorBank, y: FloatArray, t: float, u: FloatArray, h: float,
             n_sub: int, due: list[list[int]]) -> tuple[FloatArray, dict[str, FloatArray]]:
    """One control period of the world under the held command ``u`` with the sensors sampling
    at their ticks; the new state and the measurements the controllers read next."""
    n_ticks = len(due)
    states = world.integrate_ticks(y, t, u, h, n_sub, n_ticks)
    tick_t = np.asarray(t + h * n_sub * np.arange(1, n_ticks + 1), dtype=float)
    rows = world.sample_many(tick_t, states)
    for j in range(n_ticks):
        if due[j]:
            bank.sample(float(tick_t[j]), rows[j], due[j])
    return states[-1].copy(), bank.read()


def _periods(world: SiteWorld, bank: SensorBank, sensors: Sequence[Sensor], seed: int, h: float,
             n_sub: int, due: list[list[int]], n_ctrl: int
             ) -> Callable[[FloatArray, float, FloatArray], tuple[FloatArray,
                                                                  dict[str, FloatArray]]]:
    """The control period ``advance(y, t, u)``: the world's compiled one where the engine
    installed it (``world.compiled_ticks``: the teleoperator's, engine.teleop_ticks; it takes
    over ``bank`` after its first sample and read, and gives the same values) or
    :func:`_advance`."""
    ticks = getattr(world, "compiled_ticks", None)
    advance = None if ticks is None else ticks.start(bank, sensors, seed, h, n_sub, due, n_ctrl)
    if advance is not None:
        return advance
    return lambda y, t, u: _advance(world, bank, y, t, u, h, n_sub, due)


def trajectory_channels(world: SiteWorld, T: FloatArray, Y: FloatArray, labels: list[str],
              meas_rec: FloatArray, recorded: dict[str, FloatArray]) -> dict[str, FloatArray]:
    """The recorded channels: time, the world's signals, the measurements, the controllers'."""
    out_ch: dict[str, FloatArray] = {"t": T}
    out_ch.update(world.signals(T, Y))
    for j, lb in enumerate(labels):
        out_ch[f"{lb}_meas"] = meas_rec[:, j]
    out_ch.update(recorded)
    return out_ch


def site_specs(world: SiteWorld, sites: Sequence[Site], sensors: Sequence[Sensor], multi: bool,
           dev_cmd: dict[str, int], lost_names: dict[tuple[int, int], str]
           ) -> dict[str, ChannelSpec]:
    """Units and meanings of the channels :func:`simulate_sites` records."""
    specs: dict[str, ChannelSpec] = {"t": ChannelSpec("s", "time of the control sample")}
    specs.update(world.signal_specs())
    for sn in sensors:
        bspec = specs.get(sn.signal)
        specs[f"{sn.label}_meas"] = ChannelSpec(bspec.unit if bspec else "",
                                                f"measured {sn.signal} (fresh, on its own side)")
    for s in sites:
        for key, spec in s.controller.channel_specs(world.n_u, "N").items():
            base = key[:-4] if key.endswith("_req") else key
            if not multi or base in dev_cmd:
                specs[key] = spec
            else:
                specs[f"{s.name}_{key}"] = ChannelSpec(spec.unit, f"{spec.description} "
                                                       f"(site '{s.name}')")
    for (a, b), nm in lost_names.items():
        specs[nm] = ChannelSpec("1", f"1 when the packet from '{sites[a].name}' to "
                                f"'{sites[b].name}' was lost (the last value is held)")
    return specs


def site_meta(meta: dict[str, Any] | None, timing: Timing, n_ctrl: int, seed: int, link: Link,
              sites: Sequence[Site]) -> dict[str, Any]:
    """The trajectory metadata of :func:`simulate_sites`."""
    multi = len(sites) > 1
    Tc = timing.control_period
    m = dict(meta or {})
    m.update({"control_period": Tc, "integration_step": timing.integration_step,
              "duration": n_ctrl * Tc, "seed": seed, "link_delay": link.delay if multi else 0.0,
              "link_loss": link.loss if multi else 0.0, "sites": [s.name for s in sites]})
    return m


def simulate_sites(
    world: SiteWorld,
    sites: Sequence[Site],
    sensors: Sequence[Sensor],
    timing: Timing,
    *,
    link: Link | None = None,
    seed: int = 0,
    tau_init: ArrayLike | None = None,
    progress: Callable[[float], None] | None = None,
    meta: dict[str, Any] | None = None,
) -> Trajectory:
    """Run the split (or, with one site, centralized) sampled-data loop (module docstring).

    Args:
        world: the compound world of axes, operators and walls.
        sites: the sites; together they own every device exactly once.
        sensors: the position sensors the world needs (``world.position_labels()``, e.g.
            ``x_<device>``) and any force sensors; each belongs to the device of its signal.
        timing: control period, integration step, duration.
        link: the link between sites (None: ideal). Ignored with a single site.
        seed: sensor-noise seed.
        tau_init: generalized force applied before t = 0 (seeds every site's estimate).
        progress: called with the fraction done.

    Channels: the world's true signals, ``<label>_meas`` (the owning site's fresh
    measurement), the controller channels (with one site unprefixed; with several, prefixed
    ``<site>_``, except each device's commands (the controller's command names, e.g.
    ``f_<device>`` / ``f_<device>_req``), taken from the site that owns it) and
    ``lost_<src>_<dst>``.
    """
    Tc = timing.control_period
    owner_site = site_owners(world, sites, sensors, Tc)
    link = link or Link()
    d = link.delay_steps(Tc)
    labels = [s.label for s in sensors]
    sensor_site = [owner_site[world.signal_owner(s.signal)] for s in sensors]
    site_labels = [[lb for lb, ss in zip(labels, sensor_site) if ss == si]
                   for si in range(len(sites))]

    n_sub, due = sensor_schedule(sensors, timing)
    check_integration_step(world, Tc, timing.integration_step)
    n_ctrl = control_steps(timing)
    bank = SensorBank(sensors, seed)
    rng = np.random.default_rng([int(link.seed), 104729])
    y = world.initial_state()
    bank.sample(0.0, world.sample(0.0, y), range(len(sensors)))
    meas = bank.read()
    advance = _periods(world, bank, sensors, seed, timing.integration_step, n_sub, due, n_ctrl)
    for s in sites:
        s.controller.reset(Measurement(0.0, _assemble(meas, world)), tau_init)
    multi = len(sites) > 1
    pairs = [(a, b) for a in range(len(sites)) for b in range(len(sites)) if a != b]
    integ = {lb: np.zeros(1) for lb in labels}
    # the sample each integral advances with: the last finite one (a faulted sample, NaN, is
    # held over like a lost packet, so one bad sample cannot poison the integral for good)
    held = {lb: np.where(np.isfinite(meas[lb]), meas[lb], 0.0) for lb in labels}
    zero_int = [{lb + INTEGRAL_SUFFIX: integ[lb] for lb in site_labels[a]}
                for a in range(len(sites))]
    hist = [deque([zero_int[a]] * (d + 1), maxlen=d + 1) for a in range(len(sites))]
    chans = {
        (a, b): _Channel({**{lb: meas[lb] for lb in site_labels[a]}, **zero_int[a]}, d, Tc)
        for a, b in pairs
    }
    lost_names = {(a, b): f"lost_{sites[a].name}_{sites[b].name}" for a, b in pairs}
    cmd_names = sites[0].controller.command_names(world.n_u)
    dev_cmd = {cmd_names[c]: owner_site[i] for i in range(world.n_devices)
               for c in world.command_indices(i)}
    site_cmds = [[c for i in s.devices for c in world.command_indices(i)] for s in sites]

    Y, T = np.empty((n_ctrl, world.n_state)), np.empty(n_ctrl)
    meas_rec = np.empty((n_ctrl, len(labels)))
    keys: list[str] | None = None
    plans: list[dict[str, str | None]] = [{} for _ in sites]  # merge_site_channels' memos
    C: FloatArray | None = None
    u = np.zeros(world.n_u)
    report_every = max(1, n_ctrl // 200)
    for k in range(n_ctrl):
        t = k * Tc
        channels: dict[str, float] = {}
        if multi:
            for lb in labels:
                held[lb] = np.where(np.isfinite(meas[lb]), meas[lb], held[lb])
                integ[lb] = integ[lb] + Tc * held[lb]
            pkts = []
            views: list[dict[str, FloatArray]] = []
            for a in range(len(sites)):
                own = {lb: meas[lb] for lb in site_labels[a]}
                ints = {lb + INTEGRAL_SUFFIX: integ[lb] for lb in site_labels[a]}
                hist[a].append(ints)
                pkts.append({**own, **ints})
                views.append({**own, **hist[a][0]})  # own integrals with the link's delay
            draws = rng.random(len(pairs)) if link.loss > 0 else np.ones(len(pairs))
            for (a, b), r in zip(pairs, draws):
                lost = bool(r < link.loss)
                views[b].update(chans[(a, b)].transfer(pkts[a], lost))
                channels[lost_names[(a, b)]] = float(lost)
        else:
            views = [meas]
        for si, s in enumerate(sites):
            out = s.controller.step(Measurement(t, _assemble(views[si], world)))
            for c in site_cmds[si]:  # the site's devices' commands
                u[c] = out.u[c]
            merge_site_channels(channels, out.channels, si, s.name, multi, dev_cmd, plans[si])
        if keys is None:
            keys = list(channels)
            C = np.full((n_ctrl, len(keys)), np.nan)
        _record_row(C, k, channels, keys)  # type: ignore[arg-type]
        meas_rec[k] = [float(meas[lb][0]) for lb in labels]
        Y[k] = y
        T[k] = t
        y, meas = advance(y, t, u)
        if progress is not None and (k % report_every == 0 or k == n_ctrl - 1):
            progress((k + 1) / n_ctrl)
    if keys is None or C is None:  # pragma: no cover - n_ctrl >= 1 was checked
        raise RuntimeError("no control step was taken")
    recorded = dict(zip(keys, C.T))
    return Trajectory(trajectory_channels(world, T, Y, labels, meas_rec, recorded),
                      site_specs(world, sites, sensors, multi, dev_cmd, lost_names),
                      site_meta(meta, timing, n_ctrl, seed, link, sites))
