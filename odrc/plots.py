"""Figures of a run: heading, states, rudder, wave disturbance and track (PNG, headless).

Matplotlib runs on its Agg backend, so no display is needed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

FIGURES = ("heading.png", "states.png", "rudder.png", "wave.png", "track.png")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def run_figures(log: dict[str, np.ndarray], out_dir: Path, title: str = "") -> list[Path]:
    """Write the five figures of :data:`FIGURES` into ``out_dir`` and return their paths.

    Angles are shown in degrees (the user's edge); the log stays in radians.
    """
    plt = _pyplot()
    out_dir = Path(out_dir)
    t = np.asarray(log["t"], float)
    deg = np.degrees
    paths = []

    def save(fig, name):
        fig.suptitle(f"{title}: {name[:-4]}" if title else name[:-4])
        fig.tight_layout()
        path = out_dir / name
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)

    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(t, deg(log["psi"]), label="heading psi")
    ax.plot(t, deg(log["psi_ref"]), "--", label="reference psi_ref")
    ax.set(xlabel="t (s)", ylabel="deg")
    ax.legend(loc="best")
    ax.grid(alpha=0.3)
    save(fig, "heading.png")

    fig, axes = plt.subplots(4, 1, figsize=(8, 7), sharex=True)
    for ax, (key, label, scale) in zip(axes, [("v", "sway v (m/s)", 1.0), ("r", "yaw rate r (deg/s)", 180 / np.pi),
                                              ("psi_e", "psi_e (deg)", 180 / np.pi),
                                              ("psi_i", "psi_I (deg s)", 180 / np.pi)]):
        ax.plot(t, np.asarray(log[key], float) * scale)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t (s)")
    save(fig, "states.png")

    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(t, deg(log["rudder_cmd"]), label="command")
    ax.plot(t, deg(log["rudder"]), label="actual (joint)")
    ax.set(xlabel="t (s)", ylabel="rudder (deg)")
    ax.legend(loc="best")
    ax.grid(alpha=0.3)
    save(fig, "rudder.png")

    fig, ax = plt.subplots(figsize=(8, 3.0))
    ax.plot(t, log["wave_d"])
    ax.set(xlabel="t (s)", ylabel="wave disturbance d")
    ax.grid(alpha=0.3)
    save(fig, "wave.png")

    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    ax.plot(np.asarray(log["y"], float), np.asarray(log["x"], float))
    ax.plot(log["y"][0], log["x"][0], "go", label="start")
    ax.plot(log["y"][-1], log["x"][-1], "rs", label="end")
    ax.set(xlabel="east y (m)", ylabel="north x (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="best")
    ax.grid(alpha=0.3)
    save(fig, "track.png")
    return paths
