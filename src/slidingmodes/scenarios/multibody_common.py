"""What the multibody (Panda) presets share: the channels every multibody trajectory carries."""

from __future__ import annotations


def multibody_channels(nv: int) -> dict[str, tuple[str, str]]:
    """Channels every multibody trajectory carries."""
    ch: dict[str, tuple[str, str]] = {"t": ("s", "time of the control sample")}
    for i in range(nv):
        ch[f"q_{i}"] = ("rad", f"joint position {i} (true)")
    for i in range(nv):
        ch[f"v_{i}"] = ("rad/s", f"joint velocity {i} (true)")
    for i in range(nv):
        ch[f"tau_{i}"] = ("N m", f"applied joint torque {i} (after the effort clip)")
    for i, ax in enumerate("xyz"):
        ch[f"p_ee_{i}"] = ("m", f"contact-frame (TCP) position, world {ax}")
        ch[f"F_e_{i}"] = ("N", f"force of the TCP on the environment, world {ax}")
    ch["rank_loss_posture"] = ("1", "directions the posture level lost (structural: 7 - free)")
    ch["saturated"] = ("1", "1 when a joint torque was clipped at its effort limit")
    ch["fault"] = ("1", "0 ok; 1 non-finite measurement; 2 non-finite command (command held)")
    return ch
