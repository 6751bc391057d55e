"""Exceptions and warnings of slidingmodes.

One root, :class:`SlidingModesError`; every subclass also derives from the natural built-in so
callers can catch either. Each error carries its evidence (the field, the value given, what is
allowed) and its message names the fix.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from typing import Any


class SlidingModesError(Exception):
    """Root of every error raised by slidingmodes."""


class ParameterError(SlidingModesError, ValueError):
    """A parameter is out of its allowed range or of the wrong type.

    Attributes:
        field: dotted name of the parameter (``"T"``, ``"controller.D"``).
        value: the value that was given.
        allowed: human-readable description of the allowed values, with unit.
    """

    def __init__(self, field: str, value: Any, allowed: str, *, hint: str = "",
                 where: str = "") -> None:
        self.field = field
        self.value = value
        self.allowed = allowed
        self.hint = hint
        self.where = where
        msg = f"parameter '{field}' = {value!r} is not allowed: expected {allowed}"
        if hint:
            msg += f"; {hint}"
        super().__init__(f"{where}: {msg}" if where else msg)

    def located(self, where: str) -> ParameterError:
        """The same error with the place the user set it (file, field, parameter) in front."""
        return ParameterError(self.field, self.value, self.allowed, hint=self.hint,
                              where=f"{where}: {self.where}" if self.where else where)


class UnknownNameError(SlidingModesError, KeyError):
    """A name (scenario, parameter, frame, robot, law ...) does not exist.

    The message lists the valid names, nearest match first.
    """

    def __init__(self, kind: str, name: str, valid: Iterable[str]) -> None:
        self.kind = kind
        self.name = name
        self.valid = sorted(valid)
        self.suggestions = nearest_first(name, self.valid)
        super().__init__(name)

    def __str__(self) -> str:
        listing = ", ".join(self.suggestions) if self.suggestions else "(none)"
        head, sep, tail = self.kind.partition(" of ")  # "parameter of 'x'" -> "parameters of 'x'"
        return f"unknown {self.kind} '{self.name}'; valid {head}s{sep}{tail}: {listing}"


class ModelError(SlidingModesError, RuntimeError):
    """A model cannot be built or evaluated (missing file, inconsistent dimensions, ...)."""


class ConfigError(SlidingModesError, ValueError):
    """A scenario description (file or dictionary) is invalid."""


class RunFailedError(SlidingModesError, RuntimeError):
    """A run started but could not finish or give its results (e.g. a study whose windows do not
    fit a too short duration): the command exits with status 3 and this message."""


class MissingExtraError(SlidingModesError, ImportError):
    """An optional part of slidingmodes is used without its optional dependency installed.

    The message names the install command (``pip install 'slidingmodes[EXTRA]'``)."""

    def __init__(self, feature: str, module: str, extra: str) -> None:
        self.feature, self.module, self.extra = feature, module, extra
        super().__init__(f"{feature} needs the optional package '{module}', which is not "
                         f"installed: pip install 'slidingmodes[{extra}]'")


def require_extra(module: str, *, extra: str, feature: str) -> None:
    """Raise :class:`MissingExtraError` unless ``module`` can be imported (checked without
    importing it)."""
    import importlib.util

    try:
        found = importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # a parent package missing, or a broken entry
        found = False
    if not found:
        raise MissingExtraError(feature, module, extra)


class SlidingModesWarning(UserWarning):
    """Base category of the warnings of slidingmodes."""


class RankLossWarning(SlidingModesWarning):
    """A priority level lost rank: it is solved with a damped inverse on its deficient directions."""


class FaultWarning(SlidingModesWarning):
    """A run-time fault (non-finite measurement or command) was caught and handled."""


def nearest_first(name: str, valid: Iterable[str]) -> list[str]:
    """Return ``valid`` sorted with the closest matches to ``name`` first."""
    valid = list(valid)
    close = difflib.get_close_matches(name, valid, n=len(valid), cutoff=0.0)
    # get_close_matches with cutoff 0 returns all in similarity order; keep stable for ties
    seen = set(close)
    return close + [v for v in sorted(valid) if v not in seen]
