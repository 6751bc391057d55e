"""One place where a scenario reference (a built-in name or a scenario file) becomes a Scenario.

Every lookup of the sweep and report code goes through :func:`resolve_scenario`: a path ending in
``.toml`` is loaded by :func:`slidingmodes.experiment.files.load_scenario`, anything else is a
built-in name.
"""

from __future__ import annotations

from pathlib import Path

from ..scenarios.base import Scenario


def is_scenario_file(ref: str) -> bool:
    """True when ``ref`` names a scenario file (``*.toml``) rather than a built-in scenario."""
    return ref.lower().endswith(".toml")


def resolve_scenario(name_or_path: str | Path) -> Scenario:
    """The scenario a name or a file path refers to.

    Args:
        name_or_path: a built-in scenario name (``slidingmodes list``) or the path of a TOML
            scenario file.

    Raises:
        UnknownNameError: an unknown built-in name (valid names listed, nearest first).
        ConfigError: a scenario file that cannot be read or does not validate.
    """
    ref = str(name_or_path)
    if is_scenario_file(ref):
        from ..experiment.files import load_scenario

        return load_scenario(Path(ref))
    from ..scenarios import registry

    return registry.get(ref)
