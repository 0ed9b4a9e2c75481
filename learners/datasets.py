"""Supervised data sets of the DMPs (thesis section 4.2).

Two sets per (map, resolution, rule), both over free-subcell states ``(e, p)`` in the solver's
row-major cell numbering, enumerated in increasing ``(e, p)`` order:

=========  =====================================================  ===============================
set        states                                                 label
=========  =====================================================  ===============================
evader     every ``(e, p)`` where ``p`` sees ``e`` (``e == p``    evader DMP action, 0..3
           included): ``Solution.visible``                        (0 right, 1 up, 2 left, 3 down)
pursuer    every ``(e', p)`` where ``p`` sees ``e'`` now or       pursuer DMP action, 0..4
           after one pursuer move: ``Solution.pursuer_set``       (0 stay, 1 right, 2 up, ...)
=========  =====================================================  ===============================

Features are float32 ``(N, 4)`` ``[e_y, e_x, p_y, p_x]`` at subcell centres in unit coordinates
(the thesis network input; for the pursuer ``e`` is the evader's *new* position ``e'``). Labels
are :func:`pe_game.dmp.evader_dmp` / :func:`pe_game.dmp.pursuer_dmp` (their tie-breaks are
documented there), int64. Sizes equal thesis Table 4.4 / C.1 for all ten thesis (map, res).

Files are ``.npz`` (no pickles) with arrays ``features``, ``labels``, ``e_cells``, ``p_cells`` and
``meta`` (a JSON string: map name and digest, res, rule, pursuer_stay, agent, label encoding,
counts, version, SHA-256 of the arrays). They are written to a temporary name and renamed;
:func:`load_dataset` checks the checksum, the shapes and, when asked, the metadata.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from learners.nets import check_fields, encoding
from pe_game.cache import atomic_savez
from pe_game.dmp import evader_dmp, pursuer_dmp
from pe_game.policies.base import AGENTS
from pe_game.solver import Solution

#: Bump when what a data set contains changes (features, labels, order).
DATASET_VERSION = "1"


class DatasetError(ValueError):
    """A data-set file is unreadable, corrupt or made for another game; the message says which."""


def check_agent(agent: str) -> str:
    """Validate an agent name (``"evader"`` or ``"pursuer"``)."""
    if agent not in AGENTS:
        raise DatasetError(f"agent {agent!r}: must be one of {', '.join(AGENTS)}")
    return agent


@dataclass(frozen=True)
class Dataset:
    """One agent's data set. Rows are states; ``e_cells``/``p_cells`` are free-subcell numbers."""

    features: np.ndarray  # (N, 4) float32 [e_y, e_x, p_y, p_x], unit coordinates
    labels: np.ndarray  # (N,) int64 DMP action
    e_cells: np.ndarray  # (N,) int64 evader cell (e' for the pursuer set)
    p_cells: np.ndarray  # (N,) int64 pursuer cell
    meta: dict

    @property
    def agent(self) -> str:
        return self.meta["agent"]

    @property
    def n_actions(self) -> int:
        return len(encoding(self.agent, self.meta.get("moves", 4)))

    @property
    def player(self) -> str:
        """The agent name the network plays: ``agent``, or ``pursuer_0`` / ``pursuer_1`` in the
        two-pursuer game."""
        return self.meta.get("player", self.agent)

    def __len__(self) -> int:
        return len(self.labels)

    def label_counts(self) -> np.ndarray:
        """``(n_actions,)`` int64 number of states per label."""
        return np.bincount(self.labels, minlength=self.n_actions)


def game_meta(sol: Solution) -> dict:
    """The metadata that identifies the game a data set or checkpoint belongs to."""
    game_map = sol.grid.map
    return {
        "map": game_map.name,
        "map_digest": game_map.digest(),
        "res": int(sol.grid.res),
        "rule": sol.rule,
        "pursuer_stay": bool(sol.pursuer_stay),
        **sol.rules.variant(),
        "extent": [float(game_map.height), float(game_map.width)],
    }


