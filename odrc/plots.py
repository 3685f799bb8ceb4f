"""Figures of a run: heading, states, rudder, wave disturbance and track (PNG, headless).

Matplotlib runs on its Agg backend, so no display is needed.  A long log is drawn from its
envelope (:func:`envelope`): per bin of rows, the rows where any plotted column has its
minimum or maximum, so every peak is drawn and memory stays bounded however long the run.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

import numpy as np

FIGURES = ("heading.png", "states.png", "rudder.png", "wave.png", "track.png")
#: The log columns the figures draw.
FIGURE_COLUMNS = ("t", "x", "y", "psi", "psi_ref", "v", "r", "psi_e", "psi_i", "rudder_cmd", "rudder", "wave_d")
#: Logs up to this many rows are drawn row by row; longer ones from their envelope.
FULL_DETAIL_ROWS = 20_000
#: Bins of the envelope: more than the figures' pixel columns (8 in at 110 dpi).
ENVELOPE_BINS = 1_000


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def envelope(chunks: Iterable[dict[str, np.ndarray]], rows: int, bins: int = ENVELOPE_BINS) -> dict[str, np.ndarray]:
    """The rows of a log (given in chunks) that a figure cannot do without.

    The rows are cut into ``bins`` consecutive bins; kept are, in order, the first and the
    last row and in each bin the rows of every column's minimum and maximum.  With
    ``rows <= FULL_DETAIL_ROWS`` every row is kept.

    Parameters
    ----------
    chunks : iterable of {column: array}
        Successive rows, e.g. :func:`odrc.recorder.iter_log_chunks`.
    rows : int
        Their total number (sizes the bins).
    """
    size = 1 if rows <= FULL_DETAIL_ROWS else -(-rows // bins)
    kept: dict[str, list[np.ndarray]] = {}
    carry: dict[str, np.ndarray] | None = None
    for chunk in chunks:
        if carry is not None:
            chunk = {c: np.concatenate([carry[c], a]) for c, a in chunk.items()}
        m = len(next(iter(chunk.values()))) if chunk else 0
        whole = m - m % size
        _keep_extremes({c: a[:whole] for c, a in chunk.items()}, size, kept)
        carry = {c: a[whole:] for c, a in chunk.items()}
    if carry is not None and len(next(iter(carry.values()), ())):
        _keep_extremes(carry, len(next(iter(carry.values()))), kept)
    return {c: np.concatenate(v) if v else np.empty(0) for c, v in kept.items()}


def _keep_extremes(block: dict[str, np.ndarray], size: int, kept: dict[str, list[np.ndarray]]) -> None:
    """Append to ``kept`` the rows of ``block`` (a whole number of bins of ``size``) to draw."""
    m = len(next(iter(block.values()))) if block else 0
    if m == 0:
        return
    if size == 1:
        mask = np.ones(m, bool)
    else:
        nb = m // size
        bins = np.arange(nb)
        mask2 = np.zeros((nb, size), bool)
        for a in block.values():
            b = a.reshape(nb, size)
            mask2[bins, np.argmin(b, axis=1)] = True       # a NaN counts as the extreme: it is drawn
            mask2[bins, np.argmax(b, axis=1)] = True
        mask2[0, 0] |= not kept          # the log's first row
        mask2[-1, -1] = True             # the block's last row (the log's last row is one of these)
        mask = mask2.ravel()
    for c, a in block.items():
        kept.setdefault(c, []).append(a[mask])


def figures_from_chunks(chunks: Iterable[dict[str, np.ndarray]], rows: int, out_dir: Path,
                        title: str = "") -> list[Path]:
    """:func:`run_figures` of a log given in chunks (see :func:`envelope`)."""
    return run_figures(envelope(chunks, rows), out_dir, title)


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
