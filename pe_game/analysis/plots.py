"""PNG plots for reports (matplotlib, Agg backend, imported lazily)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    from pe_game.atomic import save_figure_atomic

    path = Path(path)
    save_figure_atomic(fig, path, dpi=110, bbox_inches="tight", metadata={"Software": None})
    _plt().close(fig)
    return path


def confusion_plot(path: Path, confusion: dict, title: str, thesis: list | None = None) -> Path:
    """Heat map(s) of the Table 4.6 confusion matrix: rows = DMPs, columns = evaluated policies."""
    plt = _plt()
    panels = [("ours", [confusion["X"], confusion["Y"], confusion["Z"], confusion["W"]])]
    if thesis:
        panels.append(("thesis", list(thesis)))
    fig, axes = plt.subplots(1, len(panels), figsize=(3.6 * len(panels), 3.2), squeeze=False)
    for ax, (label, (x, y, z, w)) in zip(axes[0], panels, strict=True):
        m = np.array([[x, y], [z, w]])
        ax.imshow(m, cmap="Blues", vmin=0, vmax=max(1, m.max()))
        for (i, j), v in np.ndenumerate(m):
            ax.text(j, i, f"{'XYZW'[2 * i + j]}\n{v}", ha="center", va="center",
                    color="white" if v > m.max() / 2 else "black", fontsize=11)
        ax.set_xticks([0, 1], ["escape", "no escape"])
        ax.set_yticks([0, 1], ["escape", "no escape"])
        ax.set_xlabel("evaluated policies")
        ax.set_ylabel("DMPs (ground truth E)")
        ax.set_title(label)
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def difference_histogram(path: Path, diffs: np.ndarray, games: int, title: str) -> Path:
    """Thesis Fig. 4.8: share of games per escape-length difference (ours minus E), X games."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3.2))
    if len(diffs):
        lo, hi = int(diffs.min()), int(diffs.max())
        bins = np.arange(lo, hi + 2) - 0.5
        ax.hist(diffs, bins=bins, weights=np.full(len(diffs), 100.0 / games), color="#3b75af", edgecolor="white")
    ax.set_xlabel("escape length difference (policies - DMPs), games where both escape")
    ax.set_ylabel("% of all games")
    ax.set_title(title, fontsize=10)
    return _save(fig, path)


def escape_histograms(path: Path, series: dict[str, np.ndarray], horizon: int, title: str) -> Path:
    """Escape-length histograms side by side (no escape counted at the horizon) plus box plots."""
    plt = _plt()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.4), gridspec_kw={"width_ratios": [2, 1]})
    top = max(int(max(v.max() for v in series.values() if len(v))), 1)
    bins = np.arange(0, top + 2) - 0.5
    ax1.hist(list(series.values()), bins=bins, label=list(series), histtype="bar")
    ax1.set_xlabel(f"escape length (time steps; no escape = {horizon})")
    ax1.set_ylabel("games")
    ax1.legend(fontsize=8)
    ax2.boxplot(list(series.values()), tick_labels=list(series))
    ax2.set_ylabel("escape length")
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def bar_means(path: Path, means: dict[str, float], title: str, reference: dict[str, float] | None = None) -> Path:
    """Mean values per policy as bars, with an optional reference (e.g. thesis) beside each."""
    plt = _plt()
    names = list(means)
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(max(4, 1.2 * len(names)), 3.2))
    width = 0.4 if reference else 0.6
    bars = ax.bar(x - (width / 2 if reference else 0), [means[n] for n in names], width, label="ours")
    ax.bar_label(bars, fmt="%.2f", fontsize=8)
    if reference:
        ref = [reference.get(n, np.nan) for n in names]
        rb = ax.bar(x + width / 2, ref, width, label="thesis", color="#bbbbbb")
        ax.bar_label(rb, fmt="%.2f", fontsize=8)
        ax.legend(fontsize=8)
    ax.set_xticks(x, names, fontsize=8)
    ax.set_title(title, fontsize=10)
    return _save(fig, path)
