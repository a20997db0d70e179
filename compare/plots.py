"""Figures: bias vs time per axis for one comparison (:func:`plot_comparison`).

Uses matplotlib's object API (``Figure`` + Agg canvas): no pyplot global state, safe in worker processes.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from compare.metrics import DEG
from imu.atomic import atomic_write
from imu.columns import AXES, BIAS, END_NS, SIGMA, START_NS, T_NS

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from compare.comparison import Comparison

#: Colours of the constraint-activity marks (kind -> colour).
CONSTRAINT_COLORS = {
    "pseudo_position": "tab:blue", "gravity": "tab:green", "mag": "tab:purple", "zero_rate": "tab:orange",
    "gap": "tab:red", "clipped": "tab:brown",
}


def new_figure(width: float, height: float) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def save_png(fig: Figure, path: str | Path, overwrite: bool = False) -> Path:
    """Save ``fig`` as PNG atomically (refuses to overwrite unless asked)."""
    return atomic_write(Path(path), lambda p: fig.savefig(p, format="png"), overwrite)


def comparison_figure(cmp: Comparison) -> Figure:
    """Three panels (x, y, z; deg/s vs seconds since log start): every estimate, the reference with its
    2-sigma band, truth (dashed), and bars at the bottom of each panel where each constraint kind was active."""
    fig = new_figure(11, 8.5)
    axs = fig.subplots(3, 1, sharex=True)
    t0 = cmp.t0_ns
    ref = cmp.reference
    kinds: list[str] = []
    if ref is not None and len(ref.constraints):
        kinds = [k for k in CONSTRAINT_COLORS if k in set(ref.constraints["kind"])]
        kinds += sorted(set(ref.constraints["kind"]) - set(kinds))
    for j, ax in enumerate(axs):
        lo, hi = np.inf, -np.inf
        if ref is not None:
            t = (ref.table[T_NS].to_numpy() - t0) * 1e-9
            b = ref.table[BIAS[j]].to_numpy() / DEG
            ax.plot(t, b, color="black", lw=1.6, label="reference (smoother)")
            if SIGMA[j] in ref.table.columns:
                s = ref.table[SIGMA[j]].to_numpy() / DEG
                ax.fill_between(t, b - 2 * s, b + 2 * s, color="0.6", alpha=0.45, lw=0, label="reference ±2σ")
            lo, hi = min(lo, np.nanmin(b)), max(hi, np.nanmax(b))
        if cmp.truth is not None:
            t = (cmp.truth[T_NS].to_numpy() - t0) * 1e-9
            b = cmp.truth[BIAS[j]].to_numpy() / DEG
            ax.plot(t, b, color="black", lw=1.0, ls="--", label="truth")
            lo, hi = min(lo, np.nanmin(b)), max(hi, np.nanmax(b))
        lines = []
        for e in cmp.estimates:
            if e.table is None:
                continue
            t = (e.table[T_NS].to_numpy() - t0) * 1e-9
            v = e.table[BIAS[j]].to_numpy() / DEG
            lines.append((e.name, v, ax.plot(t, v, lw=1.0, label=e.name)[0]))
        if np.isfinite(lo):  # keep the reference readable: estimates far off are clipped by the axis
            pad = max(0.5, 0.3 * (hi - lo))
            ax.set_ylim(lo - pad, hi + pad)
            for name, v, line in lines:
                if j == 0 and (np.all(v < lo - pad) or np.all(v > hi + pad)):
                    line.set_label(f"{name} (off scale on x)")
        ax.set_ylabel(f"bias {AXES[j]} (deg/s)")
        ax.grid(True, alpha=0.3)
        if kinds and ref is not None:
            y0, y1 = ax.get_ylim()
            h = (y1 - y0) * 0.035
            for i, k in enumerate(kinds):
                c = ref.constraints[ref.constraints["kind"] == k]
                spans = [((a - t0) * 1e-9, (b_ - a) * 1e-9) for a, b_ in zip(c[START_NS], c[END_NS])]
                ax.broken_barh(spans, (y0 + i * h, h * 0.9), color=CONSTRAINT_COLORS.get(k, "0.3"),
                               alpha=0.8, label=f"{k} active" if j == 0 else None)
            ax.set_ylim(y0, y1)
    axs[0].legend(loc="upper right", fontsize=7, ncol=3)
    axs[-1].set_xlabel("time since log start (s)")
    axs[0].set_title(f"gyro bias: {cmp.log}")
    fig.subplots_adjust(left=0.08, right=0.98, top=0.95, bottom=0.07, hspace=0.1)
    return fig


def plot_comparison(cmp: Comparison, path: str | Path, overwrite: bool = False) -> Path:
    """Write :func:`comparison_figure` as PNG to ``path`` (atomic)."""
    return save_png(comparison_figure(cmp), path, overwrite)
