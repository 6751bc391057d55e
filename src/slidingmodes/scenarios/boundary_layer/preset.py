"""Scenario ``boundary-layer``: is the discrete-time sliding layer O(T^2) or O(T)? (physics notes B).

The paper (Sec. II-A, after eq. (9)) says that with Psi proportional to sigma the discrete-time law
(8) keeps the motion in an o(T^2) vicinity of the manifold, and that a relay gives o(T). This study
measures it. Plant m x'' + n = tau with m = 1 kg and n = 2 x' + 10 sin x + 2 sin 3t + cos(7t + 0.5),
reference x_ref = 0.5 sin 2t + 0.2 sin 5t, manifold sigma = G e + e' with G = 20 1/s, starting on
the manifold. Each law runs at every sample time T; sup |sigma| is taken over t in [2, 6] s at every
integration substep (and, separately, at the sample instants), and the log-log slope is fitted.

Laws (keys of the metrics):

* ``relay``         -- pure relay tau = -U sign(sigma), U = 60 N (no equivalent control),
* ``relay_eq``      -- previous-sample equivalent control + relay K sign(sigma), K = 20 m/s^2,
* ``fixed_D``       -- eq. (8) with Psi = D sigma, D = 50 1/s fixed,
* ``DT_0.5``        -- eq. (8) with D = 0.5 / T, e' from the backward difference of e,
* ``deadbeat``      -- eq. (8) with D = 1 / T (deadbeat),
* ``deadbeat_m0.8`` / ``deadbeat_m1.2`` -- deadbeat with the nominal mass 0.8 m / 1.2 m,
* ``deadbeat_diff`` -- (optional, a negative test) deadbeat with e' from the backward difference
  of e: expected to be unstable (physics notes B.2).
* ``finite_time``   -- (optional) previous-sample equivalent control + the finite-time law
  rho v^delta sigma / (sigma^T sigma) (physics notes A.3): not proportional to sigma, so its layer
  is not O(T^2) either.

What it shows: the O(T^2) layer holds only when the gain is scaled with the sampling rate
(D T = c held constant) and tau_eq is estimated from the previous sample; with a fixed D, or a
relay, the layer is O(T).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import field_validator

from slidingmodes.analysis.figures import pyplot, save
from slidingmodes.analysis.metrics import loglog_slope
from slidingmodes.control.controller import Level, SlidingModeController
from slidingmodes.control.estimators import EquivalentControlEstimate, NoEstimate
from slidingmodes.control.reaching import FiniteTime, Linear, ReachingLaw, Relay, SampledLinear
from slidingmodes.core.results import RunResult, ScenarioParams
from slidingmodes.core.trajectory import Trajectory
from slidingmodes.core.types import ChannelSpec, MetricSpec
from slidingmodes.engine import simulate
from slidingmodes.errors import FaultWarning, ParameterError, UnknownNameError
from slidingmodes.experiment.resources import check_estimate, run_estimate
from slidingmodes.experiment.scenario import ProgressFn, Scenario, param
from slidingmodes.manifolds.tracking import JointTask, TrackingManifold
from slidingmodes.plants.axis import Axis1D, axis_nonlinearity
from slidingmodes.references import Reference, Sinusoid, SumReference
from slidingmodes.sim.sampling import Timing
from slidingmodes.sim.sensors import Sensor
from slidingmodes.sim.world import OneDofWorld

LAWS = ("relay", "relay_eq", "fixed_D", "DT_0.5", "deadbeat", "deadbeat_m0.8", "deadbeat_m1.2")
OPTIONAL_LAWS = ("deadbeat_diff", "finite_time")
ALL_LAWS = LAWS + OPTIONAL_LAWS


class BoundaryLayerParams(ScenarioParams):
    """Parameters of ``boundary-layer`` (physics notes B.2/B.3)."""

    laws: list[str] = param(list(LAWS), "1", f"laws to run (from {', '.join(ALL_LAWS)})")
    T_values: list[float] = param([1e-4, 2e-4, 5e-4, 1e-3, 2e-3], "s", "sample times T")
    duration: float = param(6.0, "s", "simulated time per run", gt=0)
    window_start: float = param(2.0, "s", "start of the window for sup|sigma| (end: duration)", ge=0)
    substeps: int = param(20, "1", "RK4 integration steps per sample", ge=1)
    mass: float = param(1.0, "kg", "plant mass m", gt=0)
    G: float = param(20.0, "1/s", "manifold slope G", gt=0)
    relay_U: float = param(60.0, "N", "pure-relay amplitude U (tau = -U sign sigma)", gt=0)
    relay_K: float = param(20.0, "m/s^2", "relay gain K of relay_eq", gt=0)
    fixed_D: float = param(50.0, "1/s", "gain of the fixed-D law", gt=0)
    representative_T: float = param(1e-3, "s", "sample time whose sigma(t) goes in the trajectory",
                                    gt=0)
    ft_rho: float = param(20.0, "(m/s)^(2-2 delta)/s", "gain rho of the finite_time law", gt=0)
    ft_delta: float = param(0.5, "1", "exponent delta of the finite_time law, 1/2 <= delta < 1")

    @field_validator("ft_delta")
    @classmethod
    def _delta(cls, v: float) -> float:
        if not (0.5 <= v < 1.0):
            raise ParameterError("ft_delta", v, "1/2 <= delta < 1 (delta = 1 is the linear law)")
        return v

    @field_validator("laws")
    @classmethod
    def _laws(cls, v: list[str]) -> list[str]:
        if not v:
            raise ParameterError("laws", v, f"at least one of {', '.join(ALL_LAWS)}")
        for law in v:
            if law not in ALL_LAWS:
                raise UnknownNameError("law", law, ALL_LAWS)
        return v

    @field_validator("T_values")
    @classmethod
    def _ts(cls, v: list[float]) -> list[float]:
        if len(v) < 2 or any(not (t > 0) for t in v):
            raise ParameterError("T_values", v, "at least two sample times T > 0 [s]")
        return sorted(v)


def reference() -> Reference:
    """x_ref = 0.5 sin 2t + 0.2 sin 5t [m] (sin(w t) = cos(w t - pi/2))."""
    return SumReference(
        (Sinusoid(0.0, 0.5, 2.0, -math.pi / 2), Sinusoid(0.0, 0.2, 5.0, -math.pi / 2))
    )


def plant(p: BoundaryLayerParams) -> Axis1D:
    """m x'' + 2 x' + 10 sin x + 2 sin 3t + cos(7t + 0.5) = tau, starting on the manifold."""
    r, rd, _ = reference().evaluate(0.0)
    return Axis1D(
        p.mass,
        damping=2.0,
        sin_gain=10.0,
        disturbances=[(2.0, 3.0, 0.0), (1.0, 7.0, 0.5 + math.pi / 2)],
        x0=float(r[0]),
        v0=float(rd[0]),
    )


