"""Shared test set-up: headless pygame, one torch thread, a private table cache, reproducible
hypothesis examples."""

from __future__ import annotations

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import pytest  # noqa: E402
import torch  # noqa: E402
from hypothesis import settings  # noqa: E402

# The networks and batches of the suite are small: on a busy 2-core machine extra torch threads
# only contend (an example took 110 s under load with the default threads, 2.5 s with one).
torch.set_num_threads(1)

# The suite's property tests draw the same examples on every run (CI stays reproducible, as every
# other seeded part of the project); HYPOTHESIS_PROFILE=explore draws fresh ones to hunt bugs.
settings.register_profile("reproducible", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "reproducible"))


@pytest.fixture(autouse=True, scope="session")
def _session_cache(tmp_path_factory):
    """Solved tables go to a per-session folder (fast reuse within the run, no user cache)."""
    if "PE_GAME_TEST_KEEP_CACHE" not in os.environ:
        os.environ["PE_GAME_CACHE"] = str(tmp_path_factory.mktemp("pe-game-cache"))
    yield
