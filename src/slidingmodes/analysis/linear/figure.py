"""The figure of ``slidingmodes analyze``: closed-loop poles in the unit circle per mode, and the
frequency responses of each mode's closed loop (``ct.frequency_response``): disturbance
rejection (actuator-input disturbance -> true position) and tracking as seen by the sensor
(the complementary sensitivity: actuator disturbance -> command, |T| = |L / (1 + L)| of the loop
at the actuator). For a bilateral mode, the impedance the operator feels,
Z(jw) = 1 / G(jw) - (C_h + B_h jw) with G the closed-loop map from a force at the master to
x_m, against (beta / alpha) times the environment's k_e (ideal transparency: F_h = beta F_e and
x_m = alpha x_s give F_h / x_m = (beta / alpha) F_e / x_s).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import control as ct
import numpy as np

from ...core.types import FloatArray
from .loop import ModeResult


def _freqs(T: float) -> FloatArray:
    return np.logspace(np.log10(0.1), np.log10(0.999 * math.pi / T), 400)


def _resp(sys: ct.StateSpace, out: int, inp: int, w: FloatArray) -> FloatArray:
    fr = ct.frequency_response(sys[out, inp], w)
    return np.asarray(fr.complex).ravel()


def draw(title: str, modes: Sequence[ModeResult], path: Path, *,
         impedance: dict[str, float] | None = None) -> Path:
    """Write the figure of ``modes`` to ``path`` (PNG); ``impedance``: ``{"C_h", "B_h", "alpha",
    "beta", "k_e"}`` for a bilateral scenario (the transparency panel)."""
    from ..figures import pyplot, save

    plt = pyplot()
    n_cols = 3 if impedance else 2
    fig, axes = plt.subplots(1, n_cols, figsize=(5 * n_cols, 4.5))
    ax0, ax1 = axes[0], axes[1]
    th = np.linspace(0, 2 * math.pi, 400)
    ax0.plot(np.cos(th), np.sin(th), "k-", lw=0.8)
    for m in modes:
        ax0.plot(m.poles.real, m.poles.imag, "x", label=f"{m.name} (rho {m.spectral_radius:.4f})")
        n_u = len(m.margins)
        cl = m.closed_loop
        names = list(cl.output_labels)
        w = _freqs(m.T)
        pos = [i for i, nm in enumerate(names) if nm.startswith("true:x")]
        if pos:
            ax1.loglog(w, np.abs(_resp(cl, pos[0], 0, w)), label=f"{m.name}: d -> {names[pos[0]][5:]}")
        ax1.loglog(w, np.abs(_resp(cl, 0, 0, w)), "--", label=f"{m.name}: |T| at u0")
        if impedance and "true:x_m" in names and n_u >= 1:
            G = _resp(cl, names.index("true:x_m"), 0, w)
            Z = 1.0 / G - (impedance["C_h"] + 1j * w * impedance["B_h"])
            axes[2].loglog(w, np.abs(Z), label=f"{m.name}: felt |Z|")
    if impedance:
        ke = impedance["beta"] / impedance["alpha"] * impedance["k_e"]
        axes[2].axhline(ke, color="k", ls=":", lw=1, label="(beta/alpha) k_e")
        axes[2].set_xlabel("frequency [rad/s]")
        axes[2].set_ylabel("|Z| [N/m]")
        axes[2].set_title("impedance felt by the operator")
        axes[2].legend(fontsize=7)
    ax0.set_aspect("equal")
    ax0.set_title(f"{title}: closed-loop poles")
    ax0.legend(fontsize=7, loc="lower left")
    ax1.set_xlabel("frequency [rad/s]")
    ax1.set_title("disturbance rejection (d -> x) and |T| at the actuator")
    ax1.legend(fontsize=7)
    fig.tight_layout()
    return save(fig, path)
