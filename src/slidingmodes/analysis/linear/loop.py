"""The closed sampled loop of one mode and its figures of merit.

The plant ``P`` (commands -> measurements, dt = T; :mod:`.plant`), the link if any and the
controllers (measurements -> commands, dt = T; :mod:`.identify`) are connected by signal name
with ``ct.interconnect`` into the loop cut at the actuator inputs, which closes with u = c + w
(``ct.feedback(..., sign=+1)``). The loop that matters is the one
broken at the actuator input: L = -K P (per actuator, the others closed), whose gain, phase and
delay margins ``ct.stability_margins`` gives. Closed-loop modes that no input reaches or no
sensor sees (the Bouc-Wen offset of the PZT) are not part of the loop: they are reported in the
notes and left out of the spectral radius (:func:`hidden_poles`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control as ct
import numpy as np
from numpy.typing import NDArray

from ...core.types import FloatArray

#: a mode is stable when every closed-loop pole lies inside |z| < 1 - STABILITY_TOL
STABILITY_TOL = 1e-9


@dataclass
class Margins:
    """Margins of the loop broken at one actuator input (the other loops closed).

    Attributes:
        actuator: index of the command component.
        gain_margin: factor [1] by which the loop gain may grow (inf: never crosses -180 deg).
        gain_margin_db: the same in dB.
        phase_margin: [deg], the smallest over the gain crossovers (inf: the loop gain never
            reaches 1).
        delay_margin: extra delay [s] the loop tolerates: the smallest phase margin (wrapped to
            [0, 360) deg) / crossover frequency over all crossovers.
        crossover: the gain-crossover frequency of ``phase_margin`` [rad/s] (nan: none).

    The frequency response is evaluated on a grid of 800 points up to the Nyquist frequency
    (``ct.frequency_response``) and the margins taken from it (``ct.stability_margins`` of the
    ``FrequencyResponseData``), which is robust to the near pole-zero cancellations of
    identified models.
    """

    actuator: int
    gain_margin: float
    gain_margin_db: float
    phase_margin: float
    delay_margin: float
    crossover: float


@dataclass
class ModeResult:
    """The linearized sampled closed loop of one mode.

    Attributes:
        name: mode name (``position/free``, ``force``, ``contact`` ...).
        T: control period [s].
        spectral_radius: max |z| of the closed-loop poles [1].
        poles: closed-loop poles (complex, z-plane).
        stable: spectral radius < 1.
        margins: per actuator, the loop broken at its input.
        closed_loop: the closed loop ``StateSpace`` (dt = T): inputs an additive disturbance at
            each actuator input, outputs the commands then the signals named in ``outputs``.
        open_loop: the loop cut at the actuator inputs (inputs the commands, outputs as above).
        notes: what the model includes or leaves out (operating point, removed modes, fit error).
    """

    name: str
    T: float
    spectral_radius: float
    poles: FloatArray
    stable: bool
    margins: list[Margins]
    closed_loop: ct.StateSpace
    open_loop: ct.StateSpace
    notes: list[str] = field(default_factory=list)

    def to_json(self) -> dict[str, object]:
        def num(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        return {
            "name": self.name,
            "T": self.T,
            "spectral_radius": self.spectral_radius,
            "stable": self.stable,
            "poles": [[float(p.real), float(p.imag)] for p in self.poles],
            "margins": [
                {"actuator": m.actuator, "gain_margin": num(m.gain_margin),
                 "gain_margin_db": num(m.gain_margin_db), "phase_margin_deg": num(m.phase_margin),
                 "delay_margin_s": num(m.delay_margin), "crossover_rad_s": num(m.crossover)}
                for m in self.margins],
            "notes": list(self.notes),
        }


def hidden_poles(sys: ct.StateSpace, *, tol: float = 1e-8) -> NDArray[np.bool_]:
    """For each eigenvalue of ``sys.A`` (``np.linalg.eigvals`` order), True when no input
    reaches it or no output sees it (PBH test on the left / right eigenvectors, in coordinates
    balanced by ``scipy.linalg.matrix_balance`` and with unit-norm input columns and output rows,
    so that the states' units do not matter)."""
    from scipy.linalg import eig, matrix_balance

    A, B, C = np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C)
    if A.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    _, (scale, _perm) = matrix_balance(A, permute=False, separate=True)
    Ab = A * (1.0 / scale)[:, None] * scale[None, :]
    Bb = B / scale[:, None]
    Cb = C * scale[None, :]
    Bb = Bb / np.where(np.linalg.norm(Bb, axis=0) > 0, np.linalg.norm(Bb, axis=0), 1.0)
    Cb = Cb / np.where(np.linalg.norm(Cb, axis=1) > 0, np.linalg.norm(Cb, axis=1), 1.0)[:, None]
    lam, W, V = eig(Ab, left=True, right=True)
    ref = np.linalg.eigvals(A)
    order = [int(np.argmin(np.abs(lam - r))) for r in ref]
    out = np.zeros(ref.size, dtype=bool)
    for i, j in enumerate(order):
        w = W[:, j] / np.linalg.norm(W[:, j])
        v = V[:, j] / np.linalg.norm(V[:, j])
        out[i] = (np.linalg.norm(w.conj() @ Bb) < tol) or (np.linalg.norm(Cb @ v) < tol)
    return out


