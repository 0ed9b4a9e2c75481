"""How much a ``pip install torch==2.13.0`` downloads on a fresh machine, by route.

pip resolves the install without installing (``--dry-run --report``, as on an empty machine:
``--ignore-installed``, and ``--isolated`` from this machine's pip configuration); each wheel's
size is then read from its index (an HTTP ``HEAD``, or the file itself for a local wheel). Extra
arguments go to ``pip install``, so each route is one command:

    python tools/torch_download_sizes.py --index-url https://pypi.org/simple
    python tools/torch_download_sizes.py --index-url https://download.pytorch.org/whl/cpu

The output groups the wheels into torch itself, the CUDA libraries (``nvidia-*``, ``cuda-*``,
``triton``) and the rest; ``--json`` prints the same as one object.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import urllib.request
from collections.abc import Callable, Mapping
from pathlib import Path
from urllib.parse import unquote, urlparse

REQUIREMENT = "torch==2.13.0"
CUDA_PREFIXES = ("nvidia-", "nvidia_", "cuda-", "cuda_", "triton")


class SizeError(RuntimeError):
    """pip or an index could not answer; the message says which."""


def group_of(name: str) -> str:
    """``torch``, ``cuda`` (the GPU libraries torch pulls) or ``other``."""
    name = name.lower()
    if name == "torch":
        return "torch"
    return "cuda" if name.startswith(CUDA_PREFIXES) else "other"


def url_size(url: str) -> int:
    """Bytes of the file at ``url`` (``file://`` or HTTP(S) ``HEAD``)."""
    parsed = urlparse(url)
    if parsed.scheme == "file":
        return Path(unquote(parsed.path)).stat().st_size
    request = urllib.request.Request(url, method="HEAD")
    with urllib.request.urlopen(request, timeout=60) as response:
        return int(response.headers["Content-Length"])


def sizes_from_report(report: Mapping, size_of: Callable[[str], int] = url_size) -> dict:
    """Per-wheel and per-group bytes of a pip installation report."""
    wheels = []
    for item in report["install"]:
        url = item["download_info"]["url"]
        name = item["metadata"]["name"]
        wheels.append({"name": name, "version": item["metadata"]["version"], "file": url.rsplit("/", 1)[-1],
                       "group": group_of(name), "bytes": size_of(url)})
    groups = {g: sum(w["bytes"] for w in wheels if w["group"] == g) for g in ("torch", "cuda", "other")}
    return {"wheels": wheels, "groups": groups, "total": sum(groups.values())}


def resolve(pip_args: list[str]) -> dict:
    """pip's installation report for :data:`REQUIREMENT` with ``pip_args`` (nothing installed)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "report.json"
        cmd = [sys.executable, "-m", "pip", "--isolated", "--disable-pip-version-check", "install", "--dry-run", "--ignore-installed",
               "--quiet", "--report", str(out), REQUIREMENT, *pip_args]
        print(f"resolving {REQUIREMENT} with pip ...", file=sys.stderr, flush=True)
        done = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if done.returncode != 0:
            lines = [ln for ln in done.stderr.strip().splitlines() if ln.strip() and not ln.startswith("[notice]")]
            last = (lines or ["no output"])[-1].strip()
            raise SizeError(f"pip could not resolve {REQUIREMENT}: {last}")
        return json.loads(out.read_text())


def main(argv: list[str]) -> int:
    as_json = "--json" in argv
    pip_args = [a for a in argv if a != "--json"]
    try:
        report = resolve(pip_args)
        print(f"reading the sizes of {len(report['install'])} wheels ...", file=sys.stderr, flush=True)
        sizes = sizes_from_report(report)
    except (SizeError, OSError, KeyError, ValueError) as exc:
        print(f"torch_download_sizes: error: {exc}", file=sys.stderr)
        return 1
    if as_json:
        print(json.dumps(sizes, indent=2))
        return 0
    g = sizes["groups"]
    print(f"torch {g['torch'] / 1e6:.1f} MB + CUDA libraries {g['cuda'] / 1e6:.1f} MB + other {g['other'] / 1e6:.1f} MB"
          f" = {sizes['total'] / 1e9:.2f} GB in {len(sizes['wheels'])} wheels")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