def build_dataset(sol: Solution, agent: str) -> Dataset:
    """The evader or pursuer data set of a solved game (see the module docstring)."""
    check_agent(agent)
    states = sol.visible if agent == "evader" else sol.pursuer_set
    e, p = np.nonzero(states)
    e = e.astype(np.int64)
    p = p.astype(np.int64)
    labels = evader_dmp(sol, e, p) if agent == "evader" else pursuer_dmp(sol, e, p)
    centres = sol.grid.centres
    features = np.concatenate([centres[e], centres[p]], axis=1).astype(np.float32)
    meta = game_meta(sol) | {
        "agent": agent,
        "encoding": encoding(agent, sol.grid.moves),
        "features": ["e_y", "e_x", "p_y", "p_x"],
        "count": int(len(labels)),
        "label_counts": np.bincount(labels, minlength=len(encoding(agent, sol.grid.moves))).tolist(),
        "version": DATASET_VERSION,
    }
    return Dataset(features, labels.astype(np.int64), e, p, meta)


#: The networks of the two-pursuer game, by player: the evader and one per pursuer.
TWO_PLAYERS = ("evader", "pursuer_0", "pursuer_1")
TWO_FEATURES = ["e_y", "e_x", "p0_y", "p0_x", "p1_y", "p1_x"]


def build_two_dataset(two, player: str) -> Dataset:
    """A data set of the two-pursuer game (:class:`~pe_game.two_pursuers.TwoSolution`), for
    ``player`` in :data:`TWO_PLAYERS`; rows in increasing ``(e, p0, p1)`` order.

    * ``evader``: every ``(e, p0, p1)`` where a pursuer sees ``e``; label
      :func:`~pe_game.two_pursuers.evader_dmp_two`.
    * ``pursuer_0`` / ``pursuer_1``: every ``(e', p0, p1)`` where one of the pursuers sees ``e'``
      now or after one of its moves (elsewhere every reply loses sight); label: that pursuer's
      part ``a0`` / ``a1`` of the joint DMP reply :func:`~pe_game.two_pursuers.pursuers_dmp_two`.

    Features float32 ``(N, 6)`` :data:`TWO_FEATURES` at subcell centres (``e'`` for the
    pursuers); ``p_cells`` is ``(N, 2)`` (both pursuers' cells). The metadata adds
    ``pursuers = 2`` and ``player`` to the game's; ``agent`` is ``evader`` or ``pursuer``.
    """
    from pe_game.two_pursuers import evader_dmp_two, pursuers_dmp_two

    if player not in TWO_PLAYERS:
        raise DatasetError(f"player {player!r}: must be one of {', '.join(TWO_PLAYERS)}")
    sol = two.single
    if player == "evader":
        states = two.E > 0
    else:
        near = sol.pursuer_set
        states = near[:, :, None] | near[:, None, :]
    e, p0, p1 = (x.astype(np.int64) for x in np.nonzero(states))
    if player == "evader":
        labels = evader_dmp_two(two, e, p0, p1)
    else:
        labels = pursuers_dmp_two(two, e, p0, p1)[TWO_PLAYERS.index(player) - 1]
    agent = "evader" if player == "evader" else "pursuer"
    centres = sol.grid.centres
    features = np.concatenate([centres[e], centres[p0], centres[p1]], axis=1).astype(np.float32)
    names = encoding(agent, sol.grid.moves)
    meta = game_meta(sol) | {
        "pursuers": 2,
        "agent": agent,
        "player": player,
        "encoding": names,
        "features": TWO_FEATURES,
        "count": int(len(labels)),
        "label_counts": np.bincount(labels, minlength=len(names)).tolist(),
        "version": DATASET_VERSION,
    }
    return Dataset(features, labels.astype(np.int64), e, np.stack([p0, p1], axis=1), meta)