def _margins(M: ct.StateSpace, i: int) -> Margins:
    """Loop at actuator i of the return map M (u_in -> u_out), the others closed."""
    n = M.ninputs
    sel = np.eye(n)
    sel[i, i] = 0.0
    Mc = ct.feedback(M, ct.ss([], [], [], sel, M.dt), sign=1) if n > 1 else M
    Li = -Mc[i, i]
    T = float(M.dt)
    w = np.logspace(np.log10(1e-4 / T), np.log10(0.999 * math.pi / T), 800)
    frd = ct.frequency_response(Li, w)  # evaluated on the state space: no polynomial round-off
    gm, pm, _sm, _wpc, wgc, _wms = ct.stability_margins(
        ct.frd(frd.complex.ravel(), w, dt=T), returnall=True)
    gm, pm, wgc = np.atleast_1d(gm), np.atleast_1d(pm), np.atleast_1d(wgc)
    up = gm[np.isfinite(gm) & (gm > 1.0)]
    g = float(np.min(up)) if up.size else math.inf
    if pm.size:
        k = int(np.argmin(np.abs(pm)))
        p_m, w_c = float(pm[k]), float(wgc[k])
        dms = [math.radians(x % 360.0) / wc for x, wc in zip(pm, wgc) if wc > 0]
        dm = float(min(dms)) if dms else math.inf
    else:
        p_m, w_c, dm = math.inf, math.nan, math.inf
    gdb = 20 * math.log10(g) if math.isfinite(g) else math.inf
    return Margins(i, g, gdb, p_m, dm, w_c)


def open_loop(plant: ct.StateSpace, controllers: list[ct.StateSpace], n_u: int,
              outputs: list[str]) -> ct.StateSpace:
    """The loop cut at the actuator inputs: inputs ``u0 ..`` (the plant's commands), outputs the
    commands the controllers return (``c0 ..``) then ``outputs`` (plant or link signals).

    Signals connect by name (``ct.interconnect``): each controller's inputs are named after the
    signals it reads, its outputs ``c<i>`` for the commands it applies (others any other name).
    """
    return ct.interconnect(
        [plant, *controllers], inplist=[f"u{i}" for i in range(n_u)],
        outlist=[f"c{i}" for i in range(n_u)] + list(outputs),
        inputs=[f"u{i}" for i in range(n_u)],
        outputs=[f"c{i}" for i in range(n_u)] + list(outputs), check_unused=False)


def close_loop(name: str, O: ct.StateSpace, n_u: int, notes: list[str] | None = None,
               *, margins: bool = True) -> ModeResult:
    """Close the loop cut at the actuator inputs (``O`` of :func:`open_loop`): u = c + w. The
    closed loop's inputs are w (an additive actuator disturbance), its outputs those of ``O``."""
    T = float(O.dt)
    labels = list(O.output_labels)
    O = ct.ss(O.A, O.B, O.C, O.D, T, inputs=list(O.input_labels), outputs=labels)
    F = np.zeros((O.ninputs, O.noutputs))
    F[:n_u, :n_u] = np.eye(n_u)
    cl = ct.feedback(O, ct.ss([], [], [], F, T), sign=1)
    cl = ct.ss(cl.A, cl.B, cl.C, cl.D, T, inputs=[f"w{i}" for i in range(O.ninputs)],
               outputs=labels)
    poles_all = np.linalg.eigvals(np.asarray(cl.A))
    hidden = hidden_poles(cl)
    poles = poles_all[~hidden]
    notes = list(notes or [])
    if hidden.any():
        notes.append("modes outside the loop (no input reaches them or no sensor sees them), "
                     "left out of the spectral radius: z = " + ", ".join(
                         f"{z.real:.6g}{z.imag:+.3g}j" for z in poles_all[hidden]))
    rho = float(np.max(np.abs(poles))) if poles.size else 0.0
    M = O[:n_u, :n_u]
    found: list[Margins] = []
    for i in range(n_u if margins else 0):
        try:
            found.append(_margins(M, i))
        except (ValueError, np.linalg.LinAlgError):  # pragma: no cover - degenerate loops
            found.append(Margins(i, math.nan, math.nan, math.nan, math.nan, math.nan))
    return ModeResult(name, T, rho, poles, rho < 1.0 - STABILITY_TOL, found, cl, O, notes)
