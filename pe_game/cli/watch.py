"""``pe-game watch``: play one game between two policies and show it, or save it as a GIF/MP4."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from pe_game.analysis.scenario import MAX_DISTANCE, scenario_from_argument
from pe_game.cli.base import add_allow_python_argument, add_game_arguments, add_parser
from pe_game.limits import MAX_HORIZON
from pe_game.policies.human import KEY_HELP
from pe_game.policies.registry import parse_policy_spec

EXAMPLES = """  pe-game watch env1                                   DMP vs DMP from a random visible cell state
  pe-game watch env3 --state 1.5 1.5 0.5 0.5 --save game.gif
  pe-game watch env1 --evader human --pursuer dmp      play the evader with the arrow keys
  pe-game watch env1 --moves 8 --pursuer human         play the pursuer: arrows, space stays, Q/E/Z/C or keypad 7/9/1/3 diagonals
  pe-game watch env3 --pursuer '{"kind": "random", "seed": 3}' --horizon 50
  pe-game watch env1 --init perturbed --seed 4 --save perturbed.gif --fps 8
  pe-game watch scenarios/env1/res1/dmp.toml --game 7 --save game7.gif   replay game 7 of a scenario
  pe-game watch env1 --moves 8 --range 3 --save variant.gif   8-connectivity, sight range 3"""


def register(subparsers) -> None:
    p = add_parser(
        subparsers, "watch", "play one game and watch it (window) or save it (GIF/MP4)", EXAMPLES
    )
    p.add_argument(
        "map",
        metavar="MAP|SCENARIO.toml",
        help="built-in map name, a map .toml, or a scenario .toml (then --game K replays its game K)",
    )
    p.add_argument(
        "--game",
        type=int,
        metavar="K",
        help="with a scenario file: the game to replay (0-based, as in its report), default 0",
    )
    p.add_argument(
        "--evader",
        default="dmp",
        metavar="SPEC",
        help="evader policy: a kind name (dmp, random, human, ...) or a JSON object (default dmp); "
        f"human keys: {KEY_HELP}",
    )
    p.add_argument(
        "--pursuer", default="dmp", metavar="SPEC", help="pursuer policy, as --evader (default dmp)"
    )
    add_game_arguments(p, "solve E without the pursuer's stay (the released program); affects DMPs and E")
    p.add_argument(
        "--state",
        type=float,
        nargs=4,
        metavar=("EY", "EX", "PY", "PX"),
        help="initial state (unit coordinates); default: drawn with --init",
    )
    p.add_argument(
        "--init",
        choices=("visible-cells", "perturbed", "distance"),
        default="visible-cells",
        help="how to draw the initial state without --state (default visible-cells)",
    )
    p.add_argument(
        "--distance", type=float, help="with --init distance: evader-pursuer distance bound"
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of the initial state and of the policies (default 0)",
    )
    p.add_argument("--horizon", type=int, default=100, help="time steps at most (default 100)")
    p.add_argument(
        "--save",
        metavar="FILE",
        help="write FILE.gif (or FILE.mp4, needs imageio-ffmpeg) instead of opening a window",
    )
    p.add_argument(
        "--fps", type=float, default=4, help="frames (time steps) per second (default 4)"
    )
    p.add_argument(
        "--size", type=int, default=600, help="pixels of the longer board side (default 600)"
    )
    add_allow_python_argument(p)
    p.set_defaults(func=run)


#: Largest ``--size`` (pixels of the longer board side) and ``--fps`` accepted.
MAX_SIZE, MAX_FPS = 8192, 1000
#: Longest file or folder name of ``--save`` (bytes; the usual file-system limit). A longer one is
#: refused before the game is played (the GIF writer would fail only when it closes).
NAME_MAX = 255


def check_options(args) -> None:
    """Refuse option values outside their range, naming the option and the value."""
    for name, value, low, high in (("--horizon", args.horizon, 1, MAX_HORIZON), ("--size", args.size, 16, MAX_SIZE),
                                   ("--seed", args.seed, 0, None)):
        if value < low or (high is not None and value > high):
            raise ValueError(f"{name} {value}: must be >= {low}" + (f" and <= {high}" if high is not None else ""))
    if not 0 < args.fps <= MAX_FPS:
        raise ValueError(f"--fps {args.fps}: must be > 0 and <= {MAX_FPS}")
    if args.distance is not None and not 0 <= args.distance <= MAX_DISTANCE:
        raise ValueError(f"--distance {args.distance}: must be between 0 and {MAX_DISTANCE} (unit cells)")
    if args.save and any(len(part.encode()) > NAME_MAX for part in Path(args.save).parts):
        shown = args.save if len(args.save) <= 80 else args.save[:77] + "..."
        raise ValueError(f"--save {shown!r}: a file or folder name is longer than {NAME_MAX} bytes")
    if args.state is not None and not all(math.isfinite(v) for v in args.state):
        raise ValueError(f"--state {' '.join(map(str, args.state))}: every coordinate must be a finite number")


def run(args) -> int:
    from pe_game.game import Game
    from pe_game.states import check_states, draw_states

    check_options(args)
    if args.save:
        from pe_game.render import check_save_path

        check_save_path(args.save)
    scenario = scenario_from_argument(args.map, args.allow_python)
    if scenario is not None:
        return _replay_scenario(scenario, args)
    if args.game is not None:
        raise ValueError(f"--game {args.game}: only with a scenario file (got map {args.map!r})")
    from pe_game.cli.base import rules_from_args
    from pe_game.maps import load_map

    game_map = load_map(args.map)
    game = Game(game_map, args.res, rules=rules_from_args(args, game_map))
    evader = build_policy(args.evader, "evader", game, "--evader")
    pursuer = build_policy(args.pursuer, "pursuer", game, "--pursuer")
    if args.state is not None:
        state = check_states(game, args.state, "--state")[0]
    else:
        options = {"init": args.init}
        if args.init == "distance":
            if args.distance is None:
                raise ValueError("--init distance needs --distance D")
            options["distance"] = args.distance
        state = draw_states(game, np.random.default_rng(args.seed), 1, options)[0]
    interactive = getattr(evader, "interactive", False) or getattr(pursuer, "interactive", False)
    _check_display(interactive, args.save)
    if interactive:
        trajectory = play_interactive(
            game, evader, pursuer, state, args.horizon, args.seed, args.fps, args.size
        )
    else:
        trajectory = play_recorded(game, evader, pursuer, state, args.horizon, args.seed)
    print(describe(game, trajectory, args.horizon))
    from pe_game.render import render_game

    if args.save:
        path = render_game(game, trajectory, args.save, fps=args.fps, size=args.size)
        print(f"wrote {path} ({len(trajectory)} frames)")
    elif not interactive:
        render_game(game, trajectory, None, fps=args.fps, size=args.size)
    return 0


def _replay_scenario(scenario, args) -> int:
    """Replay game K of a scenario exactly as ``pe-game evaluate`` played it (whole batch, same
    seed), then show or save it."""
    from pe_game.analysis.evaluate import run_scenario
    from pe_game.game import Game
    from pe_game.render import render_game

    k = 0 if args.game is None else args.game
    result = run_scenario(scenario, record=True)
    if not 0 <= k < result.games:
        raise ValueError(f"--game {k}: scenario {scenario.name} has games 0..{result.games - 1}")
    game = Game(scenario.game_map, scenario.res, rules=scenario.rules)
    steps = result.escape[k] if result.escape[k] >= 0 else len(result.trajectory) - 1
    trajectory = result.trajectory[: steps + 1, k, :]
    truth = result.truth[k]
    print(
        f"{scenario.name} game {k}: {result.evader_name} vs {result.pursuer_name}, "
        + (f"escape after {result.escape[k]} time steps" if result.escape[k] >= 0 else "no escape")
        + f" (E = {'inf' if truth < 0 else truth})"
    )
    _check_display(False, args.save)
    if args.save:
        path = render_game(game, trajectory, args.save, fps=args.fps, size=args.size)
        print(f"wrote {path} ({len(trajectory)} frames)")
    else:
        render_game(game, trajectory, None, fps=args.fps, size=args.size)
    return 0


def _check_display(interactive: bool, save: str | None) -> None:
    """A window is needed to play with a person, or to watch without ``--save``."""
    from pe_game.render import display_available

    if (interactive or not save) and not display_available():
        why = "a human player needs a window" if interactive else "there is no window to show the game in"
        raise ValueError(
            f"no display ({why}); set DISPLAY, or pass --save FILE.gif with non-human players"
        )


def build_policy(text: str, agent: str, game, option: str):
    """The policy a command-line spec describes, for ``agent`` in ``game``."""
    from pathlib import Path

    from pe_game.policies import PolicyContext, make_policy

    ctx = PolicyContext(agent, game.map, game.res, game.rule, game.pursuer_stay, Path.cwd(), option, game,
                        rules=game.rules)
    return make_policy(parse_policy_spec(text, option), ctx)


def play_recorded(
    game, evader, pursuer, state: np.ndarray, horizon: int, seed: int | None
) -> np.ndarray:
    """Play one game with :func:`pe_game.game.play`; ``(T + 1, 4)`` states, one per time step."""
    from pe_game.game import play

    result = play(
        game, evader, pursuer, state[None, 0:2], state[None, 2:4], horizon, record=True, seed=seed
    )
    return result.trajectory[:, 0, :]


def play_interactive(
    game, evader, pursuer, state, horizon: int, seed: int, fps: float, size: int
) -> np.ndarray:
    """Play through :class:`~pe_game.envs.parallel.TrackingEnv` in a window, redrawn after every phase
    (so a person sees the evader's move before the pursuer's); returns the per-time-step states."""
    from pe_game.envs.parallel import EVADER, PURSUER, TrackingEnv

    env = TrackingEnv(
        game, horizon=horizon, render_mode="human", render_size=size, reset_options={"state": state}
    )
    env.metadata = {**env.metadata, "render_fps": fps}
    obs, _ = env.reset(seed=seed)
    evader.reset(1, seed)
    pursuer.reset(1, seed + 1)
    states = [env.positions]
    try:
        while env.agents:
            env.render()
            mover, policy = (EVADER, evader) if env.phase == 0 else (PURSUER, pursuer)
            o = obs[mover]
            action = int(
                np.asarray(policy.act(o["observation"][None], o["action_mask"][None])).reshape(-1)[
                    0
                ]
            )
            obs, *_ = env.step({mover: action})
            if mover == PURSUER or not env.agents:
                states.append(env.positions)
        env.render()
    except KeyboardInterrupt:
        print("pe-game watch: stopped", file=sys.stderr)
    finally:
        env.close()
    return np.stack(states)


def describe(game, trajectory: np.ndarray, horizon: int) -> str:
    """One line: the outcome and, for a cell state, ``E`` of the initial state."""
    s0 = trajectory[0]
    E = int(game.escape_length(s0[None, 0:2], s0[None, 2:4])[0])
    truth = "E[e0, p0] = inf" if E < 0 else f"E[e0, p0] = {E}"
    steps = len(trajectory) - 1
    last = trajectory[-1]
    seen = bool(game.visible(last[None, 2:4], last[None, 0:2])[0])
    outcome = (
        f"kept in sight for {steps} time steps"
        if seen
        else f"evader escaped after {steps} time steps"
    )
    if seen and steps >= horizon:
        outcome += " (horizon)"
    return f"{game.map.name} res {game.res}: start {s0.tolist()}, {outcome}; {truth}"
