"""Experiments as data: the scenario interface, the schema of scenario files, their builder,
presets, the built-ins' homes and file handling."""

from .build import build_experiment
from .build_run import run_experiment
from .files import (
    ExperimentScenario,
    StudyScenario,
    builtin_names,
    load_builtin,
    load_scenario,
    resolve_scenario,
)
from .schema import Experiment

__all__ = [
    "Experiment",
    "ExperimentScenario",
    "StudyScenario",
    "build_experiment",
    "builtin_names",
    "load_builtin",
    "load_scenario",
    "resolve_scenario",
    "run_experiment",
]
