"""Deploying a scenario's controller: the parts built from the scenario, the run on the runtime
against a robot, and the deployed run's trajectory and metrics.

:func:`plan` builds the scenario exactly as a simulated run does
(:func:`~slidingmodes.experiment.build.build_experiment`) and keeps what a deployment needs: the
controller (stepped by the engine its ``engine`` setting chooses, as in simulation), the world
and sensors (the emulator runs them; here they give the layout and the trajectory's channels),
the period, the initial command and the safe command. Supported: single-plant experiments
(analytic, Pinocchio or MuJoCo worlds) and compound plants with one (centralized) controller
site; a split controller over a link is refused (on a deployment the network is the link).

:func:`deployed_trajectory` turns the runtime's telemetry into a trajectory with the channels of
a simulated run (the world's signals computed from the robot's reported states, the measurements,
the controller's channels) plus the runtime's own ``rt_*`` channels; :func:`deployed_metrics` runs
the scenario's preset on it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..analysis.chatter import add_actuator_health
from ..control.controller import SlidingModeController
from ..core.results import RunResult
from ..core.trajectory import Trajectory
from ..core.types import ChannelSpec, FloatArray, Measurement, MetricSpec
from ..engine.step import for_run
from ..errors import ConfigError, ParameterError
from ..experiment.build import build_experiment
from ..experiment.build_checks import generic_metrics
from ..experiment.built import BuiltRun, BuiltSites
from ..experiment.files import ExperimentScenario
from ..experiment.scenario import Scenario
from ..experiment.schema import Experiment
from ..sim.sampling import Timing
from ..sim.sensors import Sensor
from ..sim.simulate import assemble_trajectory
from ..sim.stability import check_integration_step
from .loop import RuntimeResult
from .plant import EmulatedPlant
from .protocol import Layout
from .safety import SafeCommand
from .telemetry import COLUMNS

#: the shortest control period the Python runtime keeps over UDP on 127.0.0.1 [s]
#: (docs/runtime.md: the measured compute and round-trip times)
MIN_PERIOD = 1e-3


@dataclass
class DeployPlan:
    """What :func:`plan` builds (module docstring)."""

    scenario: Scenario
    params: Any
    experiment: Experiment
    parts: BuiltRun | BuiltSites
    controller: SlidingModeController
    world: Any
    sensors: list[Sensor]
    timing: Timing
    tau_init: FloatArray
    u_init: FloatArray
    layout: Layout
    sites: bool

    @property
    def period(self) -> float:
        return self.timing.control_period

    def adapt(self, signals: dict[str, FloatArray]) -> dict[str, FloatArray]:
        """The controller's signals from the measured ones (a compound plant's ``q``)."""
        if not self.sites:
            return signals
        sig = dict(signals)
        sig["q"] = self.world.measured_q(signals)
        return sig

    def plant(self) -> EmulatedPlant:
        """The world, sensors and initial command as an emulated plant (what robot-sim runs)."""
        return EmulatedPlant(self.world, self.sensors, self.timing, self.u_init,
                             seed=int(getattr(self.experiment, "seed", 0) or 0))

    def safe(self, damping: float = 0.0) -> SafeCommand:
        c = self.controller
        return SafeCommand(c.model, c.actuation, c.position_signal, c.velocity_signal, damping)


def plan(scenario: Scenario, overrides: dict[str, Any] | None = None, *,
         duration: float | None = None, min_period: float = MIN_PERIOD) -> DeployPlan:
    """Build what a deployment of ``scenario`` needs (module docstring); ``duration`` [s] sets
    the scenario's ``duration`` parameter (or the run's timing when it has none). Refuses,
    before anything runs, a period shorter than ``min_period``."""
    if not isinstance(scenario, ExperimentScenario):
        raise ConfigError(f"'{scenario.name}' is a study of many runs; deploy runs one "
                          "experiment (a built-in experiment or a scenario file)")
    ov = dict(overrides or {})
    fields = scenario.Params.model_fields
    if duration is not None and "duration" in fields:
        ov["duration"] = duration
    p = scenario.parameters(ov)
    exp = scenario.experiment(p)
    parts = build_experiment(exp, scenario.base_dir)
    if not isinstance(parts, (BuiltRun, BuiltSites)):
        raise ConfigError(f"'{scenario.name}' has [[cases]]; deploy runs one experiment")
    timing = parts.timing
    if duration is not None and "duration" not in fields:
        timing = dataclasses.replace(timing, duration=float(duration))
    T = timing.control_period
    if T < min_period * (1 - 1e-9):
        name = "T" if "T" in fields else "control_period"
        raise ParameterError(name, T, f">= {min_period:g} s: the Python runtime over UDP keeps "
                             f"no shorter period (its feasible minimum is {min_period:g} s); "
                             f"deploy with --set {name}={min_period:g} or longer, keeping the "
                             "scenario's own checks (e.g. D T < 2)")
    check_integration_step(parts.world, T, timing.integration_step)  # as a simulated run does
    sites = isinstance(parts, BuiltSites)
    if sites and len(parts.sites) != 1:  # type: ignore[union-attr]
        raise ConfigError(f"'{scenario.name}' splits its controller into sites over a link; "
                          "deploy runs the centralized controller (--set split=false and no "
                          "link delay or loss: on a deployment the network is the link)")
    ctrl = parts.sites[0].controller if isinstance(parts, BuiltSites) else parts.controller
    tau_init = np.asarray(parts.tau_init, dtype=float)
    u_init = np.asarray(ctrl.actuation.command(tau_init), dtype=float)
    dp = DeployPlan(scenario, p, exp, parts, ctrl, parts.world, list(parts.sensors), timing,
                    tau_init, u_init, Layout(0, (), 0), sites)
    dp.layout = dp.plant().layout
    return dp


def warm_controller(dp: DeployPlan) -> SlidingModeController:
    """The controller the runtime steps (compiled where the engine supports it), stepped twice
    on the initial measurement so that nothing compiles during the loop."""
    ctrl = for_run(dp.controller)
    pl = dp.plant()
    meas = Measurement(0.0, dp.adapt(pl.meas))
    ctrl.reset(meas, dp.tau_init)
    ctrl.step(meas)
    ctrl.step(Measurement(dp.period, meas.signals))
    return ctrl


# ------------------------------------------------------------------------------- outputs
def _runtime_channels(res: RuntimeResult, rows: NDArray[np.intp]) -> tuple[
        dict[str, FloatArray], dict[str, ChannelSpec]]:
    tel = res.telemetry
    ch: dict[str, FloatArray] = {}
    specs: dict[str, ChannelSpec] = {}
    fixed = tel.fixed[rows]
    for j, (name, (unit, what)) in enumerate(COLUMNS.items()):
        if name in ("robot_t", "phase"):
            continue
        key = "rt_t_controller" if name == "t" else f"rt_{name}"
        ch[key] = fixed[:, j]
        specs[key] = ChannelSpec(unit, f"runtime: {what}")
    for i in range(tel.command.shape[1]):
        ch[f"rt_command_{i}"] = tel.command[rows, i]
        specs[f"rt_command_{i}"] = ChannelSpec("", f"runtime: command {i} written to the robot "
                                               "(after the rate limiter)")
    return ch, specs


def deployed_trajectory(dp: DeployPlan, ctrl: SlidingModeController, res: RuntimeResult
                        ) -> Trajectory:
    """The deployed run as a trajectory (module docstring): the control cycles' rows, at the
    robot's time stamps."""
    tel = res.telemetry
    sel = tel.rows()
    idx = np.arange(tel.capacity)[sel] if isinstance(sel, slice) else sel
    phase = tel.fixed[idx, list(COLUMNS).index("phase")]
    rows = idx[phase == 0.0]
    T_robot = tel.fixed[rows, list(COLUMNS).index("robot_t")]
    Y = tel.state[rows]
    C = tel.values[rows]
    meas = {lb: tel.meas[rows, a:b] for lb, a, b in _offsets(tel.measurements)}
    meta = {"scenario": dp.experiment.name, "deployed": True}
    keys = list(res.channel_keys)
    if not dp.sites:
        traj = assemble_trajectory(dp.world, ctrl, dp.sensors, dp.timing, T_robot, Y, C, keys,
                                   meas, seed=0, record="control", meta=meta)
    else:
        traj = _sites_trajectory(dp, ctrl, T_robot, Y, C, keys, meas, meta)
    extra, specs = _runtime_channels(res, rows)
    return traj.with_channels(extra, specs)


