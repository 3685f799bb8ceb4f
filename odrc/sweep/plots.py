"""Figures of a sweep: heat maps over (H1/3, wave direction) and a paired controller difference.

Only rows with status ``completed`` count.  Each cell averages over everything else in the
grid (seeds, current speeds and directions).  Angles are shown in degrees (the CSV holds
radians).  Cells without a completed run are grey.

The difference A - B (e.g. ODRC - LQR) is *paired*: both controllers saw the same sea, the
same current and the same seed, so the per-pair difference removes the sea's own spread.
Its mean is shown per cell (a dot marks cells where |mean| < 2 standard errors, i.e. not
resolved by the seeds); the right-hand panel shows, against H1/3, the mean over directions
and seeds with a band of +-1 standard deviation *across seeds* (each seed's difference
averaged over the directions first) and one thin line per seed.
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path
from typing import Any, Sequence

import numpy as np

#: (column, label, scale to the shown unit)
HEAT_METRICS: tuple[tuple[str, str, float], ...] = (
    ("rms_psi_e", "rms heading error (deg)", 180 / math.pi),
    ("rms_rudder", "rms rudder (deg)", 180 / math.pi),
)


WAVE_DIR_LABEL = "wave dir. rel. to heading (deg)"
#: The direction convention, printed under every figure.
CONVENTION = ("wave direction relative to the heading: 0 = following sea, 90 = waves travelling to starboard, "
              "180 = head sea; cells average over seeds and currents")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def completed(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    return [r for r in rows if r.get("status") == "completed"]


def axes_of(rows: Sequence[dict[str, Any]], order: Sequence[str] = ()) -> tuple[list[float], list[float], list[str]]:
    """Sorted H1/3 values, wave directions and controllers: those named in ``order`` first, in
    that order (a sweep's ``--controllers``), then the rest in order of appearance (rows are
    written as runs finish, so that order alone varies from run to run)."""
    hs = sorted({r["hs_m"] for r in rows})
    wd = sorted({r["wave_dir_deg"] for r in rows})
    seen = list(dict.fromkeys(r["controller"] for r in rows))
    ctrls = [c for c in dict.fromkeys(order) if c in seen] + [c for c in seen if c not in order]
    return hs, wd, ctrls


def cell_means(rows, metric: str, controller: str, hs: list[float], wd: list[float]) -> np.ndarray:
    """Mean of ``metric`` per (H1/3, direction) cell for one controller; NaN where no run."""
    acc = defaultdict(list)
    for r in rows:
        if r["controller"] == controller and r.get(metric) is not None:
            acc[(r["hs_m"], r["wave_dir_deg"])].append(r[metric])
    out = np.full((len(hs), len(wd)), np.nan)
    for (h, w), vals in acc.items():
        out[hs.index(h), wd.index(w)] = float(np.mean(vals))
    return out


def paired_differences(rows, metric: str, a: str, b: str) -> dict[tuple, float]:
    """``metric(a) - metric(b)`` per point (H1/3, wave dir, current, current dir, seed)."""
    by = {}
    for r in rows:
        if r["controller"] in (a, b) and r.get(metric) is not None:
            key = (r["hs_m"], r["wave_dir_deg"], r["current_m_s"], r["current_dir_deg"], r["seed"])
            by[(r["controller"], key)] = r[metric]
    return {k: by[(a, k)] - by[(b, k)] for (c, k) in by if c == a and (b, k) in by}


def difference_stats(diffs: dict[tuple, float], hs: list[float], wd: list[float]):
    """Per cell: mean, standard error and count of the paired differences."""
    acc = defaultdict(list)
    for (h, w, *_), d in diffs.items():
        acc[(h, w)].append(d)
    mean = np.full((len(hs), len(wd)), np.nan)
    sem = np.full_like(mean, np.nan)
    n = np.zeros_like(mean)
    for (h, w), vals in acc.items():
        i, j = hs.index(h), wd.index(w)
        mean[i, j] = np.mean(vals)
        n[i, j] = len(vals)
        sem[i, j] = np.std(vals, ddof=1) / math.sqrt(len(vals)) if len(vals) > 1 else np.nan
    return mean, sem, n


def per_seed_by_hs(diffs: dict[tuple, float], hs: list[float]) -> tuple[list[int], np.ndarray]:
    """Each seed's difference averaged over directions and currents, per H1/3: (seeds, [seed, hs])."""
    seeds = sorted({k[4] for k in diffs})
    acc = defaultdict(list)
    for (h, _w, _c, _cd, s), d in diffs.items():
        acc[(s, h)].append(d)
    out = np.full((len(seeds), len(hs)), np.nan)
    for (s, h), vals in acc.items():
        out[seeds.index(s), hs.index(h)] = np.mean(vals)
    return seeds, out


