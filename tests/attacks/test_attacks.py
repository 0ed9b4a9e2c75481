"""The attack corpus: every case of ``tests/attacks/*.toml`` gives the outcome it names.

A bad input gives one line ``pe-game: error: ...`` naming the file, the field and the value (exit
code not 0, no traceback); a valid edge input is answered correctly. The cases are data (format:
``tools/attack_count.py``, which also counts them by class); each runs ``pe_game.cli.main`` in
process, in its own empty folder. Known failures in files outside the corpus' fixes are
``xfail(strict=True)`` with the file and what it lacks; a case that would crash the test process
is skipped.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

TOOL = Path(__file__).resolve().parents[2] / "tools" / "attack_count.py"


def _tool():
    spec = importlib.util.spec_from_file_location("attack_count", TOOL)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


attack_count = _tool()
CASES = attack_count.load_cases()


def _param(case: dict):
    marks = []
    if "xfail" in case:
        marks.append(pytest.mark.xfail(strict=True, reason=case["xfail"]))
    if "skip" in case:
        marks.append(pytest.mark.skip(reason=case["skip"]))
    return pytest.param(case, id=case["id"], marks=marks)


def test_the_corpus_is_large_and_covers_every_class():
    classes = {c["class"] for c in CASES}
    assert len(CASES) >= 300
    assert classes >= {"path-safety", "code-execution", "size-guards", "checkpoints", "run-state", "numbers",
                       "malformed-files", "cli-misuse", "valid-edge"}


@pytest.mark.parametrize("case", [_param(c) for c in CASES])
def test_attack(case, tmp_path):
    why = attack_count.run_case(case, tmp_path)
    assert why is None, why
