"""Every figure of the project, and the one matplotlib set-up: :func:`pyplot` (the Agg backend,
imported lazily so the core runs without a display) and :func:`save_figure` (a PNG written
atomically, the figure closed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (headless)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: Path, dpi: int = 110) -> Path:
    """Write ``fig`` as a PNG atomically (temporary file, then rename) and close it."""
    from pe_game.atomic import save_figure_atomic

    path = Path(path)
    save_figure_atomic(fig, path, dpi=dpi, bbox_inches="tight", metadata={"Software": None})
    pyplot().close(fig)
    return path


def confusion_plot(path: Path, confusion: dict, title: str, thesis: list | None = None) -> Path:
    """Heat map(s) of the Table 4.6 confusion matrix: rows = DMPs, columns = evaluated policies."""
    return save_figure(confusion_figure(confusion, title, thesis), path)


def confusion_figure(confusion: dict, title: str, thesis: list | None = None):
    """The figure of :func:`confusion_plot`: ours, and the thesis' matrix beside it when given."""
    plt = pyplot()
    panels = [("ours", [confusion["X"], confusion["Y"], confusion["Z"], confusion["W"]])]
    if thesis:
        panels.append(("thesis", list(thesis)))
    fig, axes = plt.subplots(1, len(panels), figsize=(1.2 + 3.2 * len(panels), 3.6), squeeze=False,
                             sharey=True, layout="constrained")
    for k, (ax, (label, (x, y, z, w))) in enumerate(zip(axes[0], panels, strict=True)):
        m = np.array([[x, y], [z, w]])
        ax.imshow(m, cmap="Blues", vmin=0, vmax=max(1, m.max()))
        for (i, j), v in np.ndenumerate(m):
            ax.text(j, i, f"{'XYZW'[2 * i + j]}\n{v}", ha="center", va="center",
                    color="white" if v > m.max() / 2 else "black", fontsize=11)
        ax.set_xticks([0, 1], ["escape", "no escape"])
        ax.set_yticks([0, 1], ["escape", "no escape"])
        ax.set_xlabel("evaluated policies")
        if k == 0:  # one y label for the shared rows
            ax.set_ylabel("DMPs (ground truth E)")
        ax.set_title(label, fontsize=10)
    fig.suptitle(title, fontsize=10)
    return fig


def difference_histogram(path: Path, diffs: np.ndarray, games: int, title: str) -> Path:
    """Thesis Fig. 4.8: share of games per escape-length difference (ours minus E), X games."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5, 3.2))
    if len(diffs):
        lo, hi = int(diffs.min()), int(diffs.max())
        bins = np.arange(lo, hi + 2) - 0.5
        ax.hist(diffs, bins=bins, weights=np.full(len(diffs), 100.0 / games), color="#3b75af", edgecolor="white")
    ax.set_xlabel("escape length difference (policies - DMPs), games where both escape")
    ax.set_ylabel("% of all games")
    ax.set_title(title, fontsize=10)
    return save_figure(fig, path)


def escape_histograms(path: Path, series: dict[str, np.ndarray], horizon: int, title: str) -> Path:
    """Escape-length histograms side by side (no escape counted at the horizon) plus box plots."""
    plt = pyplot()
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
    return save_figure(fig, path)


def curve_plot(
    path: Path,
    x: list,
    series: dict[str, list],
    xlabel: str,
    ylabel: str,
    title: str,
    styles: dict[str, dict] | None = None,
) -> Path:
    """Training curves: one line per entry of ``series`` (label -> values over ``x``);
    ``styles`` gives matplotlib line options per label (colour, width)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for label, values in series.items():
        ax.plot(x, values, label=label, **(styles or {}).get(label, {"lw": 1.0}))
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path)