def _heat(ax, plt, data, hs, wd, cmap, vmin, vmax, annotate, fmt=None):
    cm = plt.get_cmap(cmap).with_extremes(bad="0.8")
    im = ax.imshow(np.ma.masked_invalid(data), origin="lower", aspect="auto", cmap=cm, vmin=vmin, vmax=vmax,
                   interpolation="nearest")
    ax.set_xticks(range(len(wd)), [f"{w:g}" for w in wd], fontsize=7, rotation=90 if len(wd) > 8 else 0)
    ax.set_yticks(range(len(hs)), [f"{h:g}" for h in hs], fontsize=7)
    ax.set_xlabel(WAVE_DIR_LABEL, fontsize=8)
    ax.set_ylabel("H1/3 (m)", fontsize=8)
    if annotate and data.size <= 160:
        fmt = fmt or ("{:.0f}" if data.shape[1] > 8 else "{:.1f}")
        for i in range(data.shape[0]):
            for j in range(data.shape[1]):
                if np.isfinite(data[i, j]):
                    ax.text(j, i, fmt.format(data[i, j]), ha="center", va="center", fontsize=6)
    return im


def heatmaps(rows: Sequence[dict[str, Any]], path: str | Path, title: str = "",
             controllers: Sequence[str] = ()) -> Path:
    """Heat maps of :data:`HEAT_METRICS` (rows of panels) per controller (columns, in the order
    of :func:`axes_of`)."""
    plt = _pyplot()
    rows = completed(rows)
    hs, wd, ctrls = axes_of(rows, controllers)
    fig, axes = plt.subplots(len(HEAT_METRICS), len(ctrls), figsize=(4.0 * len(ctrls) + 1.2, 3.4 * len(HEAT_METRICS)),
                             squeeze=False, layout="constrained")
    for i, (metric, label, scale) in enumerate(HEAT_METRICS):
        data = [cell_means(rows, metric, c, hs, wd) * scale for c in ctrls]
        finite = np.concatenate([d[np.isfinite(d)] for d in data]) if data else np.zeros(0)
        vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        for j, c in enumerate(ctrls):
            im = _heat(axes[i, j], plt, data[j], hs, wd, "viridis", vmin, vmax, True)
            axes[i, j].set_title(f"{c}: {label}", fontsize=9)
        fig.colorbar(im, ax=list(axes[i, :]), shrink=0.9, label=label)
    fig.suptitle(f"{title}\n{CONVENTION}" if title else CONVENTION, fontsize=9)
    path = Path(path)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def difference_plot(rows: Sequence[dict[str, Any]], a: str, b: str, path: str | Path, title: str = "") -> Path:
    """The paired difference ``a - b`` of :data:`HEAT_METRICS`: heat map and spread across seeds."""
    plt = _pyplot()
    rows = completed(rows)
    hs, wd, _ = axes_of(rows)
    fig, axes = plt.subplots(len(HEAT_METRICS), 2, figsize=(11, 3.6 * len(HEAT_METRICS)), squeeze=False,
                             gridspec_kw={"width_ratios": [1.3, 1]}, layout="constrained")
    for i, (metric, label, scale) in enumerate(HEAT_METRICS):
        diffs = {k: v * scale for k, v in paired_differences(rows, metric, a, b).items()}
        mean, sem, n = difference_stats(diffs, hs, wd)
        lim = float(np.nanmax(np.abs(mean))) if np.isfinite(mean).any() else 1.0
        ax = axes[i, 0]
        im = _heat(ax, plt, mean, hs, wd, "RdBu_r", -lim, lim, True, "{:.1f}")
        weak = np.isfinite(mean) & ~(np.abs(mean) >= 2 * np.nan_to_num(sem, nan=np.inf))
        yy, xx = np.nonzero(weak)
        ax.plot(xx, yy + 0.32, "k.", ms=2.5)
        ax.set_title(f"{a} - {b}: {label}\n(mean of paired runs; dot: |mean| < 2 s.e.)", fontsize=9)
        fig.colorbar(im, ax=ax, shrink=0.9)
        ax = axes[i, 1]
        seeds, per_seed = per_seed_by_hs(diffs, hs)
        for s in range(len(seeds)):
            ax.plot(hs, per_seed[s], color="0.7", lw=0.7)
        m = np.nanmean(per_seed, axis=0)
        sd = np.nanstd(per_seed, axis=0, ddof=1) if len(seeds) > 1 else np.zeros_like(m)
        ax.fill_between(hs, m - sd, m + sd, color="C0", alpha=0.25, label="+-1 s.d. across seeds")
        ax.plot(hs, m, "C0o-", ms=3, label=f"mean over directions and {len(seeds)} seeds")
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_xlabel("H1/3 (m)", fontsize=8)
        ax.set_ylabel(f"{a} - {b} (deg)", fontsize=8)
        ax.set_title(f"{a} - {b}: {label} vs H1/3", fontsize=9)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.suptitle(f"{title}\n{CONVENTION}" if title else CONVENTION, fontsize=9)
    path = Path(path)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def summary_by_hs(rows: Sequence[dict[str, Any]], a: str | None = None, b: str | None = None,
                  controllers: Sequence[str] = ()) -> str:
    """A text table per H1/3: mean rms heading error and rudder per controller (deg; columns in
    the order of :func:`axes_of`), and the paired difference a - b with its spread across seeds."""
    rows = completed(rows)
    hs, _, ctrls = axes_of(rows, controllers)
    deg = 180 / math.pi
    head = f"{'H1/3 m':>6}" + "".join(f" {c + ' e/rud':>16}" for c in ctrls)
    pair = a in ctrls and b in ctrls and a != b
    if pair:
        head += f"  {a}-{b} e (mean +- sd seeds)  {a}-{b} rud"
    lines = ["rms heading error / rms rudder (deg), mean over directions, currents and seeds", head]
    diffs_e = paired_differences(rows, "rms_psi_e", a, b) if pair else {}
    diffs_r = paired_differences(rows, "rms_rudder", a, b) if pair else {}
    _, pe = per_seed_by_hs(diffs_e, hs) if pair else (None, None)
    _, pr = per_seed_by_hs(diffs_r, hs) if pair else (None, None)
    for k, h in enumerate(hs):
        line = f"{h:>6g}"
        for c in ctrls:
            e = [r["rms_psi_e"] for r in rows if r["controller"] == c and r["hs_m"] == h and r["rms_psi_e"] is not None]
            u = [r["rms_rudder"] for r in rows if r["controller"] == c and r["hs_m"] == h and r["rms_rudder"] is not None]
            line += f" {np.mean(e) * deg:7.2f}/{np.mean(u) * deg:<8.2f}" if e else f" {'-':>16}"
        if pair and pe.size:
            ke, kr = pe[:, k] * deg, pr[:, k] * deg
            sd = np.nanstd(ke, ddof=1) if ke.size > 1 else 0.0
            line += f"  {np.nanmean(ke):+8.2f} +- {sd:5.2f}             {np.nanmean(kr):+7.2f}"
        lines.append(line)
    return "\n".join(lines)


def sweep_figures(rows: Sequence[dict[str, Any]], out_dir: str | Path, stem: str = "sweep",
                  pair: tuple[str, str] | None = ("odrc", "lqr"), title: str = "",
                  controllers: Sequence[str] = ()) -> list[Path]:
    """Write the heat maps (controllers in the order of :func:`axes_of`) and, when both
    controllers of ``pair`` are in the rows, the difference."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = completed(rows)
    if not rows:
        return []
    paths = [heatmaps(rows, out_dir / f"{stem}_heatmaps.png", title, controllers)]
    ctrls = {r["controller"] for r in rows}
    if pair and pair[0] in ctrls and pair[1] in ctrls:
        paths.append(difference_plot(rows, pair[0], pair[1], out_dir / f"{stem}_{pair[0]}-minus-{pair[1]}.png", title))
    return paths
