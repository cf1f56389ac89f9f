"""The paper's Figures 4-8 and the C8 comparison as PNG, from the run records only.

Style of the paper's figures: success of shooting and collision rate in percent against
trials x 100, one curve each. Here each curve is the mean over seeds with its 95 % band, and
the schedule is marked as the paper's arrows are: short ticks at the top where a seed's keeper
speed rose (labelled with the mean speed level), long ones where its dimension rose. The
mean keeper speed (in % of vmax) is drawn thin and dashed; trials still under Learning from
Easy Missions (start difficulty < 1) are shaded.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from learning.reproduce.plan import BASELINES
from learning.reproduce.results import Run, by_variant, mean_band

FIGURES = {
    "fixed-k1": ("fig4_fixed_k1.png", "Figure 4: the keeper's state dimension n = 1"),
    "fixed-k2": ("fig5_fixed_k2.png", "Figure 5: n = 2"),
    "fixed-k3": ("fig6_fixed_k3.png", "Figure 6: n = 3"),
    "fixed-k4": ("fig7_fixed_k4.png", "Figure 7: n = 4 (the maximum dimension)"),
    "proposed": ("fig8_proposed.png", "Figure 8: the proposed schedule"),
}
C8_FIGURE = "c8_q_reset.png"
SPEED_FIGURE = "speed_evaluation.png"
SUCCESS_COLOR, COLLISION_COLOR, SPEED_COLOR = "tab:blue", "tab:red", "0.35"


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _x(runs: list[Run]) -> np.ndarray:
    n = min(len(r.bin_end) for r in runs)
    return runs[0].bin_end[:n] / 100.0


def _band(ax, x, curves, color, label) -> None:
    m, lo, hi = mean_band([100 * np.asarray(c) for c in curves])
    ax.fill_between(x, np.clip(lo, 0, 100), np.clip(hi, 0, 100), color=color, alpha=0.2,
                    linewidth=0)
    ax.plot(x, m, color=color, linewidth=1.4, label=label)


def _marks(ax, runs: list[Run]) -> None:
    """Per seed: short ticks at speed rises, long ones at dimension rises (paper's arrows)."""
    for r in runs:
        for c in r.changes:
            reason = str(c.get("reason", ""))
            if reason == "start":
                continue
            x = float(c["trial"]) / 100.0
            if reason.endswith("axis"):
                ax.annotate("", xy=(x, 88), xytext=(x, 104), annotation_clip=False,
                            arrowprops={"arrowstyle": "-|>", "color": "tab:green", "lw": 1.0})
            else:
                ax.annotate("", xy=(x, 96), xytext=(x, 104), annotation_clip=False,
                            arrowprops={"arrowstyle": "-|>", "color": "0.3", "lw": 0.8})


def _shade_lem(ax, x, runs: list[Run]) -> None:
    n = len(x)
    easy = np.mean([~r.full[:n] for r in runs], axis=0) > 0.5
    if easy.any():
        ax.fill_between(x, 0, 100, where=easy, color="0.9", linewidth=0, step="mid",
                        label="easy missions (starts easier than the target)")


def plot_variant(runs: list[Run], title: str, path: Path) -> Path:
    """One figure in the paper's style for one variant's runs (all seeds)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.0, 4.2), dpi=110)
    x = _x(runs)
    n = len(x)
    _shade_lem(ax, x, runs)
    _band(ax, x, [r.success[:n] for r in runs], SUCCESS_COLOR, "shoot")
    _band(ax, x, [r.collision[:n] for r in runs], COLLISION_COLOR, "collision")
    ax.plot(x, 100 * np.mean([r.speed[:n] for r in runs], axis=0), color=SPEED_COLOR,
            linestyle="--", linewidth=0.9, label="keeper speed (% vmax, mean)")
    dims = np.mean([r.dim[:n] for r in runs], axis=0)
    if np.ptp(dims) > 0:
        ax.plot(x, 25 * dims, color="tab:green", linestyle=":", linewidth=1.0,
                label="keeper dimension x 25 (mean)")
    _marks(ax, runs)
    ax.set_xlim(0, x[-1])
    ax.set_ylim(0, 100)
    ax.set_xlabel("trial (x 100)")
    ax.set_ylabel("percent (%)")
    ax.set_title(f"{title}  ({len(runs)} seeds, mean and 95 % band)", fontsize=9, pad=14)
    ax.legend(loc="upper left", fontsize=7, frameon=False)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_c8(groups: dict[str, list[Run]], path: Path) -> Path:
    """Success of the proposed schedule, the same with Q reset to 0, and fixed k = 4."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.0, 4.2), dpi=110)
    styles = {"proposed": ("tab:blue", "proposed (Q carried over)"),
              "proposed-reset": ("tab:orange", "proposed, Q reset to 0 at each new axis"),
              "fixed-k4": ("0.4", "fixed n = 4")}
    xmax = 0.0
    for v, (color, label) in styles.items():
        runs = groups.get(v)
        if not runs:
            continue
        x = _x(runs)
        xmax = max(xmax, float(x[-1]))
        _band(ax, x, [r.success[:len(x)] for r in runs], color, label)
        for r in runs:
            for c in r.changes:
                if str(c.get("reason", "")).endswith("axis"):
                    ax.axvline(float(c["trial"]) / 100, color=color, alpha=0.25, lw=0.8)
    ax.set_xlim(0, xmax or 1)
    ax.set_ylim(0, 100)
    ax.set_xlabel("trial (x 100)")
    ax.set_ylabel("success of shooting (%)")
    ax.set_title("Claim C8: carried-over action values vs Q reset to 0 (thin lines: axes "
                 "added)", fontsize=9)
    ax.legend(loc="upper left", fontsize=7, frameon=False)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_speed_evaluation(rows: list[dict], path: Path) -> Path:
    """Success and collision against keeper speed (greedy and with exploration), one line per
    learned variant and per baseline, from :func:`learning.reproduce.summary.evaluation_rows`."""
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), dpi=100, sharex=True, sharey=True)
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    cmap = plt.get_cmap("tab20")  # one colour per line: up to 14 policies and baselines
    for j, mode in enumerate(("greedy", "epsilon")):
        for i, key in enumerate(("success", "collision")):
            ax = axes[i, j]
            for k, pol in enumerate(policies):
                pts = sorted((r["keeper_speed"], r[key]) for r in rows
                             if r["policy"] == pol and r["mode"] == mode)
                if not pts:
                    continue
                x, y = zip(*pts)
                base = pol in BASELINES
                ax.plot(x, [100 * v for v in y], marker="o" if len(x) < 3 else ".",
                        ls=":" if base else "-", lw=2.2 if pol == "proposed" else 1.1,
                        color="k" if pol == "proposed" else cmap(k % 20), label=pol)
            ax.set_title(f"{key}, {'greedy' if mode == 'greedy' else 'with exploration'}",
                         fontsize=9)
            ax.set_ylim(0, 100)
            ax.grid(alpha=0.3)
            if i == 1:
                ax.set_xlabel("keeper speed (fraction of vmax)")
            if j == 0:
                ax.set_ylabel("percent of trials")
    axes[0, 1].legend(fontsize=7, loc="upper right", ncol=2)
    fig.suptitle("Final policies and baselines from the full starts (means over seeds); "
                 "direct = trained at that speed", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def make_figures(runs: list[Run], out, baselines: list[dict] | None = None) -> list[Path]:
    """Write every figure the runs allow into ``OUT/figures``; returns the paths."""
    from learning.reproduce.summary import evaluation_rows

    folder = Path(out) / "figures"
    folder.mkdir(parents=True, exist_ok=True)
    groups = by_variant(runs)
    paths = []
    rows = evaluation_rows(runs, baselines or [])
    if rows:
        paths.append(plot_speed_evaluation(rows, folder / SPEED_FIGURE))
    for v, (name, title) in FIGURES.items():
        if groups.get(v):
            paths.append(plot_variant(groups[v], title, folder / name))
    if groups.get("proposed") and groups.get("proposed-reset"):
        paths.append(plot_c8(groups, folder / C8_FIGURE))
    return paths
