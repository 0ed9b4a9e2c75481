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
