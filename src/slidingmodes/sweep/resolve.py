"""One place where a scenario reference (a built-in name or a scenario file) becomes a Scenario.

Every lookup of the sweep and report code goes through :func:`resolve_scenario`
(:func:`slidingmodes.experiment.files.resolve_scenario`): a path ending in ``.toml`` is loaded as
a scenario file, anything else is a built-in name, whose home folder is found by scanning
(:mod:`slidingmodes.experiment.homes`).
"""

from __future__ import annotations

from ..experiment.files import resolve_scenario

__all__ = ["resolve_scenario"]
