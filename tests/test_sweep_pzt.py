"""The issue's Monte Carlo (pzt-force-limit, 1 nm / 10 mN sensor noise, mass drawn within
+-10 %): a worker's batch of seeds gives, for every seed, the metrics a plain ``slidingmodes
run`` with that seed's settings writes.

The batch runs the way a Dask worker runs it (:func:`execute_runs`: one unpickled scenario for
all its seeds, the per-length caches of the spectrum kept from seed to seed); each plain run
starts with those caches empty and computes the spectrum the reference way (scipy's transform
over the whole length, not the split one of :func:`chatter.rfft_magnitude`). Full 10 pi s
runs: the length with the large prime factor (628 317 increments) is the one a sweep meets.
"""

from __future__ import annotations

import json
import pickle
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.fft

from slidingmodes.analysis import chatter
from slidingmodes.cli import main
from slidingmodes.experiment.files import resolve_scenario
from slidingmodes.sweep.plan import build_plan, parse_vary
from slidingmodes.sweep.runner import execute_runs

sys.path.insert(0, str(Path(__file__).parent / "golden"))
from check_golden import differences

SETS = {"position_noise": 1e-9, "force_noise": 0.01}


def _plain_run(overrides: dict[str, object], out: Path) -> dict[str, object]:
    argv = ["run", "pzt-force-limit", "--no-figures", "--quiet", "--force", "--out", str(out)]
    for k, v in overrides.items():
        argv += ["--set", f"{k}={v!r}"]
    assert main(argv) == 0
    got: dict[str, object] = json.loads((out / "metrics.json").read_text())
    return got


def test_each_seed_of_a_batch_has_the_metrics_of_its_plain_run(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    plan = build_plan(resolve_scenario("pzt-force-limit"), {}, fixed=SETS, seeds=3,
                      scenario_ref="pzt-force-limit",
                      vary=parse_vary(["mass_scale=uniform(0.9,1.1)"]))
    scenario = pickle.loads(pickle.dumps(plan.scenario))  # as a task carries it
    outcomes = execute_runs(scenario, [r.overrides for r in plan.runs], False, False)
    assert [o["status"] for o in outcomes] == ["ok"] * 3
    with monkeypatch.context() as m:  # the reference spectrum, no cache left from the batch
        m.setattr(chatter, "rfft_magnitude", lambda x: np.abs(scipy.fft.rfft(x)))
        for r, o in zip(plan.runs, outcomes):
            chatter._trend_and_window.cache_clear()
            chatter._split.cache_clear()
            want = _plain_run(r.overrides, tmp_path / r.run_id)
            got = json.loads(o["files"]["metrics.json"])
            assert differences(want, got) == [], r.run_id
            assert differences(got, want) == [], r.run_id  # nothing more on either side
            assert got["actuators"]["u"]["oscillation_frequency"] > 1000.0  # the buzz found
    masses = [r.overrides["mass_scale"] for r in plan.runs]
    assert len(set(masses)) == 3 and all(0.9 <= float(x) < 1.1 for x in masses)  # type: ignore[arg-type]