def build_offset_dataset(sol: Solution, agent: str, games: int, seed: int = 1, sd: float | None = None) -> Dataset:
    """Beyond the thesis: the cell set plus ``games`` shifted-lattice sets, labelled exactly.

    Each extra set draws one evader and one pursuer offset (Gaussian, sd ``1/(4r)`` by default, the
    generalization scenario's noise, clipped inside the subcell), solves that shifted game
    (:mod:`pe_game.offset_game`) and adds its states at ``centre + offset`` with that game's DMP
    labels: what an optimal player does off the centres. ``seed`` must differ from the evaluation
    scenarios' (0) so that no evaluated start is a training state.
    """
    from pe_game.offset_game import OffsetGames

    check_agent(agent)
    if isinstance(games, bool) or not isinstance(games, int) or games < 1:
        raise DatasetError(f"offset games {games!r}: must be an integer >= 1")
    res = sol.grid.res
    sd = 1.0 / (4 * res) if sd is None else float(sd)
    limit = 0.499 / res
    rng = np.random.default_rng(seed)
    shifted = OffsetGames(sol, max_cached=1)
    parts = [build_dataset(sol, agent)]
    for _ in range(games):
        d_e = np.clip(rng.normal(0.0, sd, 2), -limit, limit)
        d_p = np.clip(rng.normal(0.0, sd, 2), -limit, limit)
        ds = build_dataset(shifted.solution(d_e, d_p), agent)
        feats = ds.features + np.concatenate([d_e, d_p]).astype(np.float32)
        parts.append(Dataset(feats, ds.labels, ds.e_cells, ds.p_cells, ds.meta))
    features = np.concatenate([d.features for d in parts])
    labels = np.concatenate([d.labels for d in parts])
    meta = dict(parts[0].meta) | {
        "count": int(len(labels)),
        "label_counts": np.bincount(labels, minlength=len(encoding(agent, sol.grid.moves))).tolist(),
        "offset_games": games,
        "offset_seed": seed,
        "offset_sd": sd,
    }
    return Dataset(
        features,
        labels,
        np.concatenate([d.e_cells for d in parts]),
        np.concatenate([d.p_cells for d in parts]),
        meta,
    )


def training_dataset(sol: Solution, agent: str, offset_games: int = 0) -> Dataset:
    """The set an SMP trains on: the thesis' cell set, or with ``offset_games > 0`` that set plus
    as many exactly labelled shifted-lattice games (:func:`build_offset_dataset`)."""
    if offset_games:
        return build_offset_dataset(sol, agent, offset_games)
    return build_dataset(sol, agent)


def build_datasets(sol: Solution) -> dict[str, Dataset]:
    """Both data sets of a solved game, by agent."""
    return {agent: build_dataset(sol, agent) for agent in AGENTS}


def build_slip_datasets(sol: Solution, slip: float, horizon: int) -> dict[str, Dataset]:
    """Both data sets of the slip game (``slip`` in ``(0, 1)``, :mod:`pe_game.slip`) on the
    deterministic game ``sol``: the same states (a slip draws from the same legal moves, so the
    pursuer meets the same ``(e', p)``), labelled by the slip DMPs acting on the capped value
    ``V_H`` of ``horizon`` time steps (:func:`pe_game.slip.evader_dmp` /
    :func:`~pe_game.slip.pursuer_dmp` without the steps left: a stationary policy, which is what
    a network of the position alone can imitate). The metadata adds ``slip`` and
    ``slip_horizon``."""
    from pe_game.slip import evader_dmp as slip_evader
    from pe_game.slip import pursuer_dmp as slip_pursuer
    from pe_game.slip import solve_slip

    game = solve_slip(sol, slip, horizon)
    out = {}
    for agent, dmp in zip(AGENTS, (slip_evader, slip_pursuer), strict=True):
        ds = build_dataset(sol, agent)
        labels = dmp(game, ds.e_cells, ds.p_cells).astype(np.int64)
        meta = ds.meta | {"slip": float(slip), "slip_horizon": int(horizon),
                          "label_counts": np.bincount(labels, minlength=ds.n_actions).tolist()}
        out[agent] = Dataset(ds.features, labels, ds.e_cells, ds.p_cells, meta)
    return out