def _offsets(measurements: list[tuple[str, int]]) -> list[tuple[str, int, int]]:
    out = []
    o = 0
    for lb, n in measurements:
        out.append((lb, o, o + n))
        o += n
    return out


def _sites_trajectory(dp: DeployPlan, ctrl: SlidingModeController, T: FloatArray,
                      Y: FloatArray, C: FloatArray, keys: list[str],
                      meas: dict[str, FloatArray], meta: dict[str, Any]) -> Trajectory:
    """The channels :func:`~slidingmodes.sim.link.simulate_sites` records with one site."""
    w = dp.world
    cmd_names = set(ctrl.command_names(w.n_u))
    ch: dict[str, FloatArray] = {"t": T}
    ch.update(w.signals(T, Y))
    specs: dict[str, ChannelSpec] = {"t": ChannelSpec("s", "time of the control sample")}
    specs.update(w.signal_specs())
    for s in dp.sensors:
        ch[f"{s.label}_meas"] = meas[s.label][:, 0]
        spec = specs.get(s.signal)
        specs[f"{s.label}_meas"] = ChannelSpec(spec.unit if spec else "",
                                               f"measured {s.signal}")
    for j, key in enumerate(keys):
        base = key[:-4] if key.endswith("_req") else key
        if key.startswith("tau_") and base not in cmd_names:
            continue
        ch[key] = C[:, j]
    specs.update({k: v for k, v in ctrl.channel_specs(w.n_u, "N").items() if k in ch})
    m = dict(meta)
    m.update({"control_period": dp.period, "integration_step": dp.timing.integration_step,
              "duration": float(T[-1] + dp.period) if T.size else 0.0, "sites": ["central"]})
    return Trajectory(ch, specs, m)


