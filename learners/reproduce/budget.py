"""How much work each ``pe-game reproduce`` step gets: the :class:`Budget` and its two instances.

``QUICK`` (the README's main job) runs env1 at resolution 1 with reduced budgets that are stated
in the report; ``FULL`` runs every thesis map and resolution with thesis budgets.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pe_game import thesis

#: every (map, resolution) the thesis reports (Table 4.4 / C.1), in its order
THESIS_PAIRS = list(thesis.dataset_sizes())
SCENARIO_KINDS = ("evader", "pursuer", "simultaneous", "generalization")
RL_MAPS = ("env1", "env3")
RL_ALGOS = ("rmp", "irmp", "mrmp")
#: Sizes (H, W) of the generated maps of the generalist step: the thesis maps' range, with env2's 8 x 21.
GENERALIST_SIZES = ((5, 10), (8, 10), (8, 21), (10, 10), (10, 15), (15, 15))
#: Settings (``GeneralistConfig`` keys) the ``--full`` generalist run applies after its preset.
GENERALIST_FULL_SETTINGS: dict = {}


@dataclass(frozen=True)
class Budget:
    """How much work each step gets; ``--quick`` and ``--full`` are two instances.

    Attributes:
        name: the budget's name, as in ``--quick`` / ``--full`` and the default output folder.
        pairs: the (map, resolution) pairs solved, trained and evaluated.
        smp_epochs: most epochs of an SMP network.
        smp_patience: epochs without a better validation accuracy before early stopping
            (``"auto"``: the trainer's rule; None: no early stopping).
        smp_batch: SMP batch size.
        smp_max_steps: resolution -> most gradient steps of an SMP network (caps the epochs;
            deterministic, unlike a wall-clock budget); a missing resolution has no cap.
        smp_full_budget_res: resolutions whose thesis-protocol SMPs run the whole step budget without
            early stopping (the thesis' fixed-epoch protocol; the best validation epoch is kept).
        smp_thesis_optimizer: each network's optimiser from thesis Table 4.5 / C.1 (else Adam).
        rl_episodes: map -> RL training episodes; a missing map uses the thesis' count.
        rl_maps: maps with pursuer RL.
        rl_best_variant: also train and evaluate our best RL variant (the rl preset ``best``).
        rl_seeds: training seeds of the thesis algorithms (seed 0 is step ``rl/MAP/ALGO``, others
            ``.../sSEED``); with more than one, the report adds the mean and range over seeds next to
            the thesis' single run.
        smp_deploy_pairs: pairs that also get the deployment SMPs (fit on every state) and their scenarios.
        optimal_pair_max_cells: pairs with at most this many free cells get the exact references
            (the exact-DMP pair, the exact value of each perturbed start) in their scenarios.
        smp_offset_pursuers: (map, res) -> (offset games, epochs, optimizer): pursuer SMPs trained on
            exactly labelled shifted-lattice data, evaluated with the deployment evader (needs the
            pair in ``smp_deploy_pairs``).
        distill_pairs: (map, res) pairs whose two players are distilled from the exact solution
            (the two-sided section), each beside its SMP pair.
        distill_preset: the ``learners/presets/distill.toml`` preset of those runs (None: the defaults).
        distill_presets: (map, res) -> the preset of that pair's run, in place of ``distill_preset``.
        distill_settings: further settings of those runs (``DistillConfig`` keys), applied after the preset.
        minimax_runs: ``(map, res, preset)`` of the min-max RL runs of both players from play alone
            (``learners/presets/minimax.toml``).
        minimax_settings: further settings of those runs (``MinimaxConfig`` keys), applied after the preset.
        two_sided_games: held-out shifted-lattice games of the two-sided section.
        league_maps: maps whose built-in resolution-1 league is played with the run's networks
            (:mod:`learners.reproduce.league`).
        league_settings: dotted league-file keys replaced in those leagues (e.g. ``games``).
        generalist: the map-conditioned pair of both players (step ``generalist``, None: not run):
            ``sizes`` (``[H, W]`` drawn per map), ``train`` / ``val`` / ``heldout`` (each
            ``{"seed", "count"}``: maps ``0 .. count - 1`` of ``pe-game maps generate --seed``),
            ``offset_games`` (shifted-lattice games per training map in the data set), ``preset``
            (of ``learners/presets/generalist.toml``), ``settings`` (``GeneralistConfig`` keys,
            applied after the preset) and ``search`` (depth of the second evaluation, default
            ``learners.search.DEFAULT_SEARCH``; the two-sided steps use :func:`learners.search.default_depth`).
        note: the budget in words, printed at the top of the report.
    """

    name: str
    pairs: tuple[tuple[str, int], ...]
    smp_epochs: int
    smp_patience: int | str | None
    smp_batch: int
    smp_max_steps: dict = field(default_factory=dict)
    smp_full_budget_res: tuple[int, ...] = ()
    smp_thesis_optimizer: bool = False
    rl_episodes: dict = field(default_factory=dict)
    rl_maps: tuple[str, ...] = RL_MAPS
    rl_best_variant: bool = False
    rl_seeds: tuple[int, ...] = (0,)
    smp_deploy_pairs: tuple[tuple[str, int], ...] = ()
    optimal_pair_max_cells: int = 0
    smp_offset_pursuers: dict = field(default_factory=dict)
    distill_pairs: tuple[tuple[str, int], ...] = ()
    distill_preset: str | None = None
    distill_presets: dict = field(default_factory=dict)
    distill_settings: dict = field(default_factory=dict)
    minimax_runs: tuple[tuple[str, int, str | None], ...] = ()
    minimax_settings: dict = field(default_factory=dict)
    two_sided_games: int = 32
    league_maps: tuple[str, ...] = ()
    league_settings: dict = field(default_factory=dict)
    generalist: dict | None = None
    note: str = ""


QUICK = Budget(
    name="quick",
    pairs=(("env1", 1),),
    smp_epochs=1000,
    smp_patience=100,
    smp_batch=256,
    rl_episodes={},
    rl_maps=("env1",),
    smp_deploy_pairs=(("env1", 1),),
    optimal_pair_max_cells=250,
    smp_offset_pursuers={("env1", 1): (64, 60, "adam")},
    distill_pairs=(("env1", 1),),
    distill_preset="quick",
    minimax_runs=(("env1", 1, "quick"),),
    league_maps=("env1",),
    generalist={"sizes": GENERALIST_SIZES, "train": {"seed": 100, "count": 20}, "val": {"seed": 102, "count": 2},
                "heldout": {"seed": 101, "count": 5}, "offset_games": 2, "preset": "quick"},
    note="env1 at resolution 1 only (the other maps and resolutions are --full); SMPs: thesis "
    "architecture and optimiser (Adam, lr 1e-3, batch 256), up to 1000 epochs with early stopping after "
    "100 epochs without a better validation accuracy; pursuer RL on env1: thesis episodes (12000) and "
    "hyperparameters (Table 5.1), generalized training states, one seed; deployment SMPs (fit on every "
    "state, cosine learning rate, until every DMP decision is reproduced, at most 1000 epochs) and a "
    "pursuer SMP trained on the cell set plus 64 exactly labelled shifted-lattice games (60 epochs, cosine); "
    "both players distilled from the exact solution (preset quick: 4 epochs, 16 training offset games) and "
    "trained from play alone by min-max RL (preset quick: 50 rounds), each measured on 32 held-out offset games; "
    "one map-conditioned network per player (preset quick: 20 generated training maps, 3 epochs of 60 Adam steps) "
    "measured on 5 held-out generated maps and the four thesis maps.",
)
FULL = Budget(
    name="full",
    pairs=tuple(THESIS_PAIRS),
    smp_epochs=1000,
    smp_patience="auto",
    smp_batch=256,
    smp_max_steps={1: 15000, 2: 40000, 3: 40000},
    smp_full_budget_res=(1,),
    smp_thesis_optimizer=True,
    rl_episodes={},
    rl_maps=RL_MAPS,
    rl_best_variant=True,
    rl_seeds=tuple(range(10)),
    smp_deploy_pairs=(("env1", 1), ("env2", 1), ("env3", 1), ("env4", 1), ("env1", 2)),
    optimal_pair_max_cells=250,
    smp_offset_pursuers={("env1", 1): (64, 60, "adam"), ("env2", 1): (32, 40, "adamw"),
                         ("env3", 1): (32, 15, "adamw"), ("env4", 1): (96, 60, "adam"),
                         ("env1", 2): (32, 15, "adam")},
    distill_pairs=tuple((m, r) for m, r in THESIS_PAIRS if r <= 2),
    distill_presets={("env1", 1): "many-offsets", ("env2", 1): "env2", ("env3", 1): "env3", ("env4", 1): "env2",
                     **{(m, 2): "res2" for m in ("env1", "env2", "env4")}, ("env3", 2): "env3-res2"},
    minimax_runs=(("env1", 1, "quick"),),
    league_maps=("env1", "env3"),
    generalist={"sizes": GENERALIST_SIZES, "train": {"seed": 100, "count": 1000}, "val": {"seed": 102, "count": 6},
                "heldout": {"seed": 101, "count": 20}, "offset_games": 2, "preset": "m1000",
                "settings": GENERALIST_FULL_SETTINGS},
    note="every thesis map and resolution; SMPs: thesis architecture, batch 256, lr 1e-3 and each "
    "network's thesis optimiser (Table 4.5 / C.1; Adam where the thesis gives none), up to 1000 epochs "
    "and at most 15000 gradient steps at resolution 1 (about 2 minutes on one core), all of them run "
    "as the thesis runs a fixed number of epochs, or 40000 above (about 5 minutes; the thesis' own "
    "epoch counts would take up to 40 minutes per large network here) with early stopping after 100 "
    "epochs or 25000 steps without a better validation accuracy; the best validation epoch is kept; "
    "pursuer RL: thesis episodes and hyperparameters (Tables 5.1, 5.5), ten training seeds (seed 0 in "
    "the main table), plus our best "
    "variant (PPO + entropy, 32000 episodes); deployment SMPs (fit all, cosine) and pursuer SMPs "
    "trained with exactly labelled shifted-lattice games on env1-4 res 1 and env1 res 2; both players "
    "distilled from the exact solution on every thesis map at res 1 and 2 (presets many-offsets on env1, env2 on "
    "env2 and env4, env3 on env3, res2 at res 2), and trained "
    "from play alone by min-max RL on env1 res 1 (preset quick), measured on 32 held-out offset games; "
    "one map-conditioned network per player (preset m1000: 1000 generated training maps, 2 offset games "
    "per map, selected on 6 validation maps) measured on 20 held-out generated maps and the four thesis maps.",
)