def build_law(law: str, T: float, p: BoundaryLayerParams) -> dict[str, Any]:
    """Plant, world, controller, sensors and timing of one (law, T) run."""
    ax = plant(p)
    world = OneDofWorld(ax)
    rate = "difference" if law in ("DT_0.5", "deadbeat_diff") else "velocity"
    manifold = TrackingManifold(JointTask([0], 1), reference(), p.G, error_rate=rate, name="x")
    mass_scale = {"deadbeat_m0.8": 0.8, "deadbeat_m1.2": 1.2}.get(law, 1.0)
    model = ax.nominal_model(mass_scale=mass_scale)
    estimator: Any = EquivalentControlEstimate()  # previous-sample tau_eq, eq. (8)
    reach: ReachingLaw
    if law == "relay":
        estimator, reach = NoEstimate(), Relay(p.relay_U / p.mass)
    elif law == "relay_eq":
        reach = Relay(p.relay_K)
    elif law == "fixed_D":
        reach = Linear(p.fixed_D)
    elif law == "DT_0.5":
        reach = SampledLinear(0.5)
    elif law == "finite_time":
        reach = FiniteTime(rho=p.ft_rho, delta=p.ft_delta)
    else:
        reach = SampledLinear(1.0)
    uses_velocity = rate == "velocity"
    controller = SlidingModeController(
        model,
        [Level("x", [manifold], reach)],
        estimator=estimator,
        period=T,
        position_signal="x",
        velocity_signal="v" if uses_velocity else None,
        command_names=["tau"],
        torque_names=["f"],
        initial_velocity=[ax.v0],
    )
    sensors = [Sensor("x"), Sensor("v")] if uses_velocity else [Sensor("x")]
    return {
        "plant": ax,
        "world": world,
        "controller": controller,
        "sensors": sensors,
        "timing": Timing(T, T / p.substeps, p.duration),
    }


def simulation(law: str, T: float, p: BoundaryLayerParams) -> dict[str, Any]:
    """The keyword arguments of the :func:`~slidingmodes.engine.simulate` call of one (law, T)
    run (every integration substep recorded)."""
    parts = build_law(law, T, p)
    return {"world": parts["world"], "controller": parts["controller"],
            "sensors": parts["sensors"], "timing": parts["timing"], "record": "integration"}


