"""Figures of a sweep: histograms of the metrics, and metrics against each varied parameter.

They only read a sweep's table (one row per run, as `quadctl.experiments.sweep.collect` returns);
they never simulate. Histograms use the completed runs; scatter plots show every run that has a
value, completed runs in blue and diverged ones in red, so a failure region in parameter space
shows up as a cluster of red points.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from quadctl.plotting import style

KEY_METRICS = (
    ("final_position_error_m", "final position error [m]"),
    ("final_z_m", "final z [m]"),
    ("min_z_m", "min z [m]"),
    ("rms_error_x_m", "rms error x [m]"),
    ("rms_error_y_m", "rms error y [m]"),
    ("rms_error_z_m", "rms error z [m]"),
    ("max_position_error_m", "max position error [m]"),
    ("max_tilt_deg_after_5s", "max tilt after 5 s [deg]"),
    ("u1_rms_minus_g", "rms(u1 - g) [m/s²]"),
)
"""Metrics shown in the sweep figures, with their axis labels (those in the table)."""


def _metrics(table) -> list[tuple[str, str]]:
    return [(k, label) for k, label in KEY_METRICS if k in table.columns]


def _grid(n: int) -> tuple[int, int]:
    cols = min(3, max(n, 1))
    return math.ceil(max(n, 1) / cols), cols


# Margins of a grid of panels in inches: left (tick labels and the y label), right, bottom
# (tick labels and the x label), top (the title), and the gaps between panels.
GRID_MARGINS_IN = {"left": 0.72, "right": 0.18, "bottom": 0.55, "top": 0.42,
                   "wgap": 0.95, "hgap": 0.62}


def _fixed_grid(fig, rows: int, cols: int) -> None:
    """Place the panels of a rows x cols grid with fixed margins (`GRID_MARGINS_IN`) instead
    of a layout engine: constrained layout measured every tick label of the nine panels of
    `histograms` and took 0.6 s of its 0.85 s on each sweep (the sweep's figure is drawn after
    the runs, on the command's path to its end)."""
    w, h = fig.get_size_inches()
    m = GRID_MARGINS_IN
    ax_w = (w - m["left"] - m["right"] - (cols - 1) * m["wgap"]) / cols
    ax_h = (h - m["bottom"] - m["top"] - (rows - 1) * m["hgap"]) / rows
    fig.subplots_adjust(left=m["left"] / w, right=1 - m["right"] / w, bottom=m["bottom"] / h,
                        top=1 - m["top"] / h, wspace=m["wgap"] / ax_w, hspace=m["hgap"] / ax_h)


def histograms(table, *, bins: int = 30) -> Figure:
    """One histogram per key metric over the completed runs."""
    from matplotlib.ticker import MaxNLocator

    mets = _metrics(table)
    done = table[table["status"] == "completed"]
    rows, cols = _grid(len(mets))
    with style.context():
        fig = Figure(figsize=(3.6 * cols, 2.7 * rows))
        _fixed_grid(fig, rows, cols)
        for n, (key, label) in enumerate(mets):
            ax = fig.add_subplot(rows, cols, n + 1)
            v = done[key].to_numpy(dtype=float)
            v = v[np.isfinite(v)]
            if len(v):
                # One filled outline, not a patch per bar: the same pixels, 5x faster to make.
                ax.hist(v, bins=bins, color="tab:blue", alpha=0.85, histtype="stepfilled")
                ax.axvline(float(np.median(v)), color="black", linestyle=":", linewidth=1.2)
            ax.xaxis.set_major_locator(MaxNLocator(nbins=5))   # labels that do not touch
            ax.set_xlabel(label)
            ax.set_ylabel("runs")
        n_done, n_all = len(done), len(table)
        fig.suptitle(f"{n_done} of {n_all} runs completed (median dotted)")
    return fig


def scatter(table, key: str) -> Figure:
    """Each key metric against the varied parameter `key`, completed and diverged runs."""
    mets = _metrics(table)
    rows, cols = _grid(len(mets))
    xs, ticks = _numeric(table[key])
    ok = (table["status"] == "completed").to_numpy()
    bad = (table["status"] == "diverged").to_numpy()
    with style.context():
        fig = Figure(figsize=(3.6 * cols, 2.7 * rows), layout="constrained")
        for n, (m, label) in enumerate(mets):
            ax = fig.add_subplot(rows, cols, n + 1)
            y = table[m].to_numpy(dtype=float)
            ax.scatter(xs[ok], y[ok], s=7, color="tab:blue", alpha=0.7, label="completed")
            if bad.any():
                ax.scatter(xs[bad], y[bad], s=9, color="tab:red", marker="x", alpha=0.8,
                           label="diverged")
            if ticks is not None:
                ax.set_xticks(range(len(ticks)), ticks, rotation=30)
            ax.set_xlabel(key)
            ax.set_ylabel(label)
            if n == 0:
                ax.legend(loc="best")
        fig.suptitle(f"metrics against {key}")
    return fig


def _numeric(col):
    """x positions of a parameter column: its values if numeric, else category indices."""
    try:
        x = col.to_numpy(dtype=float)
        return x, None
    except (TypeError, ValueError):
        cats = sorted(set(map(str, col)))
        return np.array([cats.index(str(v)) for v in col], dtype=float), cats


def sweep_figures(table, keys, directory) -> list[Path]:
    """Write histograms.png and scatter-<key>.png for every varied key; returns the paths.
    With several figures they are drawn side by side, one process per core
    (`quadctl.plotting.render.batch`)."""
    from quadctl.plotting import render
    from quadctl.plotting.figures import _queue

    d = Path(directory)
    with render.batch():
        out = _queue(lambda: histograms(table), d / "histograms", ("png",))
        for key in keys:
            safe = re.sub(r"[^A-Za-z0-9_.-]", "_", key)
            out += _queue(lambda key=key: scatter(table, key), d / f"scatter-{safe}", ("png",))
    return out
