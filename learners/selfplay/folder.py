"""The player files of a run: the initial networks it reads (the SMPs by default) and the ones
it publishes in ``final/`` and ``best/`` for the ``selfplay`` policy kind."""

from __future__ import annotations

from pathlib import Path

from torch import nn

from learners.nets import game_fields, load_checkpoint, save_checkpoint
from learners.runs import smp_checkpoint
from learners.selfplay.config import SelfPlayConfig, SelfPlayError
from pe_game.maps import load_map
from pe_game.policies.base import AGENTS
from pe_game.solver import Solution

#: ``kind`` field of self-play checkpoints (metadata) and of the run folder.
CHECKPOINT_KIND = "pe-game/selfplay"
#: Observation / action / acting conventions stored in each player file.
ENCODING_NOTE = {
    "evader_observation": "[e_y, e_x, p_y, p_x] float32 unit coordinates",
    "pursuer_observation": "[e'_y, e'_x, p_y, p_x] float32 unit coordinates (evader already moved)",
    "greedy": "argmax of the logits over the legal moves (lowest index on ties)",
}


def player_file(path: Path, agent: str) -> Path:
    """A player file: ``path`` itself, or ``path/AGENT.safetensors`` for a folder."""
    return path / f"{agent}.safetensors" if path.is_dir() else path


def load_player(path: str | Path, cfg: SelfPlayConfig, agent: str) -> tuple[nn.Module, dict]:
    """A player network checked against the run's game (map digest, res, rule, stay, agent)."""
    p = player_file(Path(path), agent)
    if not p.exists():
        raise SelfPlayError(
            f"{agent} initial network {p} not found: train the SMP with 'pe-game train smp {load_map(cfg.map).name} "
            f"--agent {agent} --res {cfg.res}' or pass --{agent}-init PATH"
        )
    try:
        return load_checkpoint(p, expect=game_fields(cfg.map, cfg.res, cfg.rule, cfg.pursuer_stay, agent))
    except ValueError as exc:
        raise SelfPlayError(f"{agent} initial network: {exc}") from None


def initial_networks(cfg: SelfPlayConfig) -> dict[str, tuple[nn.Module, str, dict]]:
    """``agent -> (network, source path, metadata)`` from ``cfg.*_init`` or the default SMP paths."""
    out = {}
    for agent in AGENTS:
        given = getattr(cfg, f"{agent}_init")
        path = Path(given) if given else smp_checkpoint(load_map(cfg.map).name, cfg.res, agent)
        net, meta = load_player(path, cfg, agent)
        out[agent] = (net, str(player_file(path, agent)), meta)
    return out


def player_metadata(cfg: SelfPlayConfig, sol: Solution, agent: str, iteration: int, mean_gap: float,
                    init: dict) -> dict:
    """The metadata of a published player file (the game's fields, the iteration and its gap)."""
    return {
        "kind": CHECKPOINT_KIND,
        "map": sol.grid.map.name,
        **game_fields(sol.grid.map, sol.grid.res, sol.rule, sol.pursuer_stay, agent),
        "iteration": iteration,
        "mean_gap": mean_gap,
        "horizon": cfg.horizon,
        "acting": ENCODING_NOTE,
        "init": init,
        "settings": cfg.identity(),
    }


def publish(folder: Path, cfg: SelfPlayConfig, sol: Solution, nets: dict[str, nn.Module], iteration: int,
            row: dict, init: dict, agents: tuple[str, ...] = AGENTS) -> None:
    """Write ``folder/AGENT.safetensors`` for each of ``agents`` (each file renamed into place)."""
    folder.mkdir(parents=True, exist_ok=True)
    for agent in agents:
        meta = player_metadata(cfg, sol, agent, iteration, row[f"{agent}_mean_gap"], init[agent])
        save_checkpoint(folder / f"{agent}.safetensors", nets[agent], meta)
