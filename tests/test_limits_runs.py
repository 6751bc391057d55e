"""Limits in closed loop, from scenario files (issue 11): a double pendulum whose posture
reference swings both joints past their bounds (short and cheap), checked on the true state; the
torque rate at the switching instants; the same file with the limits or the rate limit off;
``describe`` lists the limits; the UR5 example and the panda-limits built-in (shortened)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from slidingmodes.cli import main
from slidingmodes.errors import ConfigError
from slidingmodes.experiment.files import load_builtin, load_scenario

pytestmark = pytest.mark.filterwarnings("ignore::slidingmodes.errors.RankLossWarning")

T = 1e-3
LOWER, UPPER, MARGIN = np.array([-0.6, -0.4]), np.array([0.6, 0.4]), 0.05
RATE = 200.0
#: rounding allowance on a difference of recorded torques
RATE_ATOL = 1e-6

PENDULUM = """
kind = "experiment"
name = "pendulum-limits"

[parameters]
rate_limit = { default = 200.0, unit = "N m/s", gt = 0, description = "rate limit" }
enabled = { default = true, unit = "1", description = "limits on" }
duration = { default = 1.25, unit = "s", gt = 0, description = "simulated time" }

[plant]
type = "robot"
name = "double_pendulum"

[[sensors]]
signal = "q"

[[sensors]]
signal = "v"

[timing]
control_period = 1e-3
substeps = 2
duration = "${duration}"

[controller]
velocity_signal = "v"
initial_force = "model"
estimator = { type = "exact" }

[limits]                 # the double pendulum's URDF has no bounds: given here
enabled = "${enabled}"
lower = [-0.6, -0.4]
upper = [0.6, 0.4]
margin = 0.05
activation = 0.3
velocity = false
torque_max = [40.0, 40.0]
rate_limit = "${rate_limit}"

[[levels]]
name = "posture"
law = { type = "linear", D = 40.0 }

[[levels.objectives]]
type = "tracking"
name = "posture"
task = { type = "joint", indices = "all", unit = "rad" }
reference = REFERENCE
G = 8.0

