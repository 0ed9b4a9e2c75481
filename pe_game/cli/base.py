"""Subcommands of ``pe-game`` (one module each, see :mod:`pe_game.cli`)."""

import argparse

from pe_game.visibility import RULES


def add_parser(subparsers, name: str, help_text: str, examples: str) -> argparse.ArgumentParser:
    """A subcommand parser with a help line and an examples epilog."""
    return subparsers.add_parser(
        name,
        help=help_text,
        description=help_text,
        epilog="examples:\n" + examples,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


def add_game_arguments(parser: argparse.ArgumentParser, stay_help: str) -> None:
    """The options that fix the game besides the map: ``--res``, ``--rule``, ``--no-pursuer-stay``.

    They set ``args.res`` (int, default 1), ``args.rule`` (default ``thesis``),
    ``args.pursuer_stay`` (default True), ``args.moves`` and ``args.sight_range`` (default None:
    the map file's ``[rules]``, else 4 moves and unbounded sight; :func:`rules_from_args` makes
    the :class:`~pe_game.rules.Rules`); ``stay_help`` says what dropping the stay move changes
    for this command.
    """
    parser.add_argument(
        "--res", type=int, default=1, help="resolution r: subcells per unit side (default 1)"
    )
    parser.add_argument(
        "--rule", choices=RULES, default="thesis", help="visibility rule (default thesis)"
    )
    parser.add_argument(
        "--no-pursuer-stay", dest="pursuer_stay", action="store_false", help=stay_help
    )
    parser.add_argument(
        "--moves", type=int, default=None, metavar="4|8",
        help="connectivity of both players: 4 (default) or 8 (diagonal moves too)",
    )
    parser.add_argument(
        "--range", dest="sight_range", type=float, default=None, metavar="R",
        help="sight range in unit cells (default unbounded; at most two decimals)",
    )


def add_slip_arguments(parser: argparse.ArgumentParser, what: str) -> None:
    """``--slip Q`` (``args.slip``, default None: the map's ``[rules]``, else 0) and
    ``--horizon H`` (``args.slip_horizon``) for commands that build ``what`` for the slip game;
    :func:`slip_from_args` checks them."""
    parser.add_argument("--slip", type=float, default=None, metavar="Q",
                        help=f"action slip probability in [0, 1) (default: the map's, else 0): {what}")
    parser.add_argument("--horizon", dest="slip_horizon", type=int, default=None, metavar="H",
                        help="slip game: cap, in time steps, of the expected escape time the slip DMPs act on "
                             "(default 100)")


def slip_horizon_option(horizon, slip: float) -> int:
    """The checked ``--horizon`` of a slip game (default :data:`pe_game.slip.DEFAULT_HORIZON`);
    given without a slip, or out of range, it is one line naming the option."""
    from pe_game.slip import DEFAULT_HORIZON, check_slip_horizon

    if horizon is not None and slip == 0:
        raise ValueError(f"command line: key '--horizon' = {horizon}: only with a slip (--slip Q > 0)")
    try:
        return check_slip_horizon(DEFAULT_HORIZON if horizon is None else horizon)
    except ValueError as exc:
        raise ValueError(f"command line: key '--horizon': {exc}") from None


def slip_from_args(args, rules):
    """``rules`` with ``--slip`` applied, and the slip horizon (:func:`slip_horizon_option` of
    ``--horizon``; None without a slip): ``(rules, horizon)``."""
    from pe_game.rules import check_slip_value

    if getattr(args, "slip", None) is not None:
        rules = rules.with_(slip=check_slip_value(args.slip, "command line", "--slip"))
    horizon = slip_horizon_option(getattr(args, "slip_horizon", None), rules.slip)
    return rules, (horizon if rules.slip else None)


def rules_from_args(args, game_map=None):
    """The :class:`~pe_game.rules.Rules` of ``add_game_arguments``' flags, on top of the map
    file's ``[rules]`` (flags left at their defaults keep the map's values); ``args.rule`` and
    ``args.pursuer_stay`` are set to the result's."""
    from pe_game.rules import Rules, check_range

    base = getattr(game_map, "rules", None) or Rules()
    changes = {}
    if args.rule != "thesis":
        changes["rule"] = args.rule
    if not args.pursuer_stay:
        changes["pursuer_stay"] = False
    if getattr(args, "moves", None) is not None:
        changes["moves"] = args.moves
    if getattr(args, "sight_range", None) is not None:
        changes["sight_range"] = check_range(args.sight_range, "command line", "--range")
    if "moves" in changes and changes["moves"] not in (4, 8):
        raise ValueError(f"command line: key '--moves' = {changes['moves']!r}: must be 4 or 8")
    rules = base.with_(**changes) if changes else base
    args.rule, args.pursuer_stay = rules.rule, rules.pursuer_stay
    return rules


class LazyArgumentParser(argparse.ArgumentParser):
    """A subcommand parser that adds its arguments only when it is used (parsed or shown).

    ``pe-game --help`` then lists every command without importing heavy modules (torch).
    """

    def _load(self) -> None:
        loader = self.__dict__.pop("_lazy_loader", None)
        if loader is not None:
            loader(self)

    def parse_known_args(self, args=None, namespace=None):
        self._load()
        return super().parse_known_args(args, namespace)

    def format_help(self) -> str:
        self._load()
        return super().format_help()


def make_lazy(parser: argparse.ArgumentParser, loader) -> argparse.ArgumentParser:
    """Defer ``loader(parser)`` (which adds arguments and defaults) until ``parser`` is used."""
    parser.__class__ = LazyArgumentParser
    parser._lazy_loader = loader
    return parser


def add_allow_python_argument(parser: argparse.ArgumentParser) -> None:
    """``--allow-python``: the trust boundary of scenario files. A scenario file is data, but a
    ``python`` policy kind in it imports and runs code; that runs only with this flag (or
    ``PE_GAME_ALLOW_PYTHON=1``). Policies built in Python code are not affected."""
    parser.add_argument(
        "--allow-python",
        action="store_true",
        default=None,
        help="let the scenario file's 'python' policy kinds import and run their code (scenario files "
        "are data: without this flag or PE_GAME_ALLOW_PYTHON=1 such a policy is refused)",
    )


def add_word_command(parser: argparse.ArgumentParser, word: str, help_text: str, examples: str,
                     loader) -> argparse.ArgumentParser:
    """Make ``PROG WORD ...`` a command of its own beside ``parser``'s arguments: when the first
    argument ``parser`` is given is ``word``, the returned parser (its arguments and defaults added
    by ``loader(sub)`` when it is used, as in :func:`make_lazy`) parses the rest instead."""
    sub = make_lazy(argparse.ArgumentParser(
        prog=f"{parser.prog} {word}", description=help_text, epilog="examples:\n" + examples,
        formatter_class=argparse.RawDescriptionHelpFormatter), loader)
    if "_words" not in parser.__dict__:
        class WordParser(type(parser)):
            def parse_known_args(self, args=None, namespace=None):
                import sys

                args = sys.argv[1:] if args is None else list(args)
                if args and args[0] in self._words:
                    return self._words[args[0]].parse_known_args(args[1:], namespace)
                return super().parse_known_args(args, namespace)

        parser.__class__ = WordParser
        parser._words = {}
    parser._words[word] = sub
    return sub