def true_sigma(traj: Trajectory, G: float) -> np.ndarray:
    """sigma = G (x - x_ref) + (x' - x_ref') from the true state, at every recorded instant."""
    ref = reference()
    t = traj["t"]
    r = np.zeros_like(t)
    rd = np.zeros_like(t)
    for part in ref.parts:  # type: ignore[attr-defined]
        arg = part.omega[0] * t + part.phase[0]
        r += part.offset[0] + part.amplitude[0] * np.cos(arg)
        rd += -part.amplitude[0] * part.omega[0] * np.sin(arg)
    return G * (traj["x"] - r) + (traj["v"] - rd)


def max_tau_eq_rate(p: BoundaryLayerParams) -> float:
    """max |d tau_eq / dt| over the window [N/s]; on the manifold tau_eq = m x_r'' + n(x_r, x_r', t)."""
    ax = plant(p)
    params = np.concatenate([np.zeros(5), ax.kernel_params()])
    ts = np.linspace(p.window_start, p.duration, 40001)
    ref = reference()
    tau = np.empty_like(ts)
    for i, t in enumerate(ts):
        r, rd, rdd = ref.evaluate(float(t))
        tau[i] = p.mass * rdd[0] + axis_nonlinearity(r[0], rd[0], float(t), params, 5)
    return float(np.max(np.abs(np.gradient(tau, ts))))


#: the order the paper claims for each law's layer (Sec. II-A after eq. (9), physics notes B.1):
#: sup |sigma| = O(T^order); the finite-time law is claimed NOT to reach O(T^2)
ORDER = {"relay": 1, "relay_eq": 1, "fixed_D": 1, "DT_0.5": 2, "deadbeat": 2,
         "deadbeat_m0.8": 2, "deadbeat_m1.2": 2}
#: a fitted slope within this of its order confirms it
SLOPE_TOLERANCE = 0.2
#: a layer within this relative deviation of its analytic value (physics notes B.1) confirms it
PREDICTION_TOLERANCE = 0.1


def prediction_error(sup: list[float | None], pred: list[float | None]) -> float:
    """max over T of |sup / predicted - 1| (NaN when the law has no analytic layer; inf when
    a run diverged)."""
    devs = []
    for v, pr in zip(sup, pred):
        if pr is None:
            continue
        devs.append(math.inf if v is None else abs(v / pr - 1.0))
    return max(devs) if devs else math.nan


def pass_flags(m: dict[str, Any], laws: list[str]) -> dict[str, bool]:
    """What the study claims, checked on what it measured: every law that should be stable is
    (deadbeat_diff, the negative test, diverges by design and fails the run through the
    divergence screen), each fitted slope is within SLOPE_TOLERANCE of the order the paper
    claims for it (finite_time: below 2 - SLOPE_TOLERANCE), and each analytic layer of
    physics notes B.1 agrees with the measured one within PREDICTION_TOLERANCE at every T.
    A flag whose value is undefined (a slope from fewer than two sample times, a diverged
    law's slope: its ``stable`` flag fails instead) is left out. Flags are named
    ``"<metric>[<law>] <criterion>"`` (the laws' names hold dots)."""
    flags: dict[str, bool] = {}

    def check(name: str, value: Any, test: Any) -> None:
        if isinstance(value, (int, float)) and math.isfinite(value):
            flags[name] = bool(test(float(value)))

    for law in laws:
        if law == "deadbeat_diff":
            continue
        flags[f"stable[{law}] (sup |sigma| bounded at every T)"] = bool(m["stable"][law])
        slope = m["slope"][law]
        if law in ORDER:
            k = ORDER[law]
            check(f"slope[{law}] = {k} +- {SLOPE_TOLERANCE:g} (O(T^{k}))", slope,
                  lambda v, k=k: abs(v - k) < SLOPE_TOLERANCE)
        elif law == "finite_time":
            check(f"slope[{law}] < {2 - SLOPE_TOLERANCE:g} (not O(T^2))", slope,
                  lambda v: v < 2 - SLOPE_TOLERANCE)
        err = m["prediction_error"].get(law)
        if err is not None and not math.isnan(err):
            flags[f"prediction_error[{law}] < {PREDICTION_TOLERANCE:g}"] = (
                err < PREDICTION_TOLERANCE)
    return flags


