"""tools/attack_count.py on a two-case corpus: one handled, one not; by class, a total, and --json."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

TOOL = Path(__file__).resolve().parents[2] / "tools" / "attack_count.py"

CASES = '''class = "demo"

[[case]]
id = "demo-unknown-map"
argv = ["solve", "env9"]
expect = "error"
contains = ["unknown map 'env9'"]

[[case]]
id = "demo-wrong-claim"
argv = ["maps", "m.toml"]
files = { "m.toml" = "height = 2\\nwidth = 2\\n" }
expect = "error"
contains = ["m.toml"]
'''


def _run(tmp_path: Path, *extra: str) -> subprocess.CompletedProcess:
    path = tmp_path / "demo.toml"
    path.write_text(CASES)
    return subprocess.run([sys.executable, str(TOOL), str(path), *extra], capture_output=True, text=True, timeout=120)


def test_counts_by_class_with_a_total(tmp_path):
    proc = _run(tmp_path)
    assert proc.returncode == 1, proc.stderr  # one case is not handled
    lines = proc.stdout.splitlines()
    assert lines[0] == "demo: 2 tried, 1 handled"
    assert lines[1].startswith("  not handled: demo-wrong-claim: exit code 0, expected an error")
    assert lines[-1] == "total: 2 tried, 1 handled"


def test_json(tmp_path):
    proc = _run(tmp_path, "--json")
    data = json.loads(proc.stdout)
    assert (data["tried"], data["handled"]) == (2, 1)
    assert data["classes"]["demo"]["failed"][0]["id"] == "demo-wrong-claim"


def test_a_malformed_case_file_is_one_line(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('[[case]]\nid = "x"\n')
    proc = subprocess.run([sys.executable, str(TOOL), str(path)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "needs id, argv, expect" in proc.stderr
