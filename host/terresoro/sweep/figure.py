"""DIR/sweep.png: the settings side by side, one row of panels per world."""
from __future__ import annotations

from pathlib import Path


def plot(rows: list[dict], path: Path, title: str = "") -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    worlds = list(dict.fromkeys(r["world"] for r in rows))
    fig, axes = plt.subplots(len(worlds), 3, figsize=(13, 3.2 * len(worlds)), squeeze=False)
    for ax_row, world in zip(axes, worlds):
        rs = [r for r in rows if r["world"] == world]
        labels = [r["setting"].replace(" ", "\n") for r in rs]
        x = list(range(1, len(rs) + 1))
        ok, ttg, rep = ax_row
        ok.bar(x, [100 * r["success"] for r in rs], color="tab:green")
        for xi, r in zip(x, rs):
            ok.text(xi, 2, f"{r['reached']}/{r['runs']}\n{r['collision_runs']} coll.",
                    ha="center", va="bottom", fontsize=7)
        ok.set_ylim(0, 105)
        ok.set_ylabel(f"{world}\nsuccess %")
        ttg.boxplot([r["times_s"] or [float("nan")] for r in rs], positions=x)
        ttg.set_ylabel("time to goal, s (reached)")
        rep.boxplot([r["replans"] or [float("nan")] for r in rs], positions=x)
        rep.set_ylabel("replans")
        for ax in ax_row:
            ax.set_xticks(x)
            ax.set_xticklabels(labels, fontsize=7)
            ax.grid(axis="y", alpha=0.3)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
