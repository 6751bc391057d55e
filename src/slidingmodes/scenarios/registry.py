"""The registry of built-in scenarios.

Every module of this package (other than ``base`` and ``registry``) may define scenarios and
register them with :func:`register`; modules are discovered automatically, so adding a scenario
is adding a file. Heavy dependencies (Pinocchio, MuJoCo) are imported inside a scenario's run.
"""

from __future__ import annotations

import importlib
import pkgutil
from typing import TypeVar

from ..errors import UnknownNameError
from .base import Scenario

_REGISTRY: dict[str, type[Scenario]] = {}
_LOADED = False

S = TypeVar("S", bound=type[Scenario])


def register(cls: S) -> S:
    """Class decorator: add a scenario to the registry under ``cls.name``."""
    if cls.name in _REGISTRY and _REGISTRY[cls.name] is not cls:
        raise ValueError(f"scenario name '{cls.name}' registered twice")
    _REGISTRY[cls.name] = cls
    return cls


def _load() -> None:
    global _LOADED
    if _LOADED:
        return
    from .. import scenarios as pkg

    for mod in pkgutil.iter_modules(pkg.__path__):
        if mod.name in ("base", "registry") or mod.name.startswith("_"):
            continue
        importlib.import_module(f"{pkg.__name__}.{mod.name}")
    _LOADED = True


def names() -> list[str]:
    """Names of every built-in scenario, sorted."""
    _load()
    return sorted(_REGISTRY)


def get(name: str) -> Scenario:
    """The scenario called ``name``; :class:`UnknownNameError` (nearest first) if none."""
    _load()
    if name not in _REGISTRY:
        raise UnknownNameError("scenario", name, _REGISTRY)
    return _REGISTRY[name]()