def predicted(law: str, T: float, p: BoundaryLayerParams, rate: float) -> float:
    """The analytic layer thickness of physics notes B.1 (NaN where none is stated)."""
    m = p.mass
    if law == "fixed_D":
        return T * rate / (m * p.fixed_D)
    if law == "deadbeat":
        return T * T * rate / m
    if law == "DT_0.5":
        return T * T * rate / (m * 0.5)
    if law == "relay_eq":
        return T * p.relay_K
    return math.nan


METRIC_SPECS = {
    "T": MetricSpec("s", "sample times"),
    "sup_sigma": MetricSpec("m/s", "sup |sigma| over the window at every integration substep"),
    "sup_sigma_samples": MetricSpec("m/s", "sup |sigma| at the sample instants only"),
    "slope": MetricSpec("1", "fitted log-log slope of sup|sigma| against T (2: O(T^2), 1: O(T))"),
    "slope_samples": MetricSpec("1", "the same slope from the sample-instant sup"),
    "predicted": MetricSpec("m/s", "analytic layer of physics notes B.1 (null where none)"),
    "stable": MetricSpec("1", "false when sup|sigma| grew without bound (diverged or > 1e3)"),
    "max_tau_eq_rate": MetricSpec("N/s", "max |d tau_eq/dt| on the manifold over the window"),
    "fault_runs": MetricSpec("1", "runs of the law in which a non-finite state made the controller "
                             "hold its command (a diverged loop)"),
    "prediction_error": MetricSpec("1", "max over T of |sup|sigma| / predicted - 1|, for the laws "
                                   "with an analytic layer (inf: a run diverged)"),
    "pass": MetricSpec("1", "the study's claims checked on its measurements (pass_flags)"),
}


