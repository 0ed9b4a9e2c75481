"""pe-game: visibility-based pursuit-evasion tracking games (see docs/ARCHITECTURE.md)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("pe-game")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"
