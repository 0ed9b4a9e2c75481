"""The ``pe-game`` command line.

Commands live in their own modules, each exposing ``register(subparsers)`` that adds one parser
whose ``func`` default runs it (returning an exit code). ``pe_game``'s own commands are listed in
:data:`COMMAND_MODULES`; other packages (``learners``) add theirs through the entry-point group
``pe_game.commands`` (a ``register`` function), so ``pe_game`` never imports them directly.

User errors (bad files, fields, values) are :class:`ValueError` subclasses or :class:`UsageError`
and print as one line ``pe-game: error: ...`` with exit code 2; ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from importlib.metadata import entry_points

from pe_game import __version__, limits
from pe_game.grid import MAX_RESOLUTION

COMMAND_MODULES = [
    "pe_game.cli.solve",
    "pe_game.cli.maps",
    "pe_game.cli.bench",
    "pe_game.cli.exploit",
    "pe_game.cli.evaluate",
    "pe_game.cli.watch",
    "pe_game.cli.league",
]


class UsageError(ValueError):
    """A command-line mistake the user can fix; printed without a traceback."""


EPILOG = """examples:
  pe-game reproduce --quick             the thesis pipeline on env1, report beside the thesis' numbers
  pe-game maps                          list the built-in maps with an ASCII preview
  pe-game solve env3 --res 2 --json     escape table E: sizes, infinite states, times
  pe-game watch env1 --save game.gif    DMP vs DMP, rendered to a GIF (or a window without --save)
  pe-game train smp env1 --agent both   supervised motion policies (thesis chapter 4)
  pe-game evaluate scenarios/env1/res1/{evader,pursuer,simultaneous,generalization}.toml
  pe-game train rl env1 --algo mrmp     pursuer deep RL (thesis chapter 5)
  pe-game exploit scenarios/env1/res1/simultaneous.toml   exact exploitability of a policy pair
  pe-game bench solver --json           solver benchmark (ours vs thesis vs literal Algorithm 2)

run 'pe-game COMMAND --help' for the options and examples of each command."""


def check_no_nul(argv: list[str]) -> None:
    """Refuse a command-line argument holding a NUL byte (no file name or value can hold one)."""
    for i, arg in enumerate(argv):
        if "\x00" in arg:
            shown = arg.replace("\x00", "\\0")
            shown = shown if len(shown) <= 80 else shown[:77] + "..."
            raise UsageError(f"argument {i + 1} {shown!r}: holds a NUL byte, which no file name or value may hold")


def check_resolution(res: int | None) -> None:
    """Refuse a ``--res`` outside ``[1, MAX_RESOLUTION]`` before any command runs, naming the option."""
    if res is not None and not 1 <= res <= MAX_RESOLUTION:
        raise UsageError(f"--res {res}: resolution {res} is not between 1 and {MAX_RESOLUTION}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pe-game",
        description="Visibility-based pursuit-evasion tracking games: exact solver, environments, "
        "supervised and reinforcement-learned policies, evaluation reports.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--debug", action="store_true", help="show full tracebacks on errors")
    parser.add_argument("--version", action="version", version=f"pe-game {__version__}")
    parser.add_argument(
        "--max-memory",
        metavar="SIZE",
        help="refuse work whose estimated memory is above SIZE, e.g. 8G (default: PE_GAME_MAX_MEMORY, "
        "else 80%% of the free memory); give it before the command",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    for ep in entry_points(group="pe_game.commands"):
        ep.load()(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    debug = "--debug" in argv
    try:
        check_no_nul(argv)
        parser = build_parser()
        args = parser.parse_args(argv)
        if not getattr(args, "func", None):
            parser.print_help()
            return 2
        check_resolution(getattr(args, "res", None))
        if getattr(args, "max_memory", None) is not None:
            limits.set_memory_limit(limits.parse_bytes(args.max_memory, "--max-memory"))
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("pe-game: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (e.g. `pe-game maps --json | head`): not an error
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except (ValueError, OSError) as exc:
        if debug:
            raise
        print(f"pe-game: error: {exc}", file=sys.stderr)
        return 2
    finally:
        limits.set_memory_limit(None)


if __name__ == "__main__":
    sys.exit(main())
