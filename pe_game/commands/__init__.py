"""Subcommands of ``pe-game`` (one module each, see :mod:`pe_game.cli`)."""

import argparse


def add_parser(subparsers, name: str, help_text: str, examples: str) -> argparse.ArgumentParser:
    """A subcommand parser with a help line and an examples epilog."""
    return subparsers.add_parser(
        name,
        help=help_text,
        description=help_text,
        epilog="examples:\n" + examples,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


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
