"""The controller's own difference equations, read off the reference controller object.

The discrete controller (:class:`~slidingmodes.control.controller.SlidingModeController`, its
manifolds, reaching law, estimator and actuation, whatever their parameters) is, in one mode and
away from its bounds, a linear time-invariant map from the measurement sequence to the command
sequence. Rather than writing its law a third time, we run the object itself: around a nominal
measurement sequence (the operating point) each measured signal is perturbed by +-eps at one
sample, and the central differences of the commands are the controller's Markov parameters
(impulse response) from that signal. python-control's eigensystem realization
(``ct.eigensys_realization``) turns them into a minimal ``StateSpace`` with ``dt = T``; the
realization is checked against the measured impulse response (``fit_error``).

The same holds for a site of a split teleoperator, whose inputs also include the running
integrals the link delivers.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import control as ct
import numpy as np

from ...control.controller import SlidingModeController
from ...control.saturation import NoSaturation
from ...core.types import FloatArray, Measurement
from ...errors import ModelError

Signals = dict[str, FloatArray]


@dataclass(frozen=True)
class IdentifiedController:
    """A controller's linearization.

    Attributes:
        sys: ``StateSpace`` (dt = T): inputs ``inputs`` (measurement deviations, SI), outputs the
            command deviations (all components of ``u``).
        inputs: the measured signals, in input order.
        markov: measured impulse response, shape (n_u, n_in, L).
        fit_error: max |realized - measured| impulse response, relative to max |measured|.
        order: realization order.
    """

    sys: ct.StateSpace
    inputs: tuple[str, ...]
    markov: FloatArray
    fit_error: float
    order: int


def unbounded(controller: SlidingModeController) -> SlidingModeController:
    """A copy of ``controller`` whose actuation has no bound (same gains, same everything else),
    on the reference step: the linear model is the controller away from its bounds, and an
    identification run without the plant must not wind the commands onto them."""
    act = controller.actuation
    if dataclasses.is_dataclass(act) and not isinstance(act, type) and hasattr(act, "saturation"):
        act = dataclasses.replace(act, saturation=NoSaturation())
    return controller.copy_with(actuation=act, engine="reference")


def _run(controller: SlidingModeController, seq: Sequence[Signals], t0: float, T: float,
         tau_init: FloatArray | None, assemble: Callable[[Signals], Signals]) -> FloatArray:
    controller.reset(Measurement(t0, assemble(seq[0])), tau_init)
    out = []
    for k, sig in enumerate(seq):
        out.append(np.array(controller.step(Measurement(t0 + k * T, assemble(sig))).u, float))
    return np.array(out)


def _eps(val: FloatArray, scale: float) -> float:
    return 1e-5 * max(float(np.max(np.abs(val))), scale)


def markov_parameters(
    controller: SlidingModeController,
    nominal: Callable[[int], Signals],
    inputs: Sequence[str],
    T: float,
    *,
    t0: float,
    tau_init: FloatArray | None = None,
    scales: Mapping[str, float] | None = None,
    assemble: Callable[[Signals], Signals] | None = None,
    n_warm: int = 30,
    n_resp: int = 200,
) -> FloatArray:
    """Impulse response of ``controller`` from each signal of ``inputs`` to its commands, shape
    (n_u, n_in, n_resp): central differences of two runs with the signal at sample ``n_warm``
    moved by +-eps (eps = 1e-5 x the signal's magnitude, at least 1e-5 x ``scales[name]``)."""
    asm = assemble or (lambda s: s)
    controller = unbounded(controller)
    n = n_warm + n_resp
    base = [nominal(k) for k in range(n)]
    cols = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name in inputs:
            eps = _eps(base[n_warm][name], (scales or {}).get(name, 1e-6))
            runs = []
            for sgn in (1.0, -1.0):
                seq = [dict(s) for s in base]
                seq[n_warm] = dict(seq[n_warm])
                seq[n_warm][name] = base[n_warm][name] + sgn * eps
                runs.append(_run(controller, seq, t0, T, tau_init, asm))
            cols.append((runs[0][n_warm:] - runs[1][n_warm:]) / (2 * eps))  # (n_resp, n_u)
    H = np.stack(cols, axis=1)  # (n_resp, n_in, n_u)
    if not np.all(np.isfinite(H)):
        raise ModelError("the controller's response to a small perturbation is not finite")
    return np.transpose(H, (2, 1, 0))


def _fit(sysn: ct.StateSpace, order: int, markov: FloatArray, ro: FloatArray, ri: FloatArray,
         T: float) -> tuple[ct.StateSpace, float]:
    """The order-``order`` truncation of the balanced ERA realization ``sysn`` (of the normalized
    response), scaled back to the channels' units, and its relative fit error."""
    A = np.asarray(sysn.A)[:order, :order]
    B = np.asarray(sysn.B)[:order] * ri[None, :]
    C = np.asarray(sysn.C)[:, :order] * ro[:, None]
    D = np.asarray(sysn.D) * ro[:, None] * ri[None, :]
    Hr = np.zeros_like(markov)
    Hr[:, :, 0] = D
    x = B.copy()
    for k in range(1, markov.shape[2]):
        Hr[:, :, k] = C @ x
        x = A @ x
    # the error of each channel pair relative to that pair's largest value (pairs below 1e-6 of
    # the largest: relative to that)
    scale = np.max(np.abs(markov), axis=2)
    scale = np.maximum(scale, 1e-6 * np.max(np.abs(markov)))
    err = float(np.max(np.abs(Hr - markov) / scale[:, :, None]))
    return ct.ss(A, B, C, D, T), err


#: the highest realization order tried
MAX_ORDER = 24


def realize(markov: FloatArray, T: float, *, floor: float = 1e-6, fit_tol: float = 1e-8
            ) -> tuple[ct.StateSpace, int, float]:
    """Minimal realization of an impulse response (n_out, n_in, L) by ERA; returns (sys, order,
    relative fit error). Channels are normalized before the SVD so that units do not matter.

    One balanced realization (``ct.eigensys_realization``) at the number of significant Hankel
    singular values (at most :data:`MAX_ORDER`); a lower order of ERA is the leading block of the
    balanced one, so every order is tried from that one SVD."""
    q, p, L = markov.shape
    ro = np.max(np.abs(markov), axis=(1, 2))
    ri = np.max(np.abs(markov), axis=(0, 2))
    ro = np.where(ro > 0, ro, 1.0)
    ri = np.where(ri > 0, ri, 1.0)
    Hn = markov / ro[:, None, None] / ri[None, :, None]
    mm = (L - 1) // 2 - 1
    if np.max(np.abs(Hn[:, :, 1:])) == 0.0:  # a static controller
        D = markov[:, :, 0]
        return ct.ss(np.zeros((0, 0)), np.zeros((0, p)), np.zeros((q, 0)), D, T), 0, 0.0
    _, S = ct.eigensys_realization(Hn, 1, m=mm, n=mm)
    n_sig = int(np.count_nonzero(S > floor * S[0]))
    r_max = min(max(1, n_sig), MAX_ORDER, mm * min(p, q))
    sysn, _ = ct.eigensys_realization(Hn, r_max, m=mm, n=mm)
    fits = [_fit(sysn, r, markov, ro, ri, T) for r in range(1, r_max + 1)]
    errs = np.array([e for _, e in fits])
    # the smallest order within reach of the best fit: higher orders only fit the rounding
    # noise of the differences (with modes that nearly cancel, but may sit outside |z| = 1)
    good = np.flatnonzero(errs <= max(fit_tol, 10.0 * float(np.min(errs))))
    r0 = int(good[0])
    return fits[r0][0], r0 + 1, float(errs[r0])


def identify_controller(
    controller: SlidingModeController,
    nominal: Callable[[int], Signals],
    inputs: Sequence[str],
    T: float,
    *,
    t0: float,
    tau_init: FloatArray | None = None,
    scales: Mapping[str, float] | None = None,
    assemble: Callable[[Signals], Signals] | None = None,
    max_fit_error: float = 1e-4,
    lengths: Sequence[int] = (64, 200),
    n_warm: int = 30,
) -> IdentifiedController:
    """The controller's linearization as a ``StateSpace`` (see module docstring).

    The impulse response is measured over ``lengths[0]`` samples first (enough for a realization
    of order up to about a third of it); a realization that does not fit, or whose Hankel matrix
    has more significant singular values than the order it may have, is measured again over the
    next length.

    Raises:
        ModelError: the realization does not reproduce the measured impulse response within
            ``max_fit_error`` (the controller is not linear there: a relay, a mode switch).
    """
    for n_resp in lengths:
        H = markov_parameters(controller, nominal, inputs, T, t0=t0, tau_init=tau_init,
                              scales=scales, assemble=assemble, n_resp=n_resp,
                              n_warm=n_warm)
        sys, order, err = realize(H, T)
        if math.isfinite(err) and err <= max_fit_error and 3 * order < n_resp:
            break
    if not math.isfinite(err) or err > max_fit_error:
        raise ModelError(f"the controller is not linear around this operating point (its "
                         f"realization misses the impulse response by {err:.2g})")
    sys = ct.ss(sys.A, sys.B, sys.C, sys.D, T, inputs=list(inputs),
                outputs=[f"u{i}" for i in range(H.shape[0])])
    return IdentifiedController(sys, tuple(inputs), H, err, order)
