"""Scenario ``bilateral-delay``: how transparency degrades with the link delay, and where the pair
loses stability (a study over ``bilateral-1dof``).

The 1-DOF pair runs split into a master side and a slave side (two copies of the controller, each
applying its own device's force; :mod:`slidingmodes.sim.link`) over a link with one-way delay d,
for each d of ``delays``. For each run the study reports the transparency metrics of
``bilateral-1dof`` and the *contact oscillation*: the RMS of e_F = F_h - beta F_e in contact after
removing its slow part (a centred moving average over ``smoothing`` seconds), i.e. the limit cycle
that appears when the contact loop loses stability, and the same measure in free motion. Each
delay is classified

* ``transparent``: every threshold of physics notes D.6 (ideal sensors) is met, and neither force
  chatters (the "no chattering" flag of every run, :mod:`slidingmodes.analysis.chatter`);
* ``stable``: no contact limit cycle (oscillation < ``oscillation_bound``) and the master never
  saturates, but some threshold is missed;
* ``contact-unstable``: a sustained oscillation in contact, free motion still fine;
* ``unstable``: free motion oscillates too (the same measure over the free samples above the
  bound) or the master saturates against the operator.

The damping rule of physics notes D.2 with the link's round trip, B_v + B_h > (C_h + beta k_e /
alpha) (1.5 T + 2 d), predicts the contact boundary d* = ((B_v + B_h)/(C_h + beta k_e/alpha) -
1.5 T) / 2; the study reports it beside the measured one.

Each run is the experiment of ``bilateral-1dof`` (the file of its home, loaded with the study)
built and run by the same builder (:func:`~slidingmodes.experiment.build_run.run_experiment`)
with ``delay = d`` and ``split = true``, and read by its preset; every delay's experiment is built
(and so checked) before the first run. The study's parameters are those of ``bilateral-1dof``
plus the sweep's (the model is made when the study is loaded).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import model_validator

from slidingmodes.analysis import chatter
from slidingmodes.analysis import metrics as mt
from slidingmodes.analysis.figures import pyplot, save
from slidingmodes.core.results import RunResult, ScenarioParams
from slidingmodes.core.trajectory import Trajectory
from slidingmodes.core.types import ChannelSpec, MetricSpec
from slidingmodes.errors import ParameterError
from slidingmodes.experiment.build import build_experiment
from slidingmodes.experiment.build_run import run_experiment
from slidingmodes.experiment.files import ExperimentScenario, load_home
from slidingmodes.experiment.homes import home_folder
from slidingmodes.experiment.resources import check_resources
from slidingmodes.experiment.scenario import ProgressFn, Scenario, param
from slidingmodes.experiment.schema import Experiment
from slidingmodes.manifolds.bilateral import DesignRuleWarning
from slidingmodes.sim.link import Link

STATUSES = ("transparent", "stable", "contact-unstable", "unstable")


def study_params(pair: type[ScenarioParams]) -> type[ScenarioParams]:
    """The parameter model of the study: those of the pair (``pair``, the model of
    ``bilateral-1dof``'s file) plus the sweep's."""

    class BilateralDelayParams(pair):  # type: ignore[misc,valid-type]
        """Parameters of ``bilateral-delay``: those of ``bilateral-1dof`` plus the sweep."""

        delays: list[float] = param(
            [0.0, 1e-3, 2e-3, 3e-3, 5e-3, 10e-3, 20e-3, 30e-3, 50e-3], "s",
            "one-way link delays to sweep (multiples of T)")
        duration: float = param(20.0, "s", "simulated time of each run (one stroke)", gt=0)
        smoothing: float = param(0.2, "s", "window of the moving average removed from e_F to "
                                 "measure the contact oscillation", gt=0)
        oscillation_bound: float = param(0.05, "N", "contact oscillation above which the "
                                         "contact loop counts as unstable", gt=0)

        @model_validator(mode="after")
        def _check_delays(self) -> BilateralDelayParams:
            if not self.delays:
                raise ParameterError("delays", [], "at least one delay [s]")
            for d in self.delays:
                if not (d >= 0):
                    raise ParameterError("delays", self.delays, "delays >= 0 [s]")
                if d >= self.duration:
                    raise ParameterError("delays", self.delays,
                                         f"delays shorter than each run ({self.duration:g} s: "
                                         "nothing would arrive) [s]")
                Link(d).delay_steps(self.T)
            return self

    return BilateralDelayParams


def contact_oscillation(t: Any, e_F: Any, contact: Any, window: float, start: float) -> float:
    """RMS of e_F minus its centred moving average over ``window`` [s], in contact, t >= start."""
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    n = max(1, round(window / dt))
    kernel = np.ones(n) / n
    smooth = np.convolve(e_F, kernel, mode="same")
    # the edges of the average are biased: keep samples a half window inside each contact
    inner = contact.copy()
    for a, b in mt.segments(contact):
        inner[a : min(b, a + n // 2)] = False
        inner[max(a, b - n // 2) : b] = False
    return mt.rms(e_F - smooth, inner & (t >= start))


def classify(m: dict[str, Any], osc: float, osc_free: float, bound: float) -> str:
    if m["master_saturation"] > 0 or not (osc_free < bound):
        return "unstable"
    if not (osc < bound):
        return "contact-unstable"
    if all(m["pass"].values()):
        return "transparent"
    return "stable"


def pass_flags(delays: list[float], status: list[str], predicted: float) -> dict[str, bool]:
    """What the study claims, checked on what it measured: the pair without delay is
    transparent (when the sweep has d = 0), and the damping rule's d* lies between the last
    delay of the sweep without a contact limit cycle and the first with one (when the sweep has
    both). The sweep crosses the stability limit on purpose: an unstable delay is a result, not
    a failure; a prediction the measurement contradicts is."""
    flags: dict[str, bool] = {}
    if 0.0 in delays:
        flags["zero-delay run transparent"] = status[delays.index(0.0)] == "transparent"
    first = next((d for d, s in zip(delays, status) if s in ("contact-unstable", "unstable")),
                 None)
    below = [d for d in delays if first is not None and d < first]
    if first is not None and below:
        lo = max(below)
        flags[f"predicted_contact_delay in [{lo * 1e3:g}, {first * 1e3:g}) ms (the last delay "
              "without a contact limit cycle, the first with one)"] = lo <= predicted < first
    return flags


METRIC_SPECS = {
    "delays": MetricSpec("s", "one-way link delays of the sweep"),
    "rms_ex_free": MetricSpec("m", "RMS e_x free, per delay"),
    "rms_ex_contact": MetricSpec("m", "RMS e_x in contact, per delay"),
    "rms_eF_free": MetricSpec("N", "RMS e_F free, per delay"),
    "rms_eF_contact": MetricSpec("N", "RMS e_F in contact, per delay"),
    "max_eF_contact": MetricSpec("N", "max |e_F| in contact, per delay"),
    "peak_force_ratio": MetricSpec("1", "peak F_h / peak beta F_e, per delay"),
    "contact_oscillation": MetricSpec("N", "RMS of the fast part of e_F in contact, per delay"),
    "free_oscillation": MetricSpec("N", "RMS of the fast part of e_F in free motion, per delay"),
    "master_saturation": MetricSpec("1", "fraction of samples with f_m at its bound, per delay"),
    "slave_saturation": MetricSpec("1", "fraction of samples with f_s at its bound, per delay"),
    "max_chattering_index": MetricSpec("1/s", "largest chattering index of the two forces, "
                                       "per delay (transparent needs it below "
                                       f"{chatter.CHATTER_LIMIT:g} /s)"),
    "status": MetricSpec("1", "transparent / stable / contact-unstable / unstable, per delay"),
    "max_transparent_delay": MetricSpec("s", "largest delay of the sweep meeting every threshold"),
    "first_contact_unstable_delay": MetricSpec("s", "smallest delay with a contact limit cycle"),
    "first_unstable_delay": MetricSpec("s", "smallest delay where free motion fails too"),
    "predicted_contact_delay": MetricSpec("s", "d* of the damping rule (module docstring)"),
    "pass": MetricSpec("1", "the study's claims checked on its measurements (pass_flags)"),
}


class BilateralDelay(Scenario):
    """The study; ``pair``: the ``bilateral-1dof`` scenario (default: its home's file)."""

    name = "bilateral-delay"
    summary = "bilateral pair over a delayed link: transparency against delay, stability limit"

    def __init__(self, pair: ExperimentScenario | None = None) -> None:
        if pair is None:
            home = load_home(home_folder("bilateral-1dof"))
            if not isinstance(home, ExperimentScenario):  # pragma: no cover - the home's file
                raise TypeError("bilateral-1dof must be an experiment")
            pair = home
        self.pair = pair
        self.Params = study_params(pair.Params)  # type: ignore[misc]

    def channel_docs(self) -> dict[str, tuple[str, str]]:
        return {
            "t": ("s", "time of the control sample"),
            "x_m, x_s, F_h, F_e, e_x, e_F": ("m, N", "the zero-delay run (split controller)"),
            "e_F_delay_<ms>ms": ("N", "F_h - beta F_e at each delay of the sweep"),
            "e_x_delay_<ms>ms": ("m", "x_m/alpha - x_s at each delay of the sweep"),
        }

    def _run_params(self, p: Any, d: float) -> ScenarioParams:
        base = p.model_dump(exclude={"delays", "smoothing", "oscillation_bound"})
        return self.pair.Params(**{**base, "delay": d, "split": True})

    def first_point(self, p: Any) -> tuple[Experiment, Path]:
        """The experiment of the study's first run (its smallest delay) and the folder its paths
        are relative to: what the first run's kernels are compiled from before the study
        starts (:mod:`slidingmodes.experiment.warmup`)."""
        d = min(float(d) for d in p.delays)
        return self.pair.experiment(self._run_params(p, d)), self.pair.base_dir

    def parameters(self, overrides: Mapping[str, Any] | None = None) -> ScenarioParams:
        """The study's parameters; the experiment of every delay is built (checked) here."""
        p = super().parameters(overrides)
        pair = self.pair
        with warnings.catch_warnings():  # the sweep crosses the damping margin on purpose
            warnings.simplefilter("ignore", DesignRuleWarning)
            for d in p.delays:  # type: ignore[attr-defined]
                exp = pair.experiment(self._run_params(p, float(d)))
                built = build_experiment(exp, pair.base_dir)
                check_resources(built, exp.timing.record,
                                where=f"{self.name} (delay = {float(d):g} s)")
        return p

    def execute(self, p: Any, progress: ProgressFn | None = None) -> RunResult:
        pair = self.pair
        rows: list[dict[str, Any]] = []
        channels: dict[str, Any] = {}
        specs: dict[str, ChannelSpec] = {}
        delays = sorted(set(float(d) for d in p.delays))
        for n, d in enumerate(delays):
            pd = self._run_params(p, d)
            exp = pair.experiment(pd)

            def prog(f: float, n: int = n) -> None:
                if progress is not None:
                    progress((n + f) / len(delays))

            with warnings.catch_warnings():  # the sweep crosses the damping margin on purpose
                warnings.simplefilter("ignore", DesignRuleWarning)
                traj, parts = run_experiment(exp, pair.base_dir, progress=prog)
            pre = pair.preset(exp)
            if pre is None:  # pragma: no cover - the pair's file names its preset
                raise ValueError("bilateral-1dof has no preset")
            fin = pre.finish(traj, exp, parts, dict(exp.preset_options), None)
            traj, m = fin.trajectory, fin.metrics
            osc = contact_oscillation(traj["t"], traj["e_F"], traj["F_e"] > 0, p.smoothing,
                                      p.metrics_start)
            free = (traj["F_e"] <= 0) & (traj["t"] >= p.metrics_start)
            osc_free = contact_oscillation(traj["t"], traj["e_F"], free, p.smoothing,
                                           p.metrics_start)
            m["contact_oscillation"] = osc
            m["free_oscillation"] = osc_free
            chatter.add_actuator_health(m, {}, traj)  # the "no chattering" flag joins m["pass"]
            m["max_chattering_index"] = max(
                (h["chattering_index"] for h in m.get("actuators", {}).values()), default=0.0)
            m["status"] = classify(m, osc, osc_free, p.oscillation_bound)
            rows.append(m)
            tag = f"{d * 1e3:g}ms"
            channels["t"] = traj["t"]
            channels[f"e_F_delay_{tag}"] = traj["e_F"]
            channels[f"e_x_delay_{tag}"] = traj["e_x"]
            specs[f"e_F_delay_{tag}"] = ChannelSpec("N", f"F_h - beta F_e at delay {tag}")
            specs[f"e_x_delay_{tag}"] = ChannelSpec("m", f"x_m/alpha - x_s at delay {tag}")
            if n == 0:
                for k in ("x_m", "x_s", "F_h", "F_e", "e_x", "e_F", "x_h"):
                    channels[k] = traj[k]
                    specs[k] = traj.specs.get(k, ChannelSpec("", k))
        specs["t"] = ChannelSpec("s", "time of the control sample")
        keys = ["rms_ex_free", "rms_ex_contact", "rms_eF_free", "rms_eF_contact",
                "max_eF_contact", "peak_force_ratio", "contact_oscillation", "free_oscillation",
                "master_saturation", "slave_saturation", "max_chattering_index"]
        metrics: dict[str, Any] = {"delays": delays}
        for k in keys:
            metrics[k] = [r[k] for r in rows]
        status = [r["status"] for r in rows]
        metrics["status"] = status
        ok = [d for d, s in zip(delays, status) if s == "transparent"]
        metrics["max_transparent_delay"] = max(ok) if ok else math.nan
        cu = [d for d, s in zip(delays, status) if s in ("contact-unstable", "unstable")]
        metrics["first_contact_unstable_delay"] = min(cu) if cu else math.nan
        un = [d for d, s in zip(delays, status) if s == "unstable"]
        metrics["first_unstable_delay"] = min(un) if un else math.nan
        k_felt = p.C_h + p.beta * p.k_e / p.alpha
        metrics["predicted_contact_delay"] = max(((p.B_v + p.B_h) / k_felt - 1.5 * p.T) / 2, 0.0)
        metrics["pass"] = pass_flags(delays, status, metrics["predicted_contact_delay"])
        table = Trajectory({"delay": np.asarray(delays),
                            **{k: np.asarray(metrics[k], dtype=float) for k in keys},
                            "status": np.asarray([STATUSES.index(s) for s in status], float)},
                           {"delay": ChannelSpec("s", "one-way link delay"),
                            "status": ChannelSpec("1", "index into " + ", ".join(STATUSES))})
        traj = Trajectory(channels, specs, {"scenario": self.name, "delays": delays})
        return RunResult(self.name, p, traj, metrics, METRIC_SPECS, tables={"sweep": table})

    def figures(self, result: RunResult, outdir: Path) -> list[Path]:
        plt = pyplot()
        m = result.metrics
        d_ms = np.asarray(m["delays"]) * 1e3
        x = np.where(d_ms > 0, d_ms, np.nan)
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(13, 5))
        for key, lab, fac in (("rms_eF_contact", r"RMS $e_F$ contact [N]", 1.0),
                              ("contact_oscillation", "contact oscillation [N]", 1.0),
                              ("rms_eF_free", r"RMS $e_F$ free [N]", 1.0),
                              ("rms_ex_contact", r"RMS $e_x$ contact [µm]", 1e6),
                              ("rms_ex_free", r"RMS $e_x$ free [µm]", 1e6)):
            a1.plot(x, np.asarray(m[key], dtype=float) * fac, "o-", ms=4, label=lab)
        a1.set_xscale("log")
        a1.set_yscale("log")
        colors = {"transparent": "tab:green", "stable": "tab:olive",
                  "contact-unstable": "tab:orange", "unstable": "tab:red"}
        for dd, st in zip(x, m["status"]):
            if np.isfinite(dd):
                a1.axvline(dd, color=colors[st], alpha=0.25, lw=6)
        pred = m["predicted_contact_delay"] * 1e3
        if pred > 0:
            a1.axvline(pred, color="k", ls="--", lw=1, label=f"damping rule d* = {pred:.2g} ms")
        a1.set_xlabel("one-way link delay [ms] (bands: green transparent, orange contact "
                      "limit cycle, red unstable)")
        a1.set_ylabel("error")
        a1.set_title("transparency against link delay (the zero-delay run is not on the log axis)")
        a1.legend(fontsize=7)
        tr = result.trajectory
        t = tr["t"]
        # one second in the middle of the contact, the delays that are not fully unstable,
        # largest first so that the small errors stay visible
        c = np.flatnonzero(tr["F_e"] > 0)
        mid = t[c[c.size // 2]] if c.size else 0.5 * t[-1]
        win = (t >= mid - 0.5) & (t < mid + 0.5)
        shown = [(d, st) for d, st in zip(m["delays"], m["status"]) if st != "unstable"]
        for d, st in reversed(shown):
            tag = f"{d * 1e3:g}ms"
            a2.plot(t[win], tr[f"e_F_delay_{tag}"][win], lw=0.9, label=f"d = {tag} ({st})")
        a2.set_xlabel("time [s]")
        a2.set_ylabel(r"$e_F = F_h - \beta F_e$ [N]")
        a2.set_title("force error in contact (1 s around mid-contact; unstable delays omitted)")
        a2.legend(fontsize=7)
        fig.tight_layout()
        return [save(fig, outdir / "bilateral_delay.png")]


#: the study (what the home's ``study.toml`` runs)
STUDY = BilateralDelay
