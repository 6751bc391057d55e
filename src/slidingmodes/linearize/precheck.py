"""The check ``run`` makes before it simulates: is every mode's linearized sampled loop stable?

:func:`check_before_run` analyses the scenario quickly (:func:`.analyze.analyze` with
``quick=True``: the controller's impulse response only as long as its realization needs, no
margins) and raises :class:`~slidingmodes.errors.ParameterError` (exit 2: nothing has run) when a
mode's spectral radius is >= 1, naming the mode, the radius and, for each parameter the user
changed, the nearest value of it at which every mode is stable (bisection on the linear model
between the user's value and the scenario's default). A scenario, or a mode, without a linear
model is not checked (``analyze`` says why).
"""

from __future__ import annotations

import contextlib
import math
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..analysis.linear.bisect import bisect_bracket
from ..errors import ModelError, ParameterError
from ..experiment.files import resolve_scenario
from .analyze import AnalysisResult, analyze


@contextlib.contextmanager
def _quiet_numerics() -> Iterator[None]:
    """NumPy's / SciPy's overflow and invalid-value warnings off: at extreme parameter values
    (C = 1e300, a 1e-30 kg mass) the linear model's matrices overflow, the spectral radius says
    so (inf or a huge number) and the verdict is the same; the warnings only cluttered stderr."""
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        yield


def _changed(overrides: Mapping[str, Any], defaults: Mapping[str, Any]) -> list[str]:
    """The numeric parameters ``overrides`` sets to other values than ``defaults``."""
    return [k for k, v in overrides.items() if isinstance(v, (int, float))
            and not isinstance(v, bool) and k in defaults
            and isinstance(defaults[k], (int, float)) and float(v) != float(defaults[k])]


def analyze_finite(ref: str, overrides: Mapping[str, Any], defaults: Mapping[str, Any],
                   **kw: Any) -> AnalysisResult:
    """:func:`.analyze.analyze` (``kw`` passed on), with a design so far out of range that the
    linear model's matrices overflow to inf/NaN before any spectral radius exists (a 1e-300 kg
    mass: 1/m) refused as a :class:`ParameterError` naming the first changed parameter."""
    try:
        with _quiet_numerics():
            return analyze(ref, overrides, **kw)
    except (np.linalg.LinAlgError, OverflowError, ZeroDivisionError) as exc:
        changed = _changed(overrides, defaults)
        field = changed[0] if changed else "(design)"
        raise ParameterError(
            field, overrides.get(field, "defaults"),
            "a design whose linearized sampled loop is finite (its matrices overflowed: "
            f"{type(exc).__name__}: {exc})",
            hint="bring the changed parameters back toward their defaults; 'run --force' runs "
                 "it without the check") from None


def _study_periods(ref: str, overrides: Mapping[str, Any]) -> list[float]:
    """The sample times a study runs at beyond the one its analysis is made at: for
    ``boundary-layer`` every ``T_values`` entry (``analyze`` takes ``representative_T``);
    nothing for the others."""
    sc = resolve_scenario(ref)
    if sc.name != "boundary-layer":
        return []
    p = sc.parameters(overrides).model_dump()
    return [float(T) for T in p["T_values"] if float(T) != float(p["representative_T"])]


@dataclass(frozen=True)
class Nearest:
    """The nearest stable value of one changed parameter (nan: none between it and the default)."""

    parameter: str
    value: float
    given: float
    default: float


def nearest_stable(ref: str, overrides: Mapping[str, Any], param: str, default: float,
                   *, rtol: float = 1e-3) -> Nearest:
    """The value of ``param`` nearest to its value in ``overrides`` at which every mode is
    stable, between that value and ``default`` (bisection on the linear model)."""
    given = float(overrides[param])

    def stable(v: float) -> bool:
        ov = dict(overrides)
        ov[param] = type(overrides[param])(v) if isinstance(overrides[param], int) else v
        try:
            with _quiet_numerics():
                return analyze(ref, ov, quick=True).stable
        except (ParameterError, ModelError):
            return False

    if given == default:
        return Nearest(param, math.nan, given, default)
    br = bisect_bracket(stable, given, default, rtol=rtol)
    return Nearest(param, math.nan if br is None else br[1], given, default)


def check_before_run(ref: str, overrides: Mapping[str, Any],
                     defaults: Mapping[str, Any]) -> AnalysisResult:
    """Raise :class:`ParameterError` when a linearized mode is unstable (module docstring);
    returns the analysis otherwise. ``overrides``: the parameters the user set; ``defaults``: the
    scenario's defaults (the end of the search for the nearest stable value)."""
    changed = _changed(overrides, defaults)
    res = analyze_finite(ref, overrides, defaults, quick=True)
    modes = list(res.modes)
    periods = _study_periods(ref, overrides)
    for T in periods:  # boundary-layer runs every law at each T: check each, not one
        with _quiet_numerics():
            modes += analyze(ref, {**overrides, "representative_T": T}, quick=True).modes
    bad = [m for m in modes if not m.stable]
    if not bad:
        return res
    worst = max(bad, key=lambda m: m.spectral_radius)
    hints = []
    for k in changed:
        nr = nearest_stable(ref, overrides, k, float(defaults[k]))
        if math.isfinite(nr.value):
            hints.append(f"nearest stable {k} = {nr.value:.4g} (default {nr.default:g})")
    field = changed[0] if changed else "(design)"
    if periods and worst.T in periods and "T_values" in overrides:
        field = "T_values"  # the study's own grid holds the unstable period
    value = overrides.get(field, "defaults")
    at = f" at T = {worst.T:g} s" if periods else ""
    allowed = (f"a design whose linearized sampled loop is stable: mode '{worst.name}'{at} has "
               f"spectral radius {worst.spectral_radius:.5g} >= 1")
    hint = "; ".join([*hints, "'slidingmodes analyze' shows every mode; --force runs it anyway"])
    raise ParameterError(field, value, allowed, hint=hint)
