"""Where the project's data files live.

The built-in maps and scenarios sit in the repository's top-level ``scenarios/`` folder (the
project is installed in editable mode, as the README says). ``PE_GAME_SCENARIOS`` overrides the
location, e.g. for a copy of the scenarios elsewhere.
"""

from __future__ import annotations

import os
from pathlib import Path


def scenarios_dir() -> Path:
    """The ``scenarios/`` folder: ``$PE_GAME_SCENARIOS`` or the one beside the package."""
    env = os.environ.get("PE_GAME_SCENARIOS")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[1] / "scenarios"


def builtin_maps_dir() -> Path:
    """The folder of built-in map files (``scenarios/maps``)."""
    return scenarios_dir() / "maps"


def cache_dir() -> Path:
    """Where solved tables are cached: ``$PE_GAME_CACHE`` or ``~/.cache/pe-game``."""
    env = os.environ.get("PE_GAME_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "pe-game"
