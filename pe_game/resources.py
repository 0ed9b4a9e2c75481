"""Where the project's data files live.

The built-in maps and scenarios sit in the repository's top-level ``scenarios/`` folder. A source
checkout (an editable install, as the README says) reads that folder; a wheel (``pip install .``)
ships a copy of it inside the package as ``pe_game/_data``. ``PE_GAME_SCENARIOS`` overrides the
location, e.g. for a copy of the scenarios elsewhere.
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path


def scenarios_dir() -> Path:
    """The ``scenarios/`` folder: ``$PE_GAME_SCENARIOS``, else the one beside the package (a source
    checkout), else the copy a wheel ships in the package (``pe_game/_data``)."""
    env = os.environ.get("PE_GAME_SCENARIOS")
    if env:
        return Path(env)
    here = Path(__file__).resolve().parent
    checkout = here.parent / "scenarios"
    return checkout if (checkout / "maps").is_dir() else here / "_data"


def builtin_maps_dir() -> Path:
    """The folder of built-in map files (``scenarios/maps``)."""
    return scenarios_dir() / "maps"


#: Where every command writes its runs, relative to the folder it is run from; a spec path
#: ``{runs}/...`` (e.g. the built-in SMP scenarios' checkpoints) starts there.
RUNS_ROOT = Path("runs")
RUNS_PLACEHOLDER = "{runs}"


def cache_dir() -> Path:
    """Where solved tables are cached: ``$PE_GAME_CACHE`` or ``~/.cache/pe-game``."""
    env = os.environ.get("PE_GAME_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "pe-game"


def read_toml(path: Path, error: type[ValueError]) -> dict:
    """A TOML file as a dict; an unreadable, non-UTF-8 or malformed file raises ``error`` in one
    line naming the file."""
    try:
        return tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: malformed TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    except ValueError as exc:  # e.g. a NUL byte in the path
        raise error(f"{str(path)!r}: not a usable file name ({exc})") from None
    except OSError as exc:
        raise error(f"{path}: cannot read: {exc.strerror or exc}") from None
