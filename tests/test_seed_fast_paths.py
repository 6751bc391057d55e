"""A Monte Carlo seed's work outside the loop, done once or without index lists (issue 9, target
4, branch ``seed``): each shortcut gives what its plain definition gives.

* :func:`~slidingmodes.analysis.metrics.exclude_after` cuts ordered sample times by bisection:
  the mask of the definition ``te <= t < te + window`` sample by sample;
* :func:`~slidingmodes.analysis.metrics.at_or_after` selects the samples ``t >= t0`` of ordered
  times by a slice: the samples of the mask;
* :func:`~slidingmodes.analysis.chatter.hysteretic_segments` finds each crossing with the first
  True of a boolean array: the segments of a sample-by-sample Schmitt trigger;
* :func:`~slidingmodes.analysis.chatter.count_switches` of a mode without a missing sample uses it
  in place: the count of the same mode with missing samples between (they are skipped);
* the homes are listed with ``os.scandir``: the folders a reading of the definition picks;
* an expression's syntax tree is kept per text: the values still follow the parameters, and a
  refused text is refused every time;
* a run of a scenario file builds its experiment once (the parts :meth:`parameters` built and
  checked are the ones simulated): the same metrics as a run that builds them itself.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from slidingmodes.analysis import chatter
from slidingmodes.analysis.metrics import at_or_after, exclude_after
from slidingmodes.errors import ConfigError
from slidingmodes.experiment import build as build_module
from slidingmodes.experiment import build_run
from slidingmodes.experiment.expressions import evaluate
from slidingmodes.experiment.files import load_builtin
from slidingmodes.experiment.homes import experiment_homes, home_folders
from slidingmodes.experiment.presets import preset_path


def _excluded_by_definition(t: np.ndarray, events: np.ndarray, window: float) -> np.ndarray:
    keep = np.ones(t.shape, dtype=bool)
    for i, ti in enumerate(t.tolist()):
        for te in np.atleast_1d(events).tolist():
            if te <= ti < te + window:
                keep[i] = False
    return keep


@pytest.mark.parametrize("case", ["ordered", "repeated", "shuffled", "nan", "edges"])
def test_exclude_after_is_the_mask_of_its_definition(case: str) -> None:
    rng = np.random.default_rng(11)
    t = np.sort(rng.uniform(0.0, 1.0, 400))
    events = np.array([0.1, 0.35, 0.351, 0.9, 2.0, -1.0])
    if case == "repeated":  # equal sample times, events on samples
        t = np.repeat(np.round(t, 2), 2)
        events = np.array([t[10], t[200], t[-1]])
    elif case == "shuffled":  # not in order: the sample-by-sample path
        t = rng.permutation(t)
    elif case == "nan":
        t[50] = np.nan
    elif case == "edges":  # no event, NaN and infinite events, a negative window below
        events = np.array([np.nan, np.inf, -np.inf, 0.5])
    for window in (0.0, 5e-3, 0.05, -0.01):
        want = _excluded_by_definition(t, events, window)
        assert np.array_equal(exclude_after(t, events, window), want)
        assert np.array_equal(exclude_after(t, events[:0], window), np.ones(t.shape, bool))
        assert np.array_equal(exclude_after(t, float(events[0]), window),
                              _excluded_by_definition(t, events[:1], window))


@pytest.mark.parametrize("case", ["ordered", "repeated", "shuffled", "nan"])
def test_at_or_after_selects_the_samples_of_the_mask(case: str) -> None:
    rng = np.random.default_rng(12)
    t = np.sort(rng.uniform(0.0, 1.0, 300))
    if case == "repeated":
        t = np.repeat(np.round(t, 2), 3)
    elif case == "shuffled":
        t = rng.permutation(t)
    elif case == "nan":
        t[40] = np.nan
    x = rng.standard_normal(t.size)
    for t0 in (-np.inf, -1.0, 0.0, float(t[7]), 0.5, 1.0, 2.0, np.inf, np.nan):
        sel = at_or_after(t, t0)
        assert np.array_equal(x[sel], x[t >= t0])
        assert np.array_equal(t[sel], t[t >= t0], equal_nan=True)
        assert isinstance(sel, slice) == (case in ("ordered", "repeated"))


def _schmitt_by_definition(x: np.ndarray, on: float, off: float) -> list[tuple[int, int]]:
    segs, start = [], None
    for i, v in enumerate(x.tolist()):
        if start is None and v > on:
            start = i
        elif start is not None and v < off:
            segs.append((start, i))
            start = None
    if start is not None:
        segs.append((start, x.size))
    return segs


def test_hysteretic_segments_are_those_of_a_sample_by_sample_trigger() -> None:
    rng = np.random.default_rng(5)
    t = np.arange(3000) * 1e-3
    for k in range(20):
        x = np.sin(2 * np.pi * (1 + k % 4) * t + k) + 0.3 * rng.standard_normal(t.size)
        if k % 5 == 0:
            x[rng.integers(0, t.size, 10)] = np.nan  # neither above nor below
        for on, off in ((0.5, 0.1), (0.2, 0.2), (5.0, 4.0), (-5.0, -6.0)):
            assert chatter.hysteretic_segments(x, on, off) == _schmitt_by_definition(x, on, off)
    assert chatter.hysteretic_segments(np.zeros(0), 0.5, 0.1) == []


def test_count_switches_without_missing_samples_counts_as_with_them_skipped() -> None:
    rng = np.random.default_rng(8)
    t = np.arange(4000) * 1e-4
    flag = (np.sin(2 * np.pi * 7 * t) + 0.4 * rng.standard_normal(t.size) > 0).astype(float)
    holes = np.sort(rng.choice(t.size, 60, replace=False))
    with_nan = np.insert(flag, holes, np.nan)  # a fault's missing mode samples between
    t_nan = np.insert(t, holes, t[holes])
    for d in (0.0, 2e-4, 1e-3):
        n = chatter.count_switches(flag, t=t, min_duration=d)
        assert n == chatter.count_switches(with_nan, t=t_nan, min_duration=d)
    assert chatter.count_switches(flag) > 20  # the noisy mode switches often without the merge


def test_homes_are_the_folders_holding_a_home_file(tmp_path: Path) -> None:
    for name, files in (("b_exp", ["experiment.toml"]), ("a_study", ["study.toml"]),
                        ("both", ["experiment.toml", "study.toml", "preset.py"]),
                        ("empty", []), ("_private", ["experiment.toml"]),
                        (".hidden", ["experiment.toml"]), ("c-dash", ["experiment.toml"])):
        (tmp_path / name).mkdir()
        for f in files:
            (tmp_path / name / f).write_text("")
    (tmp_path / "a_file").write_text("")
    (tmp_path / "not_a_home.toml").write_text("")
    (tmp_path / "linked").symlink_to(tmp_path / "b_exp", target_is_directory=True)
    (tmp_path / "folder_named").mkdir()
    (tmp_path / "folder_named" / "experiment.toml").mkdir()  # a folder, not the file
    assert list(home_folders(tmp_path).items()) == [
        ("a-study", tmp_path / "a_study"), ("b-exp", tmp_path / "b_exp"),
        ("both", tmp_path / "both"), ("c-dash", tmp_path / "c-dash"),
        ("linked", tmp_path / "linked")]
    assert experiment_homes(tmp_path) == {
        "b-exp": tmp_path / "b_exp", "both": tmp_path / "both", "c-dash": tmp_path / "c-dash",
        "linked": tmp_path / "linked"}
    assert preset_path("both", tmp_path, tmp_path) == tmp_path / "both" / "preset.py"
    with pytest.raises(Exception, match=r"a-study|preset"):
        preset_path("a-study", tmp_path, tmp_path)  # a study has no experiment's preset
    (tmp_path / "late").mkdir()  # a home added later is found (nothing of a scan is kept)
    (tmp_path / "late" / "experiment.toml").write_text("")
    assert experiment_homes(tmp_path)["late"] == tmp_path / "late"


def test_a_kept_syntax_tree_follows_the_parameters_and_a_refused_text_stays_refused() -> None:
    expr = "2 * F_r + (1 if x > 0 else -1)"
    assert evaluate(expr, {"F_r": 1.5, "x": 1}) == 4.0
    assert evaluate(expr, {"F_r": 4.0, "x": -1}) == 7.0
    for _ in range(2):
        with pytest.raises(ConfigError, match="cannot parse"):
            evaluate("2 *", {}, where="a")
        with pytest.raises(ConfigError, match="unknown name 'y'"):
            evaluate("y + 1", {"x": 1}, where="b")
        with pytest.raises(ConfigError, match=r"levels of nesting|terms"):
            evaluate("-" * 60 + "1", {}, where="c")


def test_a_file_scenarios_run_builds_once_and_runs_as_a_fresh_build(
        monkeypatch: pytest.MonkeyPatch) -> None:
    sc = load_builtin("pzt-force-limit")
    overrides = {"duration": 12.0, "seed": 3, "mass_scale": 1.05, "position_noise": 1e-9,
                 "force_noise": 0.01}
    builds: list[object] = []
    real = build_module.build_experiment

    def counting(*args: object, **kwargs: object) -> object:
        builds.append(args[0])
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr("slidingmodes.experiment.files.build_experiment", counting)
    monkeypatch.setattr(build_run, "build_experiment", counting)
    checked = sc.run(overrides)
    assert len(builds) == 1  # the checks' build is the one simulated
    # the plain way: parameters validated by the model alone, the run builds its own parts
    fresh = sc.execute(sc.model_parameters(overrides))
    assert len(builds) == 2
    chatter.add_actuator_health(fresh.metrics, fresh.metric_specs, fresh.trajectory)
    assert checked.metrics == fresh.metrics
    assert checked.metrics["contact_cycles"] >= 1 and math.isfinite(
        checked.metrics["rms_error_free"])
    for k in checked.trajectory:
        assert np.array_equal(checked.trajectory[k], fresh.trajectory[k], equal_nan=True), k