def _digest(ds_arrays: Mapping[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in ("features", "labels", "e_cells", "p_cells"):
        h.update(np.ascontiguousarray(ds_arrays[name]).tobytes())
    return h.hexdigest()


def dataset_path(out_dir: str | Path, game_map: str, res: int, agent: str, suffix: str = "") -> Path:
    """Where ``pe-game dataset`` writes a set: ``OUT/{map}/res{r}{suffix}/{agent}.npz`` (``suffix``:
    :meth:`pe_game.rules.Rules.suffix`, empty for the default game)."""
    return Path(out_dir) / game_map / f"res{res}{suffix}" / f"{agent}.npz"


def save_dataset(path: str | Path, ds: Dataset) -> Path:
    """Write a data set atomically (temporary file, then rename); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {
        "features": ds.features,
        "labels": ds.labels.astype(np.int64),
        "e_cells": ds.e_cells,
        "p_cells": ds.p_cells,
    }
    meta = dict(ds.meta) | {"sha256": _digest(arrays)}
    atomic_savez(path, compressed=True, meta=np.array(json.dumps(meta, sort_keys=True)), **arrays)
    return path


def load_dataset(path: str | Path, expect: Mapping | None = None) -> Dataset:
    """Read a data set written by :func:`save_dataset`; checksum, shapes and labels are checked,
    and every field of ``expect`` (e.g. ``game_meta(sol) | {"agent": "evader"}``) must match.

    Raises :class:`DatasetError` (one line naming the file and the field) otherwise.
    """
    path = Path(path)
    if not path.exists():
        raise DatasetError(f"{path}: data-set file not found")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in ("features", "labels", "e_cells", "p_cells")}
            meta = json.loads(str(data["meta"]))
    except Exception as exc:  # OSError, ValueError, KeyError, zipfile.BadZipFile on corrupted files
        raise DatasetError(f"{path}: not a readable data-set file ({type(exc).__name__}: {exc})") from None
    if meta.get("sha256") != _digest(arrays):
        raise DatasetError(f"{path}: checksum mismatch (file corrupted or edited)")
    if meta.get("version") != DATASET_VERSION:
        raise DatasetError(
            f"{path}: field 'version' = {meta.get('version')!r}, expected {DATASET_VERSION!r}; rebuild it"
        )
    check_fields(meta, expect, str(path), DatasetError)
    n = len(arrays["labels"])
    agent = meta.get("agent")
    if agent not in AGENTS:
        raise DatasetError(f"{path}: field 'agent' = {agent!r}: must be one of {', '.join(AGENTS)}")
    width = 6 if meta.get("pursuers", 1) == 2 else 4  # the two-pursuer game: three positions
    if arrays["features"].shape != (n, width) or arrays["features"].dtype != np.float32:
        raise DatasetError(
            f"{path}: features have shape {arrays['features'].shape}, expected ({n}, {width}) float32"
        )
    n_act = len(encoding(agent, meta.get("moves", 4)))
    if n and not (0 <= arrays["labels"].min() and arrays["labels"].max() < n_act):
        raise DatasetError(f"{path}: labels outside 0..{n_act - 1}")
    meta.pop("sha256")
    return Dataset(
        arrays["features"],
        arrays["labels"].astype(np.int64),
        arrays["e_cells"],
        arrays["p_cells"],
        meta,
    )


def distribution_table(datasets: Mapping[str, Dataset]) -> str:
    """The label distribution (thesis Fig. 4.5) as a Markdown table: counts and percentages."""
    lines = ["| agent | action | label | states | percent |", "|---|---|---|---|---|"]
    for agent, ds in datasets.items():
        counts = ds.label_counts()
        total = max(int(counts.sum()), 1)
        for a, count in enumerate(counts):
            lines.append(
                f"| {agent} | {a} | {encoding(agent, ds.meta.get('moves', 4))[a]} | {int(count)} | {100 * count / total:.2f} |"
            )
    return "\n".join(lines)


def plot_distribution(datasets: Mapping[str, Dataset], path: str | Path, title: str = "") -> Path:
    """Bar charts of the percentage of states per action label, one panel per agent (Fig. 4.5);
    PNG written atomically."""
    from pe_game.analysis.plots import pyplot, save_figure

    fig, axes = pyplot().subplots(1, len(datasets), figsize=(4.5 * len(datasets), 3.6), squeeze=False)
    for ax, (agent, ds) in zip(axes[0], datasets.items(), strict=True):
        counts = ds.label_counts()
        pct = 100 * counts / max(int(counts.sum()), 1)
        bars = ax.bar(
            np.arange(len(pct)), pct, color="tab:red" if agent == "evader" else "tab:blue"
        )
        ax.bar_label(bars, fmt="%.1f", fontsize=8)
        ax.set_xticks(np.arange(len(pct)), [f"{a}\n{n}" for a, n in enumerate(encoding(agent, ds.meta.get("moves", 4)))])
        ax.set_xlabel("action")
        ax.set_ylabel("% of states")
        ax.set_title(f"{agent} ({len(ds)} states)")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path, dpi=120)
