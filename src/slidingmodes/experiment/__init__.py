"""Experiments as data: the schema of scenario files, their builder, presets and file handling."""

from .build import build_experiment, run_experiment
from .files import ExperimentScenario, StudyScenario, load_scenario
from .schema import Experiment

__all__ = [
    "Experiment",
    "ExperimentScenario",
    "StudyScenario",
    "build_experiment",
    "load_scenario",
    "run_experiment",
]
