"""The gait pipeline's report figure: each gait's mean motion and spread ellipse per cycle.

One panel per gait (R, T1..T4): the mean per-cycle displacement (dx, dy) as an arrow from the
origin and its 2-sigma position ellipse from the per-cycle covariance, for the pipeline's gait
(solid) and the reference gait of the same name (dashed), both for the same robot. The title
gives speed per second and the heading change per cycle. matplotlib is imported lazily.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from terresoro.gaitlib import GaitLibrary


def _ellipse(mean_xy, cov_xy, k: float = 2.0, n: int = 90) -> np.ndarray:
    w, v = np.linalg.eigh(np.asarray(cov_xy, dtype=float))
    t = np.linspace(0, 2 * math.pi, n)
    circle = np.stack([np.cos(t), np.sin(t)])
    return (v @ (k * np.sqrt(np.clip(w, 0, None))[:, None] * circle)).T + np.asarray(mean_xy)


def gait_report_figure(path: str | Path, library: GaitLibrary, reference: GaitLibrary, title: str = "") -> Path:
    """Write the figure (PNG) comparing ``library``'s gaits with ``reference``'s of the same name."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    names = library.names()
    fig, axes = plt.subplots(1, len(names), figsize=(3.2 * len(names), 3.6))
    axes = np.atleast_1d(axes)
    for ax, name in zip(axes, names):
        for lib, style, label in ((library, "-", "pipeline"), (reference, "--", "reference")):
            if name not in lib.names():
                continue
            g = lib[name]
            color = "tab:blue" if label == "pipeline" else "tab:gray"
            ax.annotate("", xy=(g.dx_cm, g.dy_cm), xytext=(0, 0),
                        arrowprops=dict(arrowstyle="->", color=color, lw=2, ls=style))
            if g.covariance is not None:
                e = _ellipse((g.dx_cm, g.dy_cm), np.asarray(g.covariance)[:2, :2])
                ax.plot(e[:, 0], e[:, 1], style, color=color, lw=1)
            rate = (f"{g.dtheta_deg / g.period_s:+.1f} deg/s" if g.kind == "rotation"
                    else f"{math.hypot(g.dx_cm, g.dy_cm) / g.period_s:.2f} cm/s")
            ax.plot([], [], style, color=color, label=f"{label} {list(g.states)}: {rate}, "
                                                      f"{g.dtheta_deg:+.1f} deg/cycle")
        ax.axhline(0, color="0.85", lw=0.5)
        ax.axvline(0, color="0.85", lw=0.5)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(name)
        ax.set_xlabel("dx per cycle (cm)")
        ax.legend(fontsize=6, loc="best")
    axes[0].set_ylabel("dy per cycle (cm)")
    fig.suptitle(title or "mean motion and 2-sigma spread per cycle (body frame at the cycle's start)", fontsize=9)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