def deployed_metrics(dp: DeployPlan, traj: Trajectory) -> RunResult:
    """The scenario's own metrics (its preset, its ``[[metrics]]``) on the deployed run."""
    sc = dp.scenario
    if not isinstance(sc, ExperimentScenario):  # pragma: no cover - plan() refused it
        raise ConfigError("deploy runs an experiment")
    exp = dp.experiment
    pre = sc.preset(exp)
    options = dict(exp.preset_options)
    if pre is not None:
        fin = pre.finish(traj, exp, dp.parts, options, None)
        res = RunResult(sc.name, dp.params, fin.trajectory, fin.metrics, fin.metric_specs,
                        tables=fin.tables)
    else:
        res = RunResult(sc.name, dp.params, traj, {}, {})
    if exp.metrics:
        res.metrics.update(generic_metrics(res.trajectory, exp.metrics))
        res.metric_specs.update({d.name: MetricSpec(d.unit, d.description or d.kind)
                                 for d in exp.metrics})
    add_actuator_health(res.metrics, res.metric_specs, res.trajectory)  # as Scenario.run does
    res.extra["deployed"] = True
    return res


def percentiles(x: FloatArray) -> dict[str, float]:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"p50": math.nan, "p99": math.nan, "p999": math.nan, "max": math.nan}
    p50, p99, p999 = np.percentile(x, [50, 99, 99.9])
    return {"p50": float(p50), "p99": float(p99), "p999": float(p999), "max": float(x.max())}


def runtime_summary(dp: DeployPlan, res: RuntimeResult, *, rate_limit: float,
                    duration: float) -> dict[str, Any]:
    """runtime.json: counters, period and compute percentiles [s], the largest command rate
    [command unit/s] (each written command against the command the robot reported applying,
    over one period) and the stop reason."""
    tel = res.telemetry
    cols = list(COLUMNS)
    sel = tel.rows()
    fixed = tel.fixed[sel]
    ctrl_rows = fixed[:, cols.index("phase")] == 0.0
    per = percentiles(fixed[ctrl_rows, cols.index("period")])
    comp = percentiles(fixed[ctrl_rows, cols.index("compute")])
    cmd = tel.command[sel]
    ref = tel.reference[sel]
    rate = float(np.max(np.abs(cmd - ref)) / dp.period) if cmd.size else 0.0
    c = res.counters
    return {
        "stop_reason": res.stop_reason,
        "message": res.message,
        "cycles": int(c["cycles"]),
        "missed": int(c["missed"]),
        "late": int(c["late"]),
        "max_consecutive_missed": int(c["max_consecutive_missed"]),
        "period_p50": per["p50"], "period_p99": per["p99"], "period_p999": per["p999"],
        "period_max": per["max"],
        "compute_p50": comp["p50"], "compute_p99": comp["p99"], "compute_max": comp["max"],
        "max_torque_rate": rate,
        "rate_limit": rate_limit,
        "limited": int(c["limited"]),
        "clamped": int(c["clamped"]),
        "timeouts": int(c["timeouts"]),
        "stale": int(c["stale"]),
        "dropped": int(c["dropped"]),
        "safe_reached": bool(res.safe_reached),
        "stop_ramp_cycles": int(np.sum(~ctrl_rows)),
        "period": dp.period,
        "duration": duration,
        "telemetry_dropped": tel.dropped,
    }
