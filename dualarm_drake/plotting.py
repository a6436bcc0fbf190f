"""Pure functions Logs -> matplotlib figures (Agg backend, files only, no viewer)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

AXES = ("x", "y", "z")


def wrist_forces(arrays: dict[str, np.ndarray], title: str = "") -> Figure:
    """Sensed forces F_A, F_B (on the object, world frame) and their sum vs the weight."""
    t = arrays["t"]
    fig, axs = plt.subplots(1, 3, figsize=(11, 3.2), sharex=True)
    for k, name in enumerate(("F_A", "F_B")):
        for i, ax_name in enumerate(AXES):
            axs[k].plot(t, arrays[name][:, i], label=f"f_{ax_name}")
        axs[k].set_title(f"{name}: force of end-effector {name[-1]} on the object")
        axs[k].set_ylabel("force [N]")
    total = arrays["F_A"][:, :3] + arrays["F_B"][:, :3]
    for i, ax_name in enumerate(AXES):
        axs[2].plot(t, total[:, i], label=f"sum f_{ax_name}")
    axs[2].set_title("F_A + F_B")
    axs[2].set_ylabel("force [N]")
    for ax in axs:
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def save(fig: Figure, path) -> None:
    """Save a figure as PNG (120 dpi) and close it."""
    fig.savefig(path, dpi=120)
    plt.close(fig)