[simulation]
contact_frame = "link2"
""".replace("REFERENCE", "{ type = 'sinusoid', offset = [0.0, 0.0], amplitude = [1.0, 0.8], "
            "omega = [3.0, 4.0], phase = [-1.5708, -1.5708] }")


@pytest.fixture(scope="module")
def pendulum_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("limits") / "pendulum_limits.toml"
    path.write_text(PENDULUM)
    return path


def _run(path: Path, **over: Any) -> Any:
    return load_scenario(path).run(over).trajectory


@pytest.fixture(scope="module")
def limited(pendulum_file: Path) -> Any:
    return _run(pendulum_file)


def _violation(tr: Any) -> float:
    q = tr.stack("q")
    return float(np.max(np.maximum(q - (UPPER - MARGIN), (LOWER + MARGIN) - q)))


def _switches(tr: Any) -> np.ndarray:
    """Control samples k at which some limit changed mode (activation or release)."""
    flags = np.column_stack([tr[k] for k in tr if k.startswith("active_")])
    return np.flatnonzero(np.any(np.diff(flags, axis=0) != 0, axis=1)) + 1


def test_limits_hold_on_the_true_state(limited: Any, pendulum_file: Path) -> None:
    assert _violation(limited) <= 0.0
    off = _run(pendulum_file, enabled=False)
    assert _violation(off) > 0.3  # the reference drives both joints far past the bounds
    assert np.max(off["q_0"]) > UPPER[0] and np.max(off["q_1"]) > UPPER[1]
    assert np.min(off["q_1"]) < LOWER[1]


def test_limits_activate_and_release(limited: Any) -> None:
    """The upper bounds activate and release once the reference turns back (the shared
    hysteretic rule), with no chattering of the mode; the lower bound of joint 2 activates."""
    assert np.max(limited["active_q1_lower"]) == 1.0
    for name in ("q0_upper", "q1_upper"):
        a = limited[f"active_{name}"]
        ups = int(np.count_nonzero(np.diff(a) > 0.5))
        downs = int(np.count_nonzero(np.diff(a) < -0.5))
        assert ups >= 1 and downs >= 1, name
        assert ups <= 2, name
    # while active, the gap follows the braking curve: it stays inside and approaches 0
    g = limited["gap_q0_upper"]
    on = limited["active_q0_upper"] > 0.5
    assert np.max(g[on]) <= 0.0 and np.max(g[on]) > -0.01


def test_torque_rate_at_the_switching_instants(limited: Any, pendulum_file: Path) -> None:
    """At every activation and release (and everywhere) |tau_k - tau_{k-1}| <= rho T; without
    the rate limit the same switches make the command jump by more than that."""
    tau = limited.stack("tau")
    rate = np.abs(np.diff(tau, axis=0)) / T
    ks = _switches(limited)
    assert ks.size >= 4
    at = np.concatenate([rate[k - 1] for k in ks] + [rate[k] for k in ks if k < rate.shape[0]])
    assert np.max(at) <= RATE + RATE_ATOL
    assert np.max(rate) <= RATE + RATE_ATOL
    assert np.count_nonzero(limited["n_torque_bound"] > 0) > 0  # the rate limit did act
    free = _run(pendulum_file, rate_limit=math.inf)
    rf = np.abs(np.diff(free.stack("tau"), axis=0)) / T
    kf = _switches(free)
    assert np.max([rf[k - 1].max() for k in kf]) > RATE
    assert _violation(free) <= 0.0  # the limits themselves do not need the rate limit


def test_describe_lists_the_limits(pendulum_file: Path, capsys: pytest.CaptureFixture[str]
                                   ) -> None:
    assert main(["describe", str(pendulum_file)]) == 0
    out = capsys.readouterr().out
    assert "q0_upper" in out and "rate_limit" in out and "0.55" in out and "inset" in out


def test_a_bad_limits_table_is_refused(tmp_path: Path) -> None:
    """Schema errors name the field of the [limits] table and what is allowed."""
    bad = tmp_path / "bad.toml"
    bad.write_text(PENDULUM.replace('rate_limit = "${rate_limit}"', "rate_limit = -1.0"))
    with pytest.raises(ConfigError, match=r"limits\.rate_limit"):
        load_scenario(bad)
    bad.write_text(PENDULUM.replace("margin = 0.05", "margins = 0.05"))
    with pytest.raises(ConfigError, match="margins"):
        load_scenario(bad)


def test_ur5_example_holds_its_limits() -> None:
    """examples/ur5_limits.toml, shortened: the tool is kept above its table plane while the path
    dips below it; the torques stay inside the URDF effort and the rate limit."""
    path = Path(__file__).resolve().parent.parent / "examples" / "ur5_limits.toml"
    res = load_scenario(path).run({"duration": 2.5})
    tr = res.trajectory
    z = tr["p_ee_2"]
    assert np.min(z) >= 0.35  # the plane at 0.35 m, kept with a 1 mm margin
    assert np.max(tr["active_tool_above_table"]) == 1.0
    tau = tr.stack("tau")
    assert np.max(np.abs(np.diff(tau, axis=0))) / T <= 1000.0 + RATE_ATOL
    assert np.all(np.abs(tau) <= np.array([150, 150, 150, 28, 28, 28]) + 1e-9)


def test_a_differenced_quantized_velocity_under_the_rate_limit_is_refused(tmp_path: Path
                                                                         ) -> None:
    """examples/ur5_limits.toml with the velocity differenced from its quantized encoder: the
    observer's torque noise alone (a M_jj 2 delta / T^2 = 8.95 N m per sample on joint 1) is
    above rho T = 1 N m, so the file is refused before running, naming the field (measured
    when it ran: the rate box active at 99 % of the samples, the tool 0.27 m below the
    table)."""
    src = (Path(__file__).resolve().parent.parent / "examples" / "ur5_limits.toml").read_text()
    text = src.replace('velocity_signal = "v"', 'velocity_signal = ""')
    assert text != src
    bad = tmp_path / "ur5_differenced.toml"
    bad.write_text(text)
    with pytest.raises(ConfigError, match=r"controller\.velocity_signal.*sensors\[0\]"
                       r"\.quantization = 5\.992e-06.*8\.95 N m"):
        load_scenario(bad).build({})
    assert main(["run", str(bad), "--json", "--quiet", "--out", str(tmp_path / "r")]) == 2


@pytest.mark.slow
def test_panda_limits_shortened() -> None:
    """panda-limits over its arc (joint 2 and the elbow plane), limits on and off."""
    res = load_builtin("panda-limits").run({"duration": 4.5})
    m = res.metrics
    assert m["max_joint_violation"] <= 0.0
    assert m["min_distance_margin"] >= 0.0
    assert m["max_velocity_ratio"] <= 1.0 and m["max_torque_ratio"] <= 1.0
    assert m["max_torque_rate"] <= 1000.0 + RATE_ATOL
    off = m["limits_off"]
    assert off["max_joint_violation"] > 0.0 and off["min_distance_margin"] < 0.0
