"""Chattering, actuator health and noise-robust event counts: pure functions of sampled signals.

Commands are time-major arrays: ``u`` of shape ``(n,)`` (one actuator) or ``(n, n_u)`` (one
column per actuator); ``t`` of shape ``(n,)`` in [s], strictly increasing. Every function returns
one number per actuator (a float for a 1-D command, an array of shape ``(n_u,)`` otherwise).

* :func:`saturation_fraction` -- fraction of samples at an actuator bound.
* :func:`chattering_index` -- total variation of the command per second divided by the command's
  range [1/s] (the measure OpenSMC reports): a smooth command that sweeps its range once in a run
  of length L scores about 1/L; a command that jumps between its extremes at f Hz scores 2 f.
* :func:`dominant_frequency` -- the frequency [Hz] of the largest spectral peak of the command
  after its mean and linear trend are removed (Hann window).
* :func:`oscillation_frequency` -- the same of the command's increments ``u_{k+1} - u_k``: the
  oscillation that makes its total variation (a slow stroke under a fast buzz gives the buzz).
* :func:`hysteretic_segments`, :func:`count_events`, :func:`count_switches` -- events of a noisy
  signal (contact cycles, mode switches) counted with a hysteresis band (a Schmitt trigger: on
  above ``on``, off below ``off``) and a minimum duration (shorter runs are not events; shorter gaps
  do not split an event).

Every run gets the actuator health of its commands (:func:`add_actuator_health`, called by
:meth:`slidingmodes.experiment.scenario.Scenario.run` for every scenario, built-in or file): an
actuator is a channel ``X`` recorded with its request ``X_req`` (the controller writes both:
applied after the bound, requested before it), so the health needs no per-scenario code. A run
with pass flags gets the flag :data:`NO_CHATTER_FLAG` (every actuator's chattering index below
:data:`CHATTER_LIMIT`); a run shorter than :data:`SHORTEST_CHATTER_RUN` gets
:data:`BOUND_CHATTER_FLAG` instead (:func:`chatters_at_bound`: a command banging at its bound is
chattering however short the run).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..core.types import FloatArray, MetricSpec
from ..errors import ParameterError

#: the "no chattering" threshold on the chattering index [1/s]: below it the command's total
#: variation is less than 2.5 sweeps of its whole range per second (a smooth stroke scores
#: about 2 / its period; full-range chattering at f Hz scores 2 f)
CHATTER_LIMIT = 5.0
#: runs shorter than this [s] do not get the no-chattering flag: one smooth stroke across the
#: command's range scores 1 / duration, which reaches the threshold below 0.2 s, and a command
#: that barely moves in so short a run has a range too small to measure chattering against
SHORTEST_CHATTER_RUN = 2.0 / CHATTER_LIMIT
#: the pass flag every run with pass flags gets (its text states the threshold)
NO_CHATTER_FLAG = f"no chattering (chattering index < {CHATTER_LIMIT:g} /s, every actuator)"
#: chattering *at the bound* (:func:`chatters_at_bound`): an actuator at its bound in at least
#: this fraction of the samples ...
BOUND_FRACTION = 0.05
#: ... whose command sweeps its range at least this many times in the run (and at least
#: CHATTER_LIMIT times a second). The range is then the actuator's own (from its bound), so
#: neither sensor noise on a still command nor one smooth stroke can reach it
BOUND_SWEEPS = 20.0
#: the pass flag a run shorter than SHORTEST_CHATTER_RUN gets instead of NO_CHATTER_FLAG
BOUND_CHATTER_FLAG = (f"no chattering at the bound (no actuator at its bound in >= "
                      f"{100 * BOUND_FRACTION:g} % of the samples sweeps its range >= "
                      f"{BOUND_SWEEPS:g} times)")


def chatters_at_bound(health: Mapping[str, float], duration: float) -> bool:
    """Does one actuator's health (:func:`actuator_health`) over a run of ``duration`` [s] show
    chattering at its bound: at the bound in >= :data:`BOUND_FRACTION` of the samples, and
    ``chattering_index * duration`` (sweeps of its range) >= max(:data:`BOUND_SWEEPS`,
    :data:`CHATTER_LIMIT` * duration)? Judged where the index alone is not (runs shorter than
    :data:`SHORTEST_CHATTER_RUN`, runs with sensor noise): a command banging between its bounds
    at f Hz scores 2 f sweeps a second."""
    sweeps = float(health["chattering_index"]) * duration
    return (float(health["saturation_fraction"]) >= BOUND_FRACTION
            and sweeps >= max(BOUND_SWEEPS, CHATTER_LIMIT * duration))


def _columns(u: ArrayLike) -> tuple[FloatArray, bool]:
    a = np.asarray(u, dtype=float)
    if a.ndim == 1:
        return a[:, None], True
    if a.ndim != 2:
        raise ParameterError("u", a.shape, "a command of shape (n,) or (n, n_u)")
    return a, False


def _out(vals: FloatArray, scalar: bool) -> float | FloatArray:
    return float(vals[0]) if scalar else vals


def _per_actuator(bound: ArrayLike | None, n_u: int, default: float) -> FloatArray:
    if bound is None:
        return np.full(n_u, default)
    b = np.broadcast_to(np.asarray(bound, dtype=float), (n_u,))
    return np.array(b, dtype=float)


def saturation_fraction(
    u: ArrayLike,
    lower: ArrayLike | None,
    upper: ArrayLike | None,
    *,
    rtol: float = 1e-9,
) -> float | FloatArray:
    """Fraction of samples (0..1) at which each actuator's command is at its bound.

    Args:
        u: applied commands, shape (n,) or (n, n_u) [command unit].
        lower, upper: the bounds, scalars or shape (n_u,) [command unit]; None: no bound on that
            side (for a symmetric norm bound pass ``-u0, u0``).
        rtol: a sample counts as at the bound when within ``rtol * (upper - lower)`` of it (or
            ``rtol * max(1, |bound|)`` for a one-sided bound).
    """
    a, scalar = _columns(u)
    n_u = a.shape[1]
    lo = _per_actuator(lower, n_u, -math.inf)
    hi = _per_actuator(upper, n_u, math.inf)
    span = np.where(np.isfinite(hi - lo), hi - lo, np.maximum(1.0, np.abs(
        np.where(np.isfinite(hi), hi, np.where(np.isfinite(lo), lo, 1.0)))))
    tol = rtol * span
    at = (a >= hi - tol) | (a <= lo + tol)
    frac = np.mean(at, axis=0) if a.shape[0] else np.full(n_u, math.nan)
    return _out(np.asarray(frac, dtype=float), scalar)


def chattering_index(t: ArrayLike, u: ArrayLike) -> float | FloatArray:
    """Total variation of the command per second divided by its range [1/s].

    ``sum |u_{k+1} - u_k| / (t_end - t_0) / (max u - min u)`` per actuator; 0 for a constant
    command (and for fewer than two samples).
    """
    a, scalar = _columns(u)
    tt = np.asarray(t, dtype=float)
    if tt.shape[0] != a.shape[0]:
        raise ParameterError("t", tt.shape, f"the {a.shape[0]} samples of u")
    if a.shape[0] < 2:
        return _out(np.zeros(a.shape[1]), scalar)
    dur = float(tt[-1] - tt[0])
    tv = np.sum(np.abs(np.diff(a, axis=0)), axis=0)
    rng = np.ptp(a, axis=0)
    idx = np.where(rng > 0, tv / np.where(rng > 0, rng, 1.0) / dur, 0.0)
    return _out(np.asarray(idx, dtype=float), scalar)


@lru_cache(maxsize=4)
def _trend_and_window(n: int) -> tuple[FloatArray, float, FloatArray]:
    """The centred sample index s, s @ s and the Hann window of n samples (read-only; kept
    for the next run of the same length, e.g. a Monte Carlo's seeds)."""
    s = np.asarray(np.arange(n) - (n - 1) / 2.0, dtype=np.float64)
    w = np.asarray(np.hanning(n), dtype=np.float64)
    s.flags.writeable = False
    w.flags.writeable = False
    return s, float(np.einsum("i,i->", s, s)), w


#: a length whose largest prime factor is above this is transformed by one Cooley-Tukey split
#: (:func:`_split`) rather than by scipy's Bluestein over the whole length
SPLIT_PRIME = 64


def _largest_prime_factor(n: int) -> int:
    p, f = 1, 2
    while f * f <= n:
        while n % f == 0:
            p, n = f, n // f
        f += 1
    return max(p, n)


@lru_cache(maxsize=4)
def _split(n: int) -> tuple[int, int, Any] | None:
    """For a length n = n1 * p with a large prime factor p (and n1 >= 2): (n1, p, the twiddle
    factors exp(-2 pi i k1 j / n) of shape (n1 // 2 + 1, p), read-only); None for a length
    scipy transforms fast as it is (or a prime one). Kept per length, like
    :func:`_trend_and_window`."""
    import scipy.fft  # here, not at import: the CLI's warm-up thread imports it beside the run

    if n < 4 * SPLIT_PRIME or scipy.fft.next_fast_len(n, real=True) == n:
        return None
    p = _largest_prime_factor(n)
    if p <= SPLIT_PRIME or p == n:
        return None
    n1 = n // p
    k1 = np.arange(n1 // 2 + 1, dtype=np.int64)[:, None]
    j = np.arange(p, dtype=np.int64)[None, :]
    tw = np.exp((-2j * np.pi / n) * ((k1 * j) % n))
    tw.flags.writeable = False
    return n1, p, tw


def rfft_magnitude(x: FloatArray) -> FloatArray:
    """``|scipy.fft.rfft(x)|`` of a real 1-D signal (the one-sided amplitude spectrum, n // 2 + 1
    bins), the same discrete Fourier transform computed faster at a length with a large prime
    factor (a Monte Carlo seed's 628 317 = 3^4 x 7757 increments: scipy's Bluestein over the
    whole length takes ~4x as long): one Cooley-Tukey step n = n1 * p, the n1-point transforms
    of the real columns, the twiddle factors, then the p-point transforms of the n1 // 2 + 1
    rows that real input needs (the other rows are their conjugates). It differs from scipy's
    whole-length transform by rounding only (~1e-15 of the largest bin)."""
    import scipy.fft  # (see _split)

    n = x.shape[0]
    sp = _split(n)
    if sp is None:
        return np.abs(scipy.fft.rfft(x))  # scipy's: 2x numpy's at awkward lengths
    n1, p, tw = sp
    h1 = n1 // 2 + 1
    # x[p * i + j] (i < n1, j < p): X[k1 + n1 * k2] = sum_j e^{-2 pi i j k2 / p}
    #   [e^{-2 pi i j k1 / n} sum_i x[p i + j] e^{-2 pi i i k1 / n1}]
    a = scipy.fft.rfft(x.reshape(n1, p), axis=0)  # (h1, p): k1 < h1
    a *= tw
    b = np.abs(scipy.fft.fft(a, axis=1, overwrite_x=True))  # |X[k1 + n1 k2]|, k1 < h1
    full = np.empty((p, n1))  # full[k2, k1] = |X[k1 + n1 k2]|, so full.ravel()[k] = |X[k]|
    full[:, :h1] = b.T
    # k1 >= h1: X[k1 + n1 k2] = conj X[(n1 - k1) + n1 (p - 1 - k2)] (real input)
    full[:, h1:] = b[n1 - h1:0:-1, ::-1].T if n1 - h1 > 0 else b[:0].T
    return full.reshape(-1)[: n // 2 + 1]


def dominant_frequency(t: ArrayLike, u: ArrayLike) -> float | FloatArray:
    """Frequency [Hz] of the largest spectral peak of each command's oscillation.

    The mean and the linear trend are removed, a Hann window applied, and the peak of the
    one-sided amplitude spectrum refined by parabolic interpolation of its logarithm (accurate to
    a small fraction of the bin width 1/(t_end - t_0)). Samples must be uniform. 0 for a command
    without oscillation (constant or linear).
    """
    a, scalar = _columns(u)
    tt = np.asarray(t, dtype=float)
    n = a.shape[0]
    if n < 4:
        return _out(np.zeros(a.shape[1]), scalar)
    dt = float(np.median(np.diff(tt)))
    s, ss, w = _trend_and_window(n)
    out = np.zeros(a.shape[1])
    for j in range(a.shape[1]):
        x = a[:, j] - np.mean(a[:, j])
        # einsum, not BLAS: a multi-threaded BLAS's dot of a long run's samples costs ~30x
        # the CPU (its threads spin), and a plain run's process has one
        x = x - s * float(np.einsum("i,i->", s, x)) / ss
        spec = rfft_magnitude(x * w)
        spec[0] = 0.0
        if not np.any(spec > 1e-12 * max(1e-300, float(np.max(np.abs(a[:, j]))) * n)):
            continue
        k = int(np.argmax(spec))
        delta = 0.0
        if 0 < k < spec.size - 1 and spec[k - 1] > 0 and spec[k + 1] > 0:
            lm, l0, lp = np.log(spec[k - 1]), np.log(spec[k]), np.log(spec[k + 1])
            den = lm - 2.0 * l0 + lp
            delta = 0.5 * (lm - lp) / den if den != 0 else 0.0
        out[j] = (k + delta) / (n * dt)
    return _out(out, scalar)


def oscillation_frequency(t: ArrayLike, u: ArrayLike) -> float | FloatArray:
    """Frequency [Hz] of the largest spectral peak of the command's increments
    ``u_{k+1} - u_k`` (:func:`dominant_frequency` of them; differencing weights the spectrum by
    ``2 sin(pi f T)``, so a slow stroke does not hide a fast oscillation riding on it)."""
    a, scalar = _columns(u)
    tt = np.asarray(t, dtype=float)
    if a.shape[0] < 5:
        return _out(np.zeros(a.shape[1]), scalar)
    f = dominant_frequency(0.5 * (tt[1:] + tt[:-1]), np.diff(a, axis=0))
    return _out(np.atleast_1d(np.asarray(f, dtype=float)), scalar)


def bound_active(u: ArrayLike, u_req: ArrayLike, *, rtol: float = 1e-9) -> float | FloatArray:
    """Fraction of samples (per actuator) at which the applied command ``u`` differs from the
    requested ``u_req``: the bound (a clip or a norm bound) was active, so the actuator was at
    it. Works without knowing the bound's value."""
    a, scalar = _columns(u)
    r, _ = _columns(u_req)
    if r.shape != a.shape:
        raise ParameterError("u_req", r.shape, f"the shape {a.shape} of u")
    at = np.abs(a - r) > rtol * (np.abs(a) + np.abs(r)) + 1e-300
    frac = np.mean(at, axis=0) if a.shape[0] else np.full(a.shape[1], math.nan)
    return _out(np.asarray(frac, dtype=float), scalar)


def command_channels(channels: Mapping[str, FloatArray]) -> list[str]:
    """The actuator commands of a trajectory: every channel ``X`` with a channel ``X_req``."""
    return [k for k in channels if not k.endswith("_req") and f"{k}_req" in channels]


def _stack(cols: list[FloatArray]) -> FloatArray:
    """The columns as an (n, k) array: one contiguous column is viewed as (n, 1), the same
    memory layout as ``np.column_stack`` gives it, without the copy."""
    if len(cols) == 1 and cols[0].ndim == 1 and cols[0].flags.c_contiguous:
        return cols[0][:, None]
    return np.column_stack(cols)


def actuator_health(channels: Mapping[str, FloatArray]) -> dict[str, dict[str, float]]:
    """Per actuator command of a trajectory (:func:`command_channels`, time ``t``):
    ``saturation_fraction`` [1] (:func:`bound_active`), ``chattering_index`` [1/s] and
    ``oscillation_frequency`` [Hz], over the samples without a fault (``fault == 0`` when the
    trajectory has that channel)."""
    names = command_channels(channels)
    if not names or "t" not in channels:
        return {}
    t = np.asarray(channels["t"], dtype=float)
    ok: Any = slice(None)  # every sample (no copies), unless a fault or a non-finite one
    if "fault" in channels:
        no_fault = np.asarray(channels["fault"], dtype=float) == 0
        if not no_fault.all():
            ok = no_fault
    t = t[ok]
    u = _stack([np.asarray(channels[k], dtype=float)[ok] for k in names])
    req = _stack([np.asarray(channels[f"{k}_req"], dtype=float)[ok] for k in names])
    good = np.all(np.isfinite(u), axis=1) & np.all(np.isfinite(req), axis=1)
    if not good.all():
        t, u, req = t[good], u[good], req[good]
    sat = np.atleast_1d(np.asarray(bound_active(u, req), dtype=float))
    ci = np.atleast_1d(np.asarray(chattering_index(t, u), dtype=float))
    freq = np.atleast_1d(np.asarray(oscillation_frequency(t, u), dtype=float))
    return {k: {"saturation_fraction": float(sat[i]), "chattering_index": float(ci[i]),
                "oscillation_frequency": float(freq[i])} for i, k in enumerate(names)}


HEALTH_SPECS = {
    "saturation_fraction": ("1", "fraction of samples at the bound (applied != requested)"),
    "chattering_index": ("1/s", "total variation per second / range (OpenSMC's chattering "
                         f"index; 'no chattering' below {CHATTER_LIMIT:g} /s)"),
    "oscillation_frequency": ("Hz", "largest spectral peak of the command's increments"),
}
ACTUATOR_SPEC = MetricSpec(
    "(nested)", "per actuator command: saturation_fraction [1] (fraction of samples at the bound: "
    "applied != requested), chattering_index [1/s] (total variation per second / range, the "
    "OpenSMC measure), oscillation_frequency [Hz] (largest spectral peak of the increments); "
    "samples without a fault")


def add_actuator_health(metrics: dict[str, Any], specs: dict[str, MetricSpec],
                        channels: Mapping[str, FloatArray],
                        health: dict[str, dict[str, float]] | None = None) -> None:
    """Add ``actuators`` (:func:`actuator_health`) to a run's metrics, and the flag
    :data:`NO_CHATTER_FLAG` to its pass flags: to a ``pass`` table of flags, and to an overall
    ``all_pass`` (which then requires it; the flag itself is ``no_chattering``). A run without
    actuator commands is left as it is; a run shorter than :data:`SHORTEST_CHATTER_RUN` gets
    :data:`BOUND_CHATTER_FLAG` (:func:`chatters_at_bound`) instead of the flag.

    ``health``: :func:`actuator_health` of these channels when the caller has it already;
    otherwise ``metrics["actuators"]`` when a preset left it there (computed from the same
    trajectory), else it is computed here (its FFTs are most of a long run's metric time)."""
    if health is None and isinstance(metrics.get("actuators"), dict):
        health = metrics["actuators"]
    if health is None:
        health = actuator_health(channels)
    if not health:
        return
    metrics["actuators"] = health
    specs["actuators"] = ACTUATOR_SPEC
    for name in health:  # each value its own unit (the report shows them)
        for key, (unit, what) in HEALTH_SPECS.items():
            specs[f"actuators.{name}.{key}"] = MetricSpec(unit, f"{what} of {name}")
    t = np.asarray(channels["t"], dtype=float) if "t" in channels else np.zeros(0)
    if t.size < 2:
        return
    duration = float(t[-1] - t[0])
    if duration < SHORTEST_CHATTER_RUN:  # the index alone cannot judge a short run
        flag = BOUND_CHATTER_FLAG
        ok = not any(chatters_at_bound(h, duration) for h in health.values())
    else:
        flag = NO_CHATTER_FLAG
        ok = all(h["chattering_index"] < CHATTER_LIMIT for h in health.values())
    flags = metrics.get("pass")
    if isinstance(flags, dict):
        flags[flag] = ok
    if isinstance(metrics.get("all_pass"), bool):
        metrics["no_chattering"] = ok
        specs["no_chattering"] = MetricSpec("1", flag)
        metrics["all_pass"] = bool(metrics["all_pass"] and ok)
        if "all_pass" in specs:
            old = specs["all_pass"]
            specs["all_pass"] = MetricSpec(old.unit, f"{old.description}; and {flag}")


def _merge_short(segs: list[tuple[int, int]], t: FloatArray, min_duration: float
                 ) -> list[tuple[int, int]]:
    """Gaps shorter than ``min_duration`` join their neighbours; then runs shorter than it go."""
    if min_duration <= 0 or not segs:
        return segs
    merged = [segs[0]]
    for a, b in segs[1:]:
        pa, pb = merged[-1]
        if t[min(a, t.size - 1)] - t[pb - 1] < min_duration:
            merged[-1] = (pa, b)
        else:
            merged.append((a, b))
    return [(a, b) for a, b in merged if t[b - 1] - t[a] >= min_duration]


def hysteretic_segments(
    x: ArrayLike,
    on: float,
    off: float,
    *,
    t: ArrayLike | None = None,
    min_duration: float = 0.0,
) -> list[tuple[int, int]]:
    """The events of a noisy signal as half-open index intervals [start, stop).

    A Schmitt trigger: an event starts where ``x`` first exceeds ``on`` and ends where it falls
    below ``off`` (``off <= on``; the band ``on - off`` must exceed the noise's peak-to-peak for
    grazing noise not to count). With ``t`` [s] and ``min_duration`` [s] > 0, gaps shorter than
    ``min_duration`` between events are closed and events shorter than it are dropped.
    """
    if not (off <= on):
        raise ParameterError("off", off, f"off <= on = {on:g} (the hysteresis band)")
    a = np.asarray(x, dtype=float)
    state = False
    starts: list[int] = []
    stops: list[int] = []
    above = a > on
    below = a < off
    i = 0
    n = a.size
    while i < n:  # argmax of a boolean array stops at its first True (no index list built)
        crossing = below if state else above
        j = i + int(np.argmax(crossing[i:]))
        if not crossing[j]:
            break
        i = j
        (stops if state else starts).append(i)
        state = not state
    if state:
        stops.append(n)
    segs = list(zip(starts, stops))
    if min_duration > 0:
        if t is None:
            raise ParameterError("t", None, "the sample times [s] when min_duration > 0")
        segs = _merge_short(segs, np.asarray(t, dtype=float), min_duration)
    return segs


def count_events(
    x: ArrayLike,
    on: float,
    off: float,
    *,
    t: ArrayLike | None = None,
    min_duration: float = 0.0,
) -> int:
    """Number of events (e.g. contact cycles: ``x = F_e``, ``on = 0.1 N``, ``off = 0.02 N``) of
    :func:`hysteretic_segments`."""
    return len(hysteretic_segments(x, on, off, t=t, min_duration=min_duration))


def count_switches(flag: ArrayLike, *, t: ArrayLike | None = None,
                   min_duration: float = 0.0) -> int:
    """Changes of a 0/1 mode channel (e.g. ``force_mode``) that last at least ``min_duration``
    [s]: runs of either value shorter than it are absorbed into their surroundings first."""
    f = np.asarray(flag, dtype=float)
    keep: Any = ~np.isnan(f)
    if keep.all():
        keep = slice(None)  # every sample: no copies
    f = f[keep]
    if f.size < 2:
        return 0
    segs = hysteretic_segments(f, 0.5, 0.5, t=None)
    if min_duration > 0:
        if t is None:
            raise ParameterError("t", None, "the sample times [s] when min_duration > 0")
        segs = _merge_short(segs, np.asarray(t, dtype=float)[keep], min_duration)
    n = 2 * len(segs)
    if segs and segs[0][0] == 0:
        n -= 1
    if segs and segs[-1][1] == f.size:
        n -= 1
    return n
