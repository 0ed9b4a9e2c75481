"""Shared test set-up: headless pygame, a private table cache, thesis reference numbers."""

from __future__ import annotations

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")

import pytest  # noqa: E402


@pytest.fixture(autouse=True, scope="session")
def _session_cache(tmp_path_factory):
    """Solved tables go to a per-session folder (fast reuse within the run, no user cache)."""
    if "PE_GAME_TEST_KEEP_CACHE" not in os.environ:
        os.environ["PE_GAME_CACHE"] = str(tmp_path_factory.mktemp("pe-game-cache"))
    yield
