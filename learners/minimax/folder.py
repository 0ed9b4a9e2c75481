"""The networks of a run: built fresh from the settings, and published as player files in
``final/`` and ``best/`` for the ``minimax`` policy kind."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn

from learners.minimax.config import MinimaxConfig
from learners.nets import ThesisMLP, body_inputs, check_network_size, game_fields, save_checkpoint
from pe_game.grid import n_actions
from pe_game.maps import GameMap
from pe_game.policies.base import AGENTS
from pe_game.solver import Solution

#: ``kind`` field of min-max checkpoints (metadata) and of the run folder.
CHECKPOINT_KIND = "pe-game/minimax"
#: Observation / output / acting conventions stored in each player file.
ENCODING_NOTE = {
    "evader_observation": "[e_y, e_x, p_y, p_x] float32 unit coordinates",
    "pursuer_observation": "[e'_y, e'_x, p_y, p_x] float32 unit coordinates (evader already moved)",
    "outputs": "action values 1 - gamma^T of escape length T: pursuer as they are, evader negated",
    "greedy": "argmax of the outputs over the legal moves (lowest index on ties)",
}


def new_networks(cfg: MinimaxConfig, game_map: GameMap, moves: int = 4) -> dict[str, ThesisMLP]:
    """Both players' :class:`ThesisMLP` s (4 / 5 outputs, 8 / 9 with ``moves = 8``), initialised
    from torch seeded by ``default_rng([seed, 0])``."""
    widths = [cfg.hidden] * cfg.depth
    sizes = n_actions(moves)
    for a in AGENTS:
        check_network_size(body_inputs(4, cfg.inputs), widths, sizes[a], f"the {a} network", "use a smaller hidden or depth")
    torch.manual_seed(int(np.random.default_rng([cfg.seed, 0]).integers(2**62)))
    extent = (float(game_map.height), float(game_map.width))
    return {a: ThesisMLP(sizes[a], cfg.hidden, cfg.depth, inputs=cfg.inputs, extent=extent, res=cfg.res).eval() for a in AGENTS}


def player_metadata(cfg: MinimaxConfig, sol: Solution, agent: str, row: dict) -> dict:
    """The metadata of a published player file (the game's fields, the round and its NashConv)."""
    return {
        "kind": CHECKPOINT_KIND,
        "map": sol.grid.map.name,
        **game_fields(sol.grid.map, sol.grid.res, agent=agent, rules=sol.rules),
        "round": row["round"],
        "nash_conv": row["nash_conv"],
        "horizon": cfg.horizon,
        "gamma": cfg.gamma,
        "acting": ENCODING_NOTE,
        "settings": cfg.identity(),
    }


def publish(folder: Path, cfg: MinimaxConfig, sol: Solution, nets: dict[str, nn.Module], row: dict) -> None:
    """Write ``folder/evader.safetensors`` and ``folder/pursuer.safetensors`` (each renamed into place)."""
    folder.mkdir(parents=True, exist_ok=True)
    for agent in AGENTS:
        save_checkpoint(folder / f"{agent}.safetensors", nets[agent], player_metadata(cfg, sol, agent, row))
