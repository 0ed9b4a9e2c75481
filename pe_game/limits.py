"""Named limits that keep a run inside the machine: memory, horizons, game counts.

A request past a limit is refused before anything is allocated, in one line that gives the
estimate and the limit. :func:`memory_limit` is ``PE_GAME_MAX_MEMORY`` (bytes, or with a
``K``/``M``/``G``/``T`` suffix) when set, else 80 % of the memory the machine has free now.
"""

from __future__ import annotations

import os
import re

#: Longest game, in time steps, that a scenario, an environment or an exploitability run accepts.
MAX_HORIZON = 100_000
#: Most games one scenario plays in one batch.
MAX_GAMES = 1_000_000
#: Environment variable overriding the memory limit.
MAX_MEMORY_ENV = "PE_GAME_MAX_MEMORY"
_UNITS = {"": 1, "K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}


class SizeError(ValueError):
    """A request is larger than a named limit; the message gives the estimate and the limit."""


def parse_bytes(text: str, source: str = MAX_MEMORY_ENV) -> int:
    """``"8G"``, ``"512M"``, ``"1.5T"`` or a plain number of bytes."""
    match = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*([KMGT]?)i?B?\s*", str(text), re.IGNORECASE)
    if not match:
        raise SizeError(f"{source} = {text!r}: expected a size such as 8G, 512M or 1000000 (bytes)")
    return int(float(match.group(1)) * _UNITS[match.group(2).upper()])


def free_memory() -> int | None:
    """Bytes of memory available now (Linux ``MemAvailable``; else the free physical pages)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


#: A limit set for this process by a command's ``--max-memory`` (see :func:`set_memory_limit`).
_OVERRIDE: list[int] = []


def set_memory_limit(limit: int | None) -> None:
    """Use ``limit`` bytes (None: back to the default) in place of the environment and the machine."""
    _OVERRIDE[:] = [] if limit is None else [int(limit)]


def memory_limit() -> tuple[int | None, str]:
    """``(bytes or None for no limit, how it was chosen)``."""
    if _OVERRIDE:
        return _OVERRIDE[0], "--max-memory"
    if os.environ.get(MAX_MEMORY_ENV):
        return parse_bytes(os.environ[MAX_MEMORY_ENV]), f"{MAX_MEMORY_ENV}"
    free = free_memory()
    if free is None:
        return None, "no limit known"
    return int(0.8 * free), f"80% of the free memory; set {MAX_MEMORY_ENV} to change it"


def human_bytes(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1024
    return f"{n:.1f} PiB"


def check_memory(need: int, what: str, hint: str) -> None:
    """Refuse ``what`` when its estimated ``need`` (bytes) is over :func:`memory_limit`."""
    limit, why = memory_limit()
    if limit is not None and need > limit:
        raise SizeError(
            f"{what} needs about {human_bytes(need)}, more than the limit of {human_bytes(limit)} ({why}); {hint}"
        )


def check_count(value: int, limit: int, what: str) -> int:
    """``value`` if it is at most ``limit`` (a named limit of this module), else :class:`SizeError`."""
    if value > limit:
        raise SizeError(f"{what} = {value}: more than the limit of {limit}")
    return value
