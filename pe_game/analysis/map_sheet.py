"""A contact sheet of maps: one small panel per map (obstacle cells dark, free cells light), drawn
with the one matplotlib set-up of :mod:`pe_game.analysis.plots`."""

from __future__ import annotations

import math
from pathlib import Path

from pe_game.analysis.plots import pyplot, save_figure
from pe_game.maps import GameMap

#: Most panels one sheet shows; later maps are left out (the title says how many).
MAX_PANELS = 100


def contact_sheet(maps: list[GameMap], path: Path, captions: list[str] | None = None, title: str = "") -> Path:
    """Write a PNG of the first :data:`MAX_PANELS` maps, ``captions[i]`` under map ``i`` (default
    its name and size), at most 10 panels a row; returns ``path``."""
    shown = maps[:MAX_PANELS]
    cols = min(10, max(1, len(shown)))
    rows = max(1, math.ceil(len(shown) / cols))
    plt = pyplot()
    fig, axes = plt.subplots(rows, cols, figsize=(1.7 * cols, 1.7 * rows + 0.4), squeeze=False)
    for k, ax in enumerate(axes.flat):
        ax.set_axis_off()
        if k >= len(shown):
            continue
        m = shown[k]
        ax.imshow(m.blocked_cells(), cmap="Greys", vmin=0, vmax=1.4, interpolation="nearest",
                  extent=(0, m.width, m.height, 0))
        ax.set_xlim(-0.3, max(x.width for x in shown) + 0.3)
        ax.set_ylim(max(x.height for x in shown) + 0.3, -0.3)
        ax.add_patch(plt.Rectangle((0, 0), m.width, m.height, fill=False, lw=0.6, color="black", clip_on=False))
        caption = captions[k] if captions else f"{m.name}\n{m.height}x{m.width}"
        ax.set_title(caption, fontsize=6)
    more = f" (first {len(shown)} of {len(maps)})" if len(maps) > len(shown) else ""
    if title or more:
        fig.suptitle(title + more, fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path, dpi=100)
