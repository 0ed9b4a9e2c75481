"""Report writing helpers: atomic JSON/text files, and environment facts for provenance."""

from __future__ import annotations

import json
import os
import platform
import tempfile
from pathlib import Path


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write text to ``path`` via a temporary file in the same folder and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def write_json_atomic(path: str | Path, data) -> Path:
    """Write JSON (sorted keys, stable formatting) atomically."""
    return write_text_atomic(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


def environment_info() -> dict:
    """Versions and machine facts for a report's provenance block."""
    import numpy

    info = {"python": platform.python_version(), "numpy": numpy.__version__, "machine": platform.machine(),
            "cpus": os.cpu_count()}
    try:
        from importlib.metadata import version

        info["pe_game"] = version("pe-game")
    except Exception:
        pass
    return info