class BoundaryLayer(Scenario):
    name = "boundary-layer"
    summary = "discrete-time layer: sup|sigma| vs T for relay, fixed-D, D*T = c, deadbeat laws"
    Params = BoundaryLayerParams

    def channel_docs(self) -> dict[str, tuple[str, str]]:
        docs = {"t": ("s", "time (every integration substep at representative_T)")}
        for law in ALL_LAWS:
            docs[f"sigma_{law}"] = ("m/s", f"true sigma(t) of law '{law}' at representative_T")
        docs["study.parquet"] = ("", "table: law_index, T, sup_sigma, sup_sigma_samples, predicted")
        return docs

    def parameters(self, overrides: Mapping[str, Any] | None = None) -> ScenarioParams:
        """The study's parameters; every run's size is checked here, before any runs (each
        records every integration step: issue 13.8)."""
        p = super().parameters(overrides)
        assert isinstance(p, BoundaryLayerParams)
        for law in p.laws:
            for T in p.T_values:
                parts = build_law(law, T, p)
                est = run_estimate(parts["timing"], parts["world"], parts["sensors"],
                                   [parts["controller"]], "integration")
                check_estimate(est, where=f"{self.name} (law {law!r}, T = {T:g} s)")
        return p

    def first_point(self, p: Any) -> dict[str, Any]:
        """The study's first simulation (:func:`simulation` of its first law at its first T):
        what the first run's kernels are compiled from before the study starts
        (:mod:`slidingmodes.experiment.warmup`)."""
        return simulation(p.laws[0], sorted(p.T_values)[0], p)

    def execute(self, p: Any, progress: ProgressFn | None = None) -> RunResult:
        Ts = list(p.T_values)
        T_rep = min(Ts, key=lambda x: abs(math.log(x / p.representative_T)))
        rate = max_tau_eq_rate(p)
        sup: dict[str, list[float | None]] = {}
        sup_s: dict[str, list[float | None]] = {}
        pred: dict[str, list[float | None]] = {}
        stable: dict[str, bool] = {}
        rep: dict[str, np.ndarray] = {}
        rep_t: np.ndarray | None = None
        rows: list[tuple[float, float, float, float, float]] = []
        faults: dict[str, int] = {}
        n_runs = len(p.laws) * len(Ts)
        done = 0
        for li, law in enumerate(p.laws):
            sup[law], sup_s[law], pred[law] = [], [], []
            ok = True
            for T in Ts:
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always", FaultWarning)
                    traj = simulate(**simulation(law, T, p))
                faults[law] = faults.get(law, 0) + sum(
                    1 for w in caught if issubclass(w.category, FaultWarning))
                s = true_sigma(traj, p.G)
                win = traj["t"] >= p.window_start
                per = p.substeps  # rows: t_0, then every substep; samples every `per`
                samples = np.zeros(traj.n, dtype=bool)
                samples[::per] = True
                val = float(np.max(np.abs(s[win]))) if np.all(np.isfinite(s[win])) else math.inf
                val_s = float(np.max(np.abs(s[win & samples]))) if math.isfinite(val) else math.inf
                if not math.isfinite(val) or val > 1e3:
                    ok = False
                sup[law].append(val if math.isfinite(val) else None)
                sup_s[law].append(val_s if math.isfinite(val_s) else None)
                pr = predicted(law, T, p, rate)
                pred[law].append(pr if math.isfinite(pr) else None)
                rows.append((float(li), T, val, val_s, pr))
                if T == T_rep:
                    rep[law] = np.where(np.isfinite(s), s, np.nan)
                    rep_t = traj["t"]
                done += 1
                if progress is not None:
                    progress(done / n_runs)
            stable[law] = ok
        slope = {
            law: loglog_slope(np.array(Ts), np.array([v if v is not None else np.nan
                                                      for v in sup[law]]))
            for law in p.laws
        }
        slope_s = {
            law: loglog_slope(np.array(Ts), np.array([v if v is not None else np.nan
                                                      for v in sup_s[law]]))
            for law in p.laws
        }
        for law in p.laws:
            if not stable[law]:
                slope[law] = math.nan
                slope_s[law] = math.nan
        metrics: dict[str, Any] = {
            "T": Ts,
            "sup_sigma": sup,
            "sup_sigma_samples": sup_s,
            "slope": slope,
            "slope_samples": slope_s,
            "predicted": pred,
            "stable": stable,
            "max_tau_eq_rate": rate,
            "fault_runs": {law: faults.get(law, 0) for law in p.laws},
            "prediction_error": {law: prediction_error(sup[law], pred[law]) for law in p.laws
                                 if any(v is not None for v in pred[law])},
        }
        metrics["pass"] = pass_flags(metrics, list(p.laws))
        if rep_t is None:  # pragma: no cover - T_rep is one of Ts
            raise RuntimeError("representative run missing")
        ch = {"t": rep_t}
        specs = {"t": ChannelSpec("s", "time")}
        for law, s in rep.items():
            ch[f"sigma_{law}"] = s
            specs[f"sigma_{law}"] = ChannelSpec("m/s", f"true sigma of '{law}' at T = {T_rep:g} s")
        traj_rep = Trajectory(ch, specs, {"scenario": self.name, "T": T_rep})
        arr = np.array(rows)
        table = Trajectory(
            {"law_index": arr[:, 0], "T": arr[:, 1], "sup_sigma": arr[:, 2],
             "sup_sigma_samples": arr[:, 3], "predicted": arr[:, 4]},
            {"law_index": ChannelSpec("1", "index into meta 'laws'"),
             "T": ChannelSpec("s", "sample time"),
             "sup_sigma": ChannelSpec("m/s", "sup |sigma|, every substep"),
             "sup_sigma_samples": ChannelSpec("m/s", "sup |sigma|, sample instants"),
             "predicted": ChannelSpec("m/s", "analytic layer (NaN where none)")},
            {"laws": list(p.laws)},
        )
        return RunResult(self.name, p, traj_rep, metrics, METRIC_SPECS, tables={"study": table})

    def figures(self, result: RunResult, outdir: Path) -> list[Path]:
        plt = pyplot()
        m = result.metrics
        Ts = np.array(m["T"])
        fig, ax = plt.subplots(figsize=(8, 6))
        colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        for i, (law, vals) in enumerate(m["sup_sigma"].items()):
            y = np.array([v if v is not None else np.nan for v in vals], dtype=float)
            c = colors[i % len(colors)]
            ok = np.isfinite(y) & (y > 0)
            sl = m["slope"].get(law)
            lab = f"{law} (slope {sl:.2f})" if sl is not None and math.isfinite(sl) else \
                f"{law} (unstable)"
            ax.loglog(Ts[ok], y[ok], "o", color=c, label=lab)
            if ok.sum() >= 2:
                k, b = np.polyfit(np.log(Ts[ok]), np.log(y[ok]), 1)
                ax.loglog(Ts, np.exp(b) * Ts**k, "-", color=c, lw=1)
            pr = np.array([v if v is not None else np.nan for v in m["predicted"][law]], float)
            if np.isfinite(pr).any():
                ax.loglog(Ts, pr, ":", color=c, lw=1)
        ax.set_xlabel("sample time T [s]")
        ax.set_ylabel(r"sup $|\sigma|$ over t in window [m/s]")
        ax.set_title("discrete-time boundary layer (dotted: analytic, physics notes B.1)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        return [save(fig, outdir / "boundary_layer_loglog.png")]


#: the study (what the home's ``study.toml`` runs)
STUDY = BoundaryLayer
